"""The ``bench-critic`` command: ``validate``, ``list``, ``collect``, ``run``, ``report``, ``compare``, ``replay``,
``cache``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from bench_critic.cli_tools import cmd_cache, cmd_list, cmd_replay
from bench_critic.executors import EXECUTORS
from bench_critic.hand.errors import GraspError
from bench_critic.hand.spec import HANDS
from bench_critic.progress import Progress
from bench_critic.real.t42 import add_import_parser
from bench_critic.registry import PLUGINS_ENV, RegistryError, load_plugins
from bench_critic.scenario import PROFILES, ProfileNotDefined, ScenarioError, load_scenario

DEFAULT_CACHE = Path(os.environ.get("BENCH_CRITIC_CACHE", ".cache/bench-critic"))


def _check_file(path: str, hand: str | None, profile: str | None, sets, echo: bool) -> list[str]:
    """The errors of every (hand, profile) of a scenario file -- the file's own ``hand.model``, every registered
    hand and every defined profile unless one is named -- each mistake once, naming the hands it holds for
    unless it holds for every one; with ``echo``, a line per (hand, profile) that validates."""
    errors: dict[str, tuple[ScenarioError, list]] = {}  # message -> (error, the hands it holds for)
    for h in [None, *sorted(HANDS)] if hand is None else [hand]:  # None: the hand the file names
        for prof in PROFILES if profile is None else (profile,):
            try:
                sc = load_scenario(path, prof, hand=h, sets=sets)
            except ProfileNotDefined:
                if profile is None:  # checking every profile: only the defined ones count
                    continue
                raise
            except ScenarioError as err:
                errors.setdefault(str(err), (err, []))[1].append(h)
                break
            if echo and h is not None:  # the file's own hand is one of the registered ones, echoed as such
                print(f"{path} [{h}, {prof}]: ok  (name {sc.name}, seed {sc.seed}, {sc.data.episodes} "
                      f"episodes, hash {sc.digest()})")
    out = []
    for err, held in errors.values():
        named = [h for h in held if h is not None]
        if hand is None and named and set(named) != set(HANDS):  # a mistake of some hands' sections
            err = err.within(f"hand{'s' if len(named) > 1 else ''} {', '.join(named)}")
        out.append(str(err))
    return out


def _cmd_validate(args: argparse.Namespace) -> int:
    failed = 0
    for path in args.scenarios:
        for err in _check_file(path, args.hand, args.profile, args.set, echo=True):
            print(f"bench-critic: error: {err}", file=sys.stderr)
            failed += 1
    return 2 if failed else 0


def _load(args: argparse.Namespace):
    """The scenario of a work command (``--hand``, ``--profile`` and ``--set`` applied), after the whole file
    validated as ``validate`` checks it: a mistake in a profile or hand section this run does not use is
    still a mistake."""
    errors = _check_file(args.scenario, None, None, args.set, echo=False)
    if errors:
        raise ScenarioError("\n".join(errors))
    return load_scenario(args.scenario, args.profile, hand=args.hand, sets=args.set)


def _out_dir(out: str | None) -> Path | None:
    """``--out`` as a directory path; an existing file there is an error, not an errno."""
    if out is None:
        return None
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory; give a directory (new or a run's)")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {out}: {parent} is a file, not a directory")
            break
    return path


def _executor(args: argparse.Namespace, sc):
    """The executor the command line or the scenario's ``execution`` section asks for."""
    from bench_critic.executors import make_executor

    kind = args.executor or sc.execution.executor
    workers = args.workers or sc.execution.workers
    return kind, workers, make_executor(kind, workers, address=args.address or sc.execution.address)


def _abort(executor) -> None:
    """On an interrupt: stop the executor's workers now where it can (a process pool), rather than wait for the
    tasks they are running."""
    abort = getattr(executor, "abort", None)
    if abort is not None:
        abort()


def _interrupt_on_sigterm(signum, frame):  # SIGTERM ends a run as Ctrl-C does: marked interrupted, workers stopped
    raise KeyboardInterrupt(f"signal {signum}")


def _command(args: argparse.Namespace) -> str:
    return " ".join(["bench-critic", *sys.argv[1:]]) if args.command_line is None else args.command_line


def _cmd_collect(args: argparse.Namespace) -> int:
    from bench_critic.data.store import Collector
    from bench_critic.evaluation.instrument import measure
    from bench_critic.reports.collection import write_collection_report

    sc = _load(args)
    out = _out_dir(args.out) or Path("runs") / "collect" / f"{sc.name}-{sc.hand.model}-{sc.profile}"
    progress = Progress(not args.no_progress)
    executor_kind, workers, executor = _executor(args, sc)
    try:
        collector = Collector(sc, args.cache_dir, executor, progress)
        dataset = collector.collect()
    except KeyboardInterrupt:
        _abort(executor)
        raise
    finally:
        progress.close()
        executor.close()
    instrument = measure(sc, dataset, collector.key, args.cache_dir)
    summary = write_collection_report(dataset, collector.arcs(), collector.stats, out, _command(args),
                                      scenario=sc.name, seed=sc.seed, executor=f"{executor_kind} x{workers}",
                                      instrument=instrument)
    print(summary)
    print(f"dataset: {collector.dataset_paths()[0]}")
    print(f"report:  {out}/summary.md, {out}/workspace.png")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    import time

    from bench_critic.data.store import Collector, reusing
    from bench_critic.evaluation.instrument import measure, read_instrument, write_instrument
    from bench_critic.experiments import get_kind
    from bench_critic.tracking.reuse import reused_cells
    from bench_critic.tracking.rundir import RunDir

    sc = _load(args)
    kind = get_kind(sc.kind)
    if sc.data.recorded is not None and kind.rolls_out:
        from bench_critic.experiments import KINDS

        data_only = ", ".join(e.name for e in KINDS.entries() if not e.obj.rolls_out)
        raise ScenarioError(f"{args.scenario}: data.recorded: the {sc.kind} kind rolls its plans out on the hand, "
                            f"and a recorded system ({sc.data.recorded!r}) has no simulator; kinds that run on "
                            f"recorded data: {data_only}")
    out = _out_dir(args.out)
    resume = _resume_target(sc, out) if args.resume else None  # another scenario's run is refused before any work
    donor = reused_cells(args.reuse_cells, sc, out)  # and so is a donor it cannot take from (ScenarioError)
    progress = Progress(not args.no_progress)
    executor_kind, workers, executor = _executor(args, sc)
    run_dir = None
    try:
        # The data first (or from the cache): what the scenario asks of them is checked before a run directory
        # exists or a model is trained.
        start = time.perf_counter()
        collector = Collector(sc, args.cache_dir, executor, progress)
        dataset = collector.collect()
        collected_s = round(time.perf_counter() - start, 2)
        if kind.check is not None:
            _check_against_data(args.scenario, kind, sc, dataset)
        if resume is not None:
            run_dir = RunDir.resume(resume, sc, _command(args))
            print(f"resuming {run_dir.path}", file=sys.stderr)
        else:
            run_dir = RunDir.create(sc, _command(args), out)
        run_dir.donor = donor
        run_dir.manifest["stages"].setdefault("collect", collected_s)
        run_dir.record(execution={"executor": executor_kind, "workers": workers}, overrides=list(args.set))
        if read_instrument(run_dir.path) is None:  # the system under test, measured beside every result
            with run_dir.stage("instrument"):
                write_instrument(run_dir.path, measure(sc, dataset, collector.key, args.cache_dir))
        with reusing(dataset):  # the kind's stages take these data, not a second read of the files
            kind.run(sc, run_dir, args.cache_dir, executor, progress)
    except KeyboardInterrupt:
        _abort(executor)
        if run_dir is not None:
            run_dir.fail("interrupted", "interrupted by the user")
        raise
    except Exception as err:
        if run_dir is not None:
            run_dir.fail("failed", f"{type(err).__name__}: {err}")
            print(f"bench-critic: the run directory {run_dir.path} is marked failed", file=sys.stderr)
        raise
    finally:
        progress.close()
        executor.close()
    run_dir.complete()
    report = run_dir.path / ("report.md" if (run_dir.path / "report.md").exists() else "summary.md")
    print(report.read_text())
    print(f"run directory: {run_dir.path}")
    return 0


def _check_against_data(path: str, kind, sc, dataset) -> None:
    """``kind.check``; a problem the data cannot hold is a scenario error naming the file."""
    from bench_critic.planning.problem import ProblemError

    try:
        kind.check(sc, dataset)
    except ProblemError as err:
        raise ScenarioError(f"{path}: {err}") from None


def _resume_target(sc, out: Path | None) -> Path | None:
    """The run directory ``--resume`` continues: ``--out``, else the newest unfinished run of ``sc``. None where there
    is none -- the run was stopped before its directory existed, during its data collection -- and the run starts
    (in ``--out``, else a new directory) with the episodes the cache holds."""
    from bench_critic.tracking.rundir import holds_run

    if out is not None and holds_run(out, sc):
        return out
    found = _unfinished_run(sc) if out is None else None
    if found is not None:
        return found
    what = (f"{out} holds no run yet" if out is not None else
            f"no unfinished run of {sc.name!r} (profile {sc.profile}, hash {sc.digest()[:8]}) under runs/{sc.name}/")
    print(f"bench-critic: {what}: starting it; the episodes collected so far come from the cache", file=sys.stderr)
    return None


def _unfinished_run(sc) -> Path | None:
    """The newest run directory of ``sc`` (same hash) under runs/ that did not complete, if any."""
    from bench_critic.tracking.rundir import read_manifest

    found = []
    for path in sorted(Path("runs", sc.name).glob(f"*-{sc.digest()[:8]}")):
        try:
            if read_manifest(path).get("status") != "complete":
                found.append(path)
        except ValueError:
            continue
    return found[-1] if found else None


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


def _cmd_report(args: argparse.Namespace) -> int:
    from bench_critic.cli_report import cmd_report

    return cmd_report(args)


def _cmd_compare(args: argparse.Namespace) -> int:
    from bench_critic.reports.compare import write_comparison

    table = write_comparison(args.run_dirs, args.out, _command(args))
    print(f"{len(table)} rows from {table['run'].nunique()} planning runs: {args.out}/comparison.csv, "
          f"{args.out}/README.md")
    return 0


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field after the profile's overrides, e.g. --set planning.seeds=20 or "
                        "--set planning.goals.0.radius=3 (the value is read as YAML; validated by the schema, part "
                        "of the scenario hash and recorded in the manifest); repeatable")


def _add_cache_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE,
                   help=f"the artifact cache (default {DEFAULT_CACHE}, or $BENCH_CRITIC_CACHE)")


def _add_work_options(p: argparse.ArgumentParser, out_help: str) -> None:
    """The options of the commands that do a scenario's work (collect, run)."""
    p.add_argument("scenario", metavar="SCENARIO", help="the scenario's YAML file (e.g. scenarios/horseshoe.yaml)")
    p.add_argument("--profile", choices=PROFILES, default="default",
                   help="the scale to run at: quick (minutes), default (the committed results), paper (Ray)")
    p.add_argument("--hand", choices=sorted(HANDS), default=None,
                   help="the registered hand model to run on (default: the scenario's hand.model)")
    _add_set(p)
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: the scenario's)")
    p.add_argument("--executor", choices=EXECUTORS.names(), default=None,
                   help="where the work runs (default: the scenario's execution.executor); never changes results")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="join the running Ray cluster at ADDR (e.g. auto or ray://head:10001) instead of starting "
                        "a local instance; with --executor ray")
    _add_cache_dir(p)
    p.add_argument("--out", default=None, help=out_help)
    p.add_argument("--no-progress", action="store_true", help="no progress bars (for logs)")
    p.add_argument("--command-line", default=None, help=argparse.SUPPRESS)


def version() -> str:
    """``bench-critic 0.1.0, git <commit>`` (``(modified)`` when the tree has uncommitted changes)."""
    from importlib import metadata

    from bench_critic.tracking.provenance import git_state

    git = git_state()
    commit = f", git {git['commit'][:12]}{' (modified)' if git['dirty'] else ''}" if git["commit"] else ""
    return f"bench-critic {metadata.version('bench-critic')}{commit}"


class _Version(argparse.Action):
    """``--version``, computed when asked (it runs git)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench-critic", description=__doc__)
    parser.add_argument("--version", action=_Version, help="print the version and the git commit, and exit")
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                        help=f"import MODULE first: the components it registers take part (also {PLUGINS_ENV})")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("validate", help="check scenario files against the schema")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario YAML files")
    p.add_argument("--profile", choices=PROFILES, default=None, help="check one profile (default: every defined one)")
    p.add_argument("--hand", choices=sorted(HANDS), default=None, help="check one hand model (default: every one)")
    _add_set(p)
    p.set_defaults(func=_cmd_validate)
    p = sub.add_parser("collect", help="collect (or load from the cache) the scenario's random-action data")
    _add_work_options(p, "report directory (default runs/collect/<name>-<hand>-<profile>)")
    p.set_defaults(func=_cmd_collect)
    p = sub.add_parser("run", help="run every stage the scenario needs into a run directory")
    _add_work_options(p, "run directory (default runs/<name>/<UTC time>-<hash>)")
    p.set_defaults(func=_cmd_run)
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run (--out DIR, or the newest unfinished one) without redoing "
                        "finished cells, or start it where it was stopped before its directory existed (the data "
                        "collected so far come from the cache); give the same --profile, --hand and --set")
    p.add_argument("--reuse-cells", default=None, metavar="RUN_DIR",
                   help="take the finished cells of another run of this study (a planning run whose scenario differs "
                        "only in planning.seeds and planning.variants, made on this CPU with these packages): a "
                        "study grown to more seeds or arms computes only its new cells")
    p = sub.add_parser("report", help="rebuild the reports of finished runs from their stored tables")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="finished run directories (e.g. results/*/default)")
    p.add_argument("--out", default=None, help="build the reports there (one sub-directory per run when several)")
    p.add_argument("--recording", action="store_true",
                   help="also rewrite the Rerun recording from the stored tables (planning runs)")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("compare", help="gather finished planning runs into one table and a leaderboard")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories (others than finished planning "
                                                                  "runs are listed as left out)")
    p.add_argument("--out", default="comparison", help="where comparison.csv/.parquet and README.md go "
                                                       "(default comparison/)")
    p.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("instrument", help="measure the hand behind finished runs (instrument.json) and rebuild "
                                          "their reports")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="finished run directories")
    _add_cache_dir(p)
    p.set_defaults(func=_cmd_instrument)
    p = sub.add_parser("replay", help="open a run's recording in the Rerun viewer (and print the command)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a planning run's directory (holding recording.rrd)")
    p.add_argument("--print-only", action="store_true", help="print the viewer command without starting it")
    p.set_defaults(func=cmd_replay)
    add_import_parser(sub)  # bench-critic import t42 PATH... --name NAME: recorded real-hand data as an episode store
    p = sub.add_parser("list", help="shipped scenarios and every registered component")
    p.add_argument("--scenarios-dir", default="scenarios", help="where the scenario files are (default scenarios)")
    p.set_defaults(func=cmd_list)
    p = sub.add_parser("cache", help="the artifact cache: ls, verify, gc")
    p.add_argument("action", choices=("ls", "verify", "gc"),
                   help="ls: list entries; verify: check every entry; gc: remove damaged, temporary and old entries")
    _add_cache_dir(p)
    p.add_argument("--older-than-days", type=float, default=None, help="gc: also remove entries unused this long")
    p.add_argument("--dry-run", action="store_true", help="gc: say what would be removed")
    p.set_defaults(func=cmd_cache)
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
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _interrupt_on_sigterm)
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
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
