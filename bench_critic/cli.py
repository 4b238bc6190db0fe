"""The ``bench-critic`` command: ``validate``, ``list``, ``collect``, ``run``, ``report``, ``replay``, ``cache``."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from bench_critic.executors import EXECUTORS
from bench_critic.hand.errors import GraspError
from bench_critic.hand.spec import HANDS
from bench_critic.registry import PLUGINS_ENV, RegistryError, load_plugins
from bench_critic.scenario import PROFILES, ProfileNotDefined, ScenarioError, load_scenario

DEFAULT_CACHE = Path(os.environ.get("BENCH_CRITIC_CACHE", ".cache/bench-critic"))


def _cmd_validate(args: argparse.Namespace) -> int:
    failed = 0
    hands = sorted(HANDS) if args.hand is None else [args.hand]
    for path in args.scenarios:
        profiles = PROFILES if args.profile is None else (args.profile,)
        for hand in hands:
            for profile in profiles:
                try:
                    sc = load_scenario(path, profile, hand=hand)
                except ProfileNotDefined:
                    if args.profile is None:  # checking every profile: only the defined ones count
                        continue
                    raise
                except ScenarioError as err:
                    print(f"bench-critic: error: {err} (hand {hand})", file=sys.stderr)
                    failed += 1
                    break
                print(f"{path} [{hand}, {profile}]: ok  (name {sc.name}, seed {sc.seed}, {sc.data.episodes} "
                      f"episodes, hash {sc.digest()})")
    return 2 if failed else 0


class _Progress:
    """A tqdm bar per stage: episodes of the collection (transitions/s in its postfix), then each stage's cells."""

    def __init__(self, enabled: bool):
        self.bar = None
        self.enabled = enabled
        self.stage: str | None = None
        self.start = time.perf_counter()
        self.first: int | None = None

    def __call__(self, done: int, total: int, transitions: int, stage: str = "collect") -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        if self.bar is None or stage != self.stage:
            self.close()
            unit = "ep" if stage == "collect" else "cell"
            self.bar = tqdm(total=total, initial=done, unit=unit, desc=stage, dynamic_ncols=True)
            self.stage, self.first, self.start = stage, transitions, time.perf_counter()
            return
        self.bar.update(done - self.bar.n)
        if stage == "collect":
            rate = (transitions - (self.first or 0)) / max(1e-9, time.perf_counter() - self.start)
            self.bar.set_postfix(transitions=transitions, per_s=f"{rate:.0f}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _load(args: argparse.Namespace):
    """The scenario of a work command, with ``--hand`` applied."""
    return load_scenario(args.scenario, args.profile, hand=args.hand)


def _cmd_collect(args: argparse.Namespace) -> int:
    from bench_critic.data.store import Collector
    from bench_critic.evaluation.instrument import measure
    from bench_critic.executors import make_executor
    from bench_critic.reports.collection import write_collection_report

    sc = _load(args)
    executor_kind = args.executor or sc.execution.executor
    workers = args.workers or sc.execution.workers
    out = Path(args.out) if args.out else Path("runs") / "collect" / f"{sc.name}-{sc.hand.model}-{sc.profile}"
    progress = _Progress(not args.no_progress)
    executor = make_executor(executor_kind, workers)
    try:
        collector = Collector(sc, args.cache_dir, executor, progress)
        dataset = collector.collect()
    finally:
        progress.close()
        executor.close()
    command = " ".join(["bench-critic", *sys.argv[1:]]) if args.command_line is None else args.command_line
    instrument = measure(sc, dataset, collector.key, args.cache_dir)
    summary = write_collection_report(dataset, collector.arcs(), collector.stats, out, command,
                                      scenario=sc.name, seed=sc.seed, executor=f"{executor_kind} x{workers}",
                                      instrument=instrument)
    print(summary)
    print(f"dataset: {collector.dataset_paths()[0]}")
    print(f"report:  {out}/summary.md, {out}/workspace.png")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from bench_critic.evaluation.instrument import measure_scenario, read_instrument, write_instrument
    from bench_critic.executors import make_executor
    from bench_critic.experiments import get_kind
    from bench_critic.tracking.rundir import RunDir

    sc = _load(args)
    kind = get_kind(sc.kind)
    executor_kind = args.executor or sc.execution.executor
    workers = args.workers or sc.execution.workers
    command = " ".join(["bench-critic", *sys.argv[1:]]) if args.command_line is None else args.command_line
    if args.resume:
        run_dir = RunDir.resume(Path(args.out) if args.out else _unfinished_run(sc), sc, command)
        print(f"resuming {run_dir.path}", file=sys.stderr)
    else:
        run_dir = RunDir.create(sc, command, args.out)
    progress = _Progress(not args.no_progress)
    executor = make_executor(executor_kind, workers)
    try:
        run_dir.record(execution={"executor": executor_kind, "workers": workers})
        if read_instrument(run_dir.path) is None:  # the system under test, measured beside every result
            with run_dir.stage("instrument"):
                write_instrument(run_dir.path, measure_scenario(sc, args.cache_dir, executor))
        kind.run(sc, run_dir, args.cache_dir, executor, progress)
    finally:
        progress.close()
        executor.close()
    run_dir.complete()
    report = run_dir.path / ("report.md" if (run_dir.path / "report.md").exists() else "summary.md")
    print(report.read_text())
    print(f"run directory: {run_dir.path}")
    return 0


def _unfinished_run(sc) -> Path:
    """The newest run directory of ``sc`` (same hash) under runs/ that did not complete."""
    from bench_critic.tracking.rundir import read_manifest

    found = []
    for path in sorted(Path("runs", sc.name).glob(f"*-{sc.digest()[:8]}")):
        try:
            if read_manifest(path).get("status") != "complete":
                found.append(path)
        except ValueError:
            continue
    if not found:
        raise ValueError(f"no unfinished run of {sc.name!r} (profile {sc.profile}, hash {sc.digest()[:8]}) under "
                         f"runs/{sc.name}/ to resume; give its directory with --out")
    return found[-1]


def _cmd_instrument(args: argparse.Namespace) -> int:
    """Measure the instrument of finished runs that were made without it, then rebuild their reports."""
    from bench_critic.evaluation.instrument import measure_scenario, write_instrument
    from bench_critic.experiments import get_kind
    from bench_critic.scenario import Scenario
    from bench_critic.tracking.rundir import read_manifest

    for run_dir in args.run_dirs:
        manifest = read_manifest(run_dir)
        sc = Scenario.model_validate(manifest["resolved"])
        write_instrument(run_dir, measure_scenario(sc, args.cache_dir))
        get_kind(manifest["kind"]).report(run_dir)
        print(f"{run_dir}: instrument.json written, report rebuilt")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    import shlex
    import subprocess

    from bench_critic.tracking.recording import replay_command

    path = Path(args.run_dir) / "recording.rrd"
    if not path.is_file():
        raise ValueError(f"{args.run_dir}: no recording.rrd (only planning runs log one)")
    cmd = replay_command(path)
    print(shlex.join(cmd))
    if args.print_only:
        return 0
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print("bench-critic: no display here: run the command above where there is one (or copy the .rrd)",
              file=sys.stderr)
        return 0
    return subprocess.call(cmd)


def _registries() -> list[tuple[str, object]]:
    """Every extension point's registry, titled as ``bench-critic list`` shows them."""
    from bench_critic.critics.registry import CRITICS
    from bench_critic.executors import EXECUTORS
    from bench_critic.experiments import KINDS
    from bench_critic.planning.interfaces import COSTS, PLANNERS

    return [("hand models", HANDS), ("critics", CRITICS), ("costs", COSTS), ("planners", PLANNERS),
            ("scenario kinds", KINDS), ("executors", EXECUTORS)]


def _cmd_list(args: argparse.Namespace) -> int:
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


def _cmd_cache(args: argparse.Namespace) -> int:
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
        print(f"{'would remove' if args.dry_run else 'removed'} {entry.kind}/{entry.key} ({why})")
    print(f"{len(removed)} entries {'to remove' if args.dry_run else 'removed'}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    import shutil

    from bench_critic.experiments import get_kind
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
        get_kind(manifest["kind"]).report(target)
        print(f"{run_dir}: report rebuilt{f' in {target}' if args.out else ''}")
    return 0


def _add_work_options(p: argparse.ArgumentParser, out_help: str) -> None:
    """The options of the commands that do a scenario's work (collect, run)."""
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--profile", choices=PROFILES, default="default")
    p.add_argument("--hand", choices=sorted(HANDS), default=None,
                   help="the registered hand model to run on (default: the scenario's hand.model)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: the scenario's)")
    p.add_argument("--executor", choices=EXECUTORS.names(), default=None)
    p.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE)
    p.add_argument("--out", default=None, help=out_help)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--command-line", default=None, help=argparse.SUPPRESS)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench-critic", description=__doc__)
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                        help=f"import MODULE first: the components it registers take part (also {PLUGINS_ENV})")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("validate", help="check scenario files against the schema")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument("--profile", choices=PROFILES, default=None, help="check one profile (default: every defined one)")
    p.add_argument("--hand", choices=sorted(HANDS), default=None, help="check one hand model (default: every one)")
    p.set_defaults(func=_cmd_validate)
    p = sub.add_parser("collect", help="collect (or load from the cache) the scenario's random-action data")
    _add_work_options(p, "report directory (default runs/collect/<name>-<profile>)")
    p.set_defaults(func=_cmd_collect)
    p = sub.add_parser("run", help="run every stage the scenario needs into a run directory")
    _add_work_options(p, "run directory (default runs/<name>/<UTC time>-<hash>)")
    p.set_defaults(func=_cmd_run)
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run (--out DIR, or the newest unfinished one) without redoing "
                        "finished cells")
    p = sub.add_parser("report", help="rebuild the reports of finished runs from their stored tables")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default=None, help="build the reports there (one sub-directory per run when several)")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("instrument", help="measure the hand behind finished runs (instrument.json) and rebuild "
                                          "their reports")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE)
    p.set_defaults(func=_cmd_instrument)
    p = sub.add_parser("replay", help="open a run's recording in the Rerun viewer (and print the command)")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--print-only", action="store_true", help="print the viewer command without starting it")
    p.set_defaults(func=_cmd_replay)
    p = sub.add_parser("list", help="shipped scenarios and every registered component")
    p.add_argument("--scenarios-dir", default="scenarios")
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("cache", help="the artifact cache: ls, verify, gc")
    p.add_argument("action", choices=("ls", "verify", "gc"))
    p.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE)
    p.add_argument("--older-than-days", type=float, default=None, help="gc: also remove entries unused this long")
    p.add_argument("--dry-run", action="store_true", help="gc: say what would be removed")
    p.set_defaults(func=_cmd_cache)
    return parser


def _load_plugins(argv: list[str] | None) -> None:
    """Import the ``--plugin`` modules (and ``BENCH_CRITIC_PLUGINS``) before the parser lists any choices; the
    modules are added to the environment, so spawned workers import them too."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--plugin", action="append", default=[])
    plugins = pre.parse_known_args(argv)[0].plugin
    if plugins:
        known = [m for m in os.environ.get(PLUGINS_ENV, "").split(",") if m]
        os.environ[PLUGINS_ENV] = ",".join(dict.fromkeys([*known, *plugins]))
    load_plugins()


def main(argv: list[str] | None = None) -> int:
    try:
        _load_plugins(argv)
    except RegistryError as err:
        print(f"bench-critic: error: {err}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    if getattr(args, "workers", None) is not None and args.workers < 1:
        print(f"bench-critic: error: --workers must be at least 1, got {args.workers}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except ScenarioError as err:
        print(f"bench-critic: error: {err}", file=sys.stderr)
        return 2
    except GraspError as err:
        print(f"bench-critic: error: the hand parameters give no grasp: {err}", file=sys.stderr)
        return 1
    except (RuntimeError, OSError, ValueError) as err:
        print(f"bench-critic: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench-critic: interrupted; finished work is kept and the same command resumes from it",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
