"""The command line's inspection commands: ``list`` (scenarios and registered components), ``cache``, ``replay``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from bench_critic.hand.spec import HANDS
from bench_critic.scenario import PROFILES, ProfileNotDefined, ScenarioError, load_scenario


def cmd_replay(args: argparse.Namespace) -> int:
    import shlex
    import subprocess

    from bench_critic.tracking.recording import replay_command

    path = Path(args.run_dir) / "recording.rrd"
    if not path.is_file():
        raise ValueError(_why_no_recording(Path(args.run_dir)))
    cmd = replay_command(path)
    print(shlex.join(cmd))
    if args.print_only:
        return 0
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print("bench-critic: no display here: run the command above where there is one (or copy the .rrd)",
              file=sys.stderr)
        return 0
    return subprocess.call(cmd)


def _why_no_recording(run_dir: Path) -> str:
    """What to tell a user whose run directory holds no recording."""
    from bench_critic.tracking.rundir import read_manifest

    if not run_dir.is_dir():
        return f"{run_dir}: no such run directory"
    try:
        manifest = read_manifest(run_dir)
    except ValueError:
        return f"{run_dir}: not a run directory (no manifest.json) and no recording.rrd"
    if manifest.get("kind") not in ("planning", "plan_ranking"):
        return f"{run_dir}: a {manifest.get('kind')!r} run; only planning runs log a recording"
    size = manifest.get("recording_bytes")
    made = f" (this run's was {size / 2**20:.1f} MB)" if isinstance(size, int) else ""
    from bench_critic.tracking.recording import COMMIT_LIMIT_BYTES

    limit = COMMIT_LIMIT_BYTES // 2**20
    return (f"{run_dir}: no recording.rrd here: committed results carry their recording only up to {limit} MB{made}, "
            f"and a run directory copied without it has none. Remake it with the run's command "
            f"({manifest.get('command')!r}, at git {str(manifest.get('git', {}).get('commit'))[:12]})")


def _registries() -> list[tuple[str, object]]:
    """Every extension point's registry, titled as ``bench-critic list`` shows them."""
    from bench_critic.critics.registry import CRITICS
    from bench_critic.evaluation.modes import EXECUTIONS
    from bench_critic.executors import EXECUTORS
    from bench_critic.experiments import KINDS
    from bench_critic.planning.interfaces import COSTS, PLANNERS

    return [("hand models", HANDS), ("critics", CRITICS), ("costs", COSTS), ("planners", PLANNERS),
            ("execution modes", EXECUTIONS), ("scenario kinds", KINDS), ("executors", EXECUTORS)]


def cmd_list(args: argparse.Namespace) -> int:
    root = Path(args.scenarios_dir)
    print(f"scenarios in {root}/:")
    for path in sorted(root.glob("*.yaml")):
        defined = []
        for profile in PROFILES:
            try:
                sc = load_scenario(path, profile)
            except ProfileNotDefined:
                continue
            except ScenarioError as err:
                print(f"  {path.name}: INVALID: {str(err).splitlines()[-1].strip()}")
                break
            defined.append(profile)
        else:
            print(f"  {path.name:26s} kind {sc.kind:18s} profiles {', '.join(defined):22s} {sc.description}")
    print(f"profiles: {', '.join(PROFILES)}")
    from bench_critic.planning.variants import STANDARD

    print(f"planning variants: {STANDARD} (path length), any critic's name (its moving average), or "
          f"{{name, cost, critic}}")
    for title, registry in _registries():
        print(f"{title}:")
        for e in registry.entries():
            settings = f"  [settings: {e.config.__name__}]" if e.config is not None else ""
            print(f"  {e.name:18s} {e.summary}{settings}")
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    import pandas as pd

    from bench_critic.tracking import cache

    root = args.cache_dir
    if args.action == "ls":
        rows = [e.row() for e in cache.entries(root)]
        if not rows:
            print(f"{root}: empty")
            return 0
        table = pd.DataFrame(rows)
        print(table.to_string(index=False))
        print(f"{len(rows)} entries, {table['MB'].sum():.1f} MB in {root}")
        return 0
    if args.action == "verify":
        bad = 0
        for entry in cache.entries(root):
            problems = cache.verify(entry)
            bad += bool(problems)
            status = "ok" if not problems else "BAD: " + "; ".join(problems)
            print(f"{entry.kind}/{entry.key}: {status}")
        print(f"{bad} bad entries" if bad else "every entry intact")
        return 1 if bad else 0
    removed = cache.gc(root, args.older_than_days, args.dry_run)
    for entry, why in removed:
        where = entry.path.relative_to(root) if entry.path.is_relative_to(root) else entry.path
        print(f"{'would remove' if args.dry_run else 'removed'} {where} ({why})")
    print(f"{len(removed)} {'to remove' if args.dry_run else 'removed'}")
    return 0
