"""Studies made by a script rather than by a scenario: their manifest and their report builders.

Some committed results read files that no scenario can name: the authors' public recordings and per-plan results
(fetched git repositories, read in place, never committed), or many runs of one scenario over seeds. A script under
``scripts/`` computes such a study's tables and writes them with a manifest (:func:`write_study_manifest`: the
study's name as ``kind``, the command, commit, packages, host and each source file's repository, path, commit and
sha256); the study's report builder, registered in ``STUDIES`` by reference, rebuilds every report file from
those tables and the manifest alone, so ``bench-critic report`` rebuilds it like any run directory's
(``bench-critic run`` has no such kind: the script is how such a study is made, named in ``made_by``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bench_critic.registry import Lazy, Registry
from bench_critic.tracking.atomic import atomic_write_json
from bench_critic.tracking.provenance import provenance


@dataclass(frozen=True)
class Study:
    report: Callable  # report(out_dir) -> the report's text, written from the directory's tables and manifest
    made_by: str  # the script that computes the study's tables, e.g. "scripts/sim_to_real.py"


STUDIES: Registry[Study] = Registry("script-made study")


def _builtin(module: str, script: str) -> Study:
    return Study(Lazy(f"bench_critic.reports.{module}:rebuild"), script)


STUDIES.register("sim_to_real", _builtin("sim_to_real", "scripts/sim_to_real.py"),
                 summary="the real Model-T42 recordings' instrument beside both simulated hands (issue 24)")
STUDIES.register("observation_model", _builtin("observation_model", "scripts/observation_model.py"),
                 summary="the simulated hand with its observation model beside the real T42 (issue 24)")
STUDIES.register("real_plan_scoring", _builtin("real_plan_scoring", "scripts/real_plan_scoring.py"),
                 summary="critics scored on the authors' real plan rollouts (issue 24)")
STUDIES.register("paper_anchor", _builtin("paper_anchor_report", "scripts/paper_anchor.py"),
                 summary="the paper's own per-plan results re-analysed (issue 23)")


# --- what every study README shows ------------------------------------------------------------------------


def wall_time(seconds: float | None) -> str:
    """``seconds`` as the header shows a wall time."""
    if seconds is None:
        return "not recorded"
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def study_header(manifest: dict, title: str) -> list[str]:
    """Title, command, code (commit), machine and wall time of a script-made study's README, from its manifest."""
    g, h = manifest.get("git", {}), manifest.get("host", {})
    commit = g.get("commit") or "unknown (not a git checkout)"
    return [
        f"# {title}",
        "",
        f"Command (repository root): `{manifest['command']}`  ",
        f"Code: bench-critic at `{commit}`{' (uncommitted changes in the tree)' if g.get('dirty') else ''}; "
        f"machine: {h.get('cpu')}, {h.get('cores')} cores, {h.get('os')}; wall time {wall_time(manifest.get('wall_s'))}"
        f" (finished {manifest.get('finished_utc')}).  ",
    ]


def sources_table(sources: list[dict]) -> list[str]:
    """The manifest's ``sources`` (read in place, never copied) as a markdown table, with their sizes where every
    source records one."""
    sized = bool(sources) and all("bytes" in s for s in sources)
    return ["| repository | path | commit | " + ("bytes | " if sized else "") + "sha256 |",
            "| --- | --- | --- | " + ("--- | " if sized else "") + "--- |",
            *(f"| {s['repository']} | `{s['path']}` | `{str(s['commit'])[:12]}` | "
              + (f"{s['bytes']:,} | " if sized else "") + f"`{s['sha256']}` |" for s in sources)]


def write_study_manifest(out: str | Path, study: str, command: str, sources: list[dict] | None = None,
                         started: float | None = None, **fields) -> dict:
    """Write ``out/manifest.json`` for a script-made study (complete: write it after its tables) and return it.

    ``sources`` lists each input file read in place (repository, path, commit, sha256); ``fields`` are the study's
    own settings the report shows (JSON-serialisable). ``started`` is the ``time.time()`` the computation began."""
    STUDIES.check(study)
    now = time.time()
    manifest = {"kind": study, "status": "complete", "made_by": STUDIES.get(study).made_by, "command": command,
                **provenance(), "sources": list(sources or []),
                "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started if started else now)),
                "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(now)),
                "wall_s": None if started is None else round(now - started, 1), **fields}
    atomic_write_json(Path(out) / "manifest.json", manifest)
    return manifest
