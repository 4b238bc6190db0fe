"""``bench-critic report``: rebuild the reports of finished runs (a scenario kind's) and of script-made studies
(``bench_critic.reports.studies``) from their stored tables, optionally rewriting a planning run's recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench_critic.scenario import ScenarioError


def _report_builder(run_dir: str, manifest: dict):
    """The scenario kind, or the script-made study (bench_critic.reports.studies), whose report builder rebuilds
    ``run_dir``."""
    from bench_critic.experiments import KINDS
    from bench_critic.reports.studies import STUDIES

    name = manifest.get("kind")
    if name in KINDS:
        return KINDS.get(name)
    if name in STUDIES:
        return STUDIES.get(name)
    raise ScenarioError(f"{run_dir}/manifest.json: kind: {name!r} is neither a scenario kind "
                        f"({', '.join(KINDS.names())}) nor a script-made study ({', '.join(STUDIES.names())})")


def _record_recording_size(run_dir: Path, size: int) -> None:
    """The manifest's ``recording_bytes`` (what ``replay`` and the committed results' check read) set to the size of
    the recording just rewritten."""
    from bench_critic.tracking.atomic import atomic_write_json
    from bench_critic.tracking.rundir import MANIFEST, read_manifest

    manifest = read_manifest(run_dir)
    if manifest.get("recording_bytes") != size:
        atomic_write_json(run_dir / MANIFEST, {**manifest, "recording_bytes": size})


def cmd_report(args: argparse.Namespace) -> int:
    import shutil

    from bench_critic.tracking.rundir import read_manifest

    for run_dir in args.run_dirs:
        manifest = read_manifest(run_dir)
        if manifest.get("status") != "complete":
            print(f"bench-critic: error: {run_dir}: the run is not complete (status {manifest.get('status')!r})",
                  file=sys.stderr)
            return 1
        target = Path(run_dir)
        if args.out:  # the stored results copied (cells and recording left behind), the report built there
            target = Path(args.out) / Path(run_dir).resolve().name if len(args.run_dirs) > 1 else Path(args.out)
            shutil.copytree(run_dir, target, dirs_exist_ok=True, ignore=shutil.ignore_patterns("cells", "*.rrd"))
        kind = _report_builder(run_dir, manifest)
        if args.out and getattr(kind, "trim", None) is not None:
            kind.trim(target)  # the copy cut to what its report reads (a family's paths: the figure's layouts)
        kind.report(target)
        print(f"{run_dir}: report rebuilt{f' in {target}' if args.out else ''}")
        if args.recording and getattr(kind, "record", None) is not None:
            size = kind.record(target)
            _record_recording_size(target, size)
            print(f"{target}/recording.rrd: rewritten from the tables ({size / 2**20:.1f} MB)")
    return 0
