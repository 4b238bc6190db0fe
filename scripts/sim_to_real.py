"""Sim-to-real instrument (issue 24, item 2): the real Model-T42 recordings beside both simulated hands.

    OMP_NUM_THREADS=1 python scripts/sim_to_real.py --recorded /tmp/t42store \\
        --git-dir /work/.mirror/avishais+t42_autonomous_system/repo/.git \\
        --commit c5a5cc8dbf86691d9a88e6a696c5b8d51829e76f --cache-dir /tmp/h5cache --out results/sim-to-real

reads an import of the real cyl35 recordings (``bench-critic import t42``, docs/real_t42.md), the quick-profile
horseshoe data of both simulated hands (collected or reused from ``--cache-dir``), the authors' ISRR plans and
their ten real open-loop rollouts each (from a clone of ``avishais/t42_autonomous_system`` at ``--commit``; a
bare git directory is enough) and our horseshoe study's plans and rollouts (``--horseshoe``), and writes under
``--out`` the study's tables: ``instrument.csv`` (one row per system and figure), ``spread.csv`` (one row per
plan), the figure's ``curves.csv``, ``step_lengths.csv``, ``visited_cells.csv`` and ``spread_curves.csv``, and
``authors_check.json``; then ``manifest.json`` (settings, data keys, sources; last: the study is complete) and the
report, ``README.md`` and ``sim_to_real.png``, which ``bench-critic report results/sim-to-real`` rebuilds from those
files alone (``bench_critic/reports/sim_to_real.py``). The computation is ``bench_critic/real/instrument.py``; no
raw data from the authors' files are written, only figures derived from them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.evaluation.instrument import step_lengths
from bench_critic.real.instrument import (
    FOLDS,
    REAL_STEP_S,
    SEED,
    SIM_PROFILE,
    SIM_SCENARIO,
    WINDOWS,
    Executions,
    execution_spread,
    instrument_rows,
    learnability,
    matched_area,
    parse_authors_results,
    read_isrr_plan,
    spread_curve,
    table_executions,
)
from bench_critic.reports.sim_to_real import rebuild, spread_grid, step_edges, visit_edges
from bench_critic.reports.studies import write_study_manifest
from bench_critic.tracking.atomic import atomic_write

REPOSITORY = "avishais/t42_autonomous_system"
ISRR_DIR = "hand_control/plans/ISRR_submission"
RESULTS_FILES = tuple(f"hand_control/plans/results/{arm}.txt" for arm in ("naive", "robust"))
ISRR_ROW_S = 0.1  # the plans' rows: one action per 10 Hz tick of the rollout publisher
SCENARIO, PROFILE, HANDS = SIM_SCENARIO, SIM_PROFILE, ("padded", "rigid-palm")
REAL_NAME, ISRR_NAME, OURS_NAME = "real T42 cyl35", "real T42 (ISRR)", "ours (padded, horseshoe)"
EQUAL_PATH_MM, EQUAL_TIME_S = 15.0, 4.0


def git(git_dir: Path, *args: str) -> bytes:
    r = subprocess.run(["git", f"--git-dir={git_dir}", *args], capture_output=True)
    if r.returncode:
        raise SystemExit(f"git {' '.join(args)}: {r.stderr.decode().strip()}")
    return r.stdout


def source(path: str, commit: str, data: bytes) -> dict:
    return {"repository": REPOSITORY, "path": path, "commit": commit, "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest()}


def isrr_executions(git_dir: Path, commit: str) -> tuple[list, list[dict], list[str]]:
    """(Executions per plan, source records, skipped entries) of the ISRR folder at ``commit``."""
    entries = [line.split("\t", 1) for line in git(git_dir, "ls-tree", commit, f"{ISRR_DIR}/").decode().splitlines()]
    names = [path for _, path in entries]
    out, sources, skipped = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for path in sorted(p for p in names if p.endswith("_plan.pkl")):
            traj = path.removesuffix("_plan.pkl") + "_traj.txt"
            if traj not in names:
                skipped.append(f"{path} (no _traj.txt)")
                continue
            files = {}
            for p in (path, traj):
                data = git(git_dir, "show", f"{commit}:{p}")
                files[p] = Path(tmp) / Path(p).name
                files[p].write_bytes(data)
                sources.append(source(p, commit, data))
            out.append(read_isrr_plan(files[path], files[traj], system=ISRR_NAME))
        skipped += [f"{p}/ (another format: its actions were thinned to every third row before the rollouts, "
                    "so rollout rows do not align with its predicted trajectory)" for meta, p in entries
                    if meta.split()[1] == "tree"]
        skipped += [f"{p} (no _plan.pkl: not rolled out)" for p in names
                    if p.endswith("_plan.txt") and p.removesuffix(".txt") + ".pkl" not in names]
    return out, sources, skipped


def authors_check(git_dir: Path, commit: str, execs: list, sources: list[dict]) -> dict:
    """Our complete rollouts (before leaving frozen ones out) against the authors' own per-plan "% not failed"
    (``hand_control/plans/results/{naive,robust}.txt``: ``<plan>_plan: <% not failed>, <% reached>``): how many
    plans agree, and for those that do not, both shares (the authors' file's sources appended to ``sources``)."""
    theirs = {}
    for path in RESULTS_FILES:
        data = git(git_dir, "show", f"{commit}:{path}")
        sources.append(source(path, commit, data))
        theirs.update({name: not_failed for name, (not_failed, _) in parse_authors_results(data.decode()).items()})
    ours = {e.plan: 100 * execution_spread(e, max_frozen_share=1.1)["complete"] / len(e.rollouts) for e in execs}
    same = [p for p in ours if p in theirs and abs(ours[p] - theirs[p]) < 1e-9]
    return {"files": list(RESULTS_FILES), "plans": len(ours), "agree": len(same),
            "differ": [{"plan": p, "ours_pct": ours[p], "theirs_pct": theirs.get(p)} for p in ours if p not in same]}


def simulated(hand: str, cache_dir: Path):
    from bench_critic.data.store import Collector
    from bench_critic.executors import LocalExecutor
    from bench_critic.scenario import load_scenario

    sc = load_scenario(SCENARIO, PROFILE, hand=hand)
    pool = LocalExecutor(1)
    try:
        collector = Collector(sc, cache_dir, pool)
        return sc, collector.collect(), collector.key
    finally:
        pool.close()


# --------------------------------------------------------------------------- the figure's tables (derived values)


def step_histogram(data: dict) -> pd.DataFrame:
    """Per system, the non-failing step lengths counted on ``step_edges()`` (clipped into their range), from its
    first bin holding a step to its last."""
    edges = step_edges()
    rows = []
    for s, (ds, _) in data.items():
        counts, _ = np.histogram(np.clip(step_lengths(ds.table), edges[0], edges[-1]), bins=edges)
        used = np.flatnonzero(counts)
        rows += [{"system": s, "low_mm": edges[i], "high_mm": edges[i + 1], "steps": int(counts[i])}
                 for i in range(used[0], used[-1] + 1)] if len(used) else []
    return pd.DataFrame(rows)


def open_loop_curves(learn: dict) -> pd.DataFrame:
    """Per system and horizon, ``learnability_summary``'s mean curves: model and no-change RMSE, path covered."""
    return pd.DataFrame([{"system": s, "horizon": h, "model_mm": m, "zero_mm": z, "path_mm": p}
                         for s, lr in learn.items()
                         for h, (m, z, p) in enumerate(zip(lr["curve_model_mm"], lr["curve_zero_mm"],
                                                           lr["curve_path_mm"], strict=True))])


def visited_cells(data: dict) -> pd.DataFrame:
    """Per system, the cells of ``visit_edges()`` (about the median position) holding states, with their counts:
    the outline the figure draws, not the recorded points."""
    edges = visit_edges()
    centres = edges[:-1] + np.diff(edges) / 2
    rows = []
    for s, (ds, _) in data.items():
        xy = ds.table[["x_mm", "y_mm"]].to_numpy(float)
        counts, _, _ = np.histogram2d(*(xy - np.median(xy, axis=0)).T, bins=[edges, edges])
        rows += [{"system": s, "x_mm": centres[i], "y_mm": centres[j], "states": int(counts[i, j])}
                 for i, j in zip(*np.nonzero(counts), strict=True)]
    return pd.DataFrame(rows)


def spread_curves(execs: list[Executions]) -> pd.DataFrame:
    """Per plan, the start-aligned spread of its rollouts (``spread_curve``) at each ``spread_grid()`` point of
    the planned path it reached (no rows where fewer than two rollouts ran)."""
    grid = spread_grid()
    rows = []
    for ex in execs:
        path, sp = spread_curve(ex)
        ok = np.isfinite(sp)
        if ok.sum() <= 1:
            continue
        curve = np.interp(grid, path[ok], sp[ok], right=np.nan)
        rows += [{"system": ex.system, "plan": ex.plan, "path_mm": g, "spread_mm": v}
                 for g, v in zip(grid, curve, strict=True) if np.isfinite(v)]
    return pd.DataFrame(rows)


def write_csv(path: Path, table: pd.DataFrame, digits: int = 10) -> None:
    """``table`` as CSV with ``digits`` significant digits: 10 for the tables the README reads (so that no value it
    rounds lands on the other side of a rounding edge), 6 for those only the figure draws."""
    atomic_write(path, lambda q: table.to_csv(q, index=False, float_format=f"%.{digits}g"))


def write_study(out: Path, command: str, started: float | None, *, data: dict, keys: dict, learn: dict,
                learn_matched: dict, inst: pd.DataFrame, execs: list[Executions], check: dict, sources: list[dict],
                skipped: list[str], horseshoe: dict) -> str:
    """Write the study's tables, then its manifest (last table first, manifest last: complete), then the report
    (``bench_critic.reports.sim_to_real.rebuild``); return the README.

    ``data``: system -> (Dataset, control step in s), the real system first; ``keys``: system -> data key;
    ``learn`` / ``learn_matched``: system -> ``learnability`` result; ``execs``: the plans executed open loop."""
    out.mkdir(parents=True, exist_ok=True)
    spread = pd.DataFrame([execution_spread(e) for e in execs])
    spread["group"] = [f"{s} {v}" if s.startswith("real") else s for s, v in zip(spread["system"], spread["variant"],
                                                                                 strict=True)]
    write_csv(out / "instrument.csv", inst)
    write_csv(out / "spread.csv", spread)
    write_csv(out / "curves.csv", open_loop_curves(learn))
    write_csv(out / "step_lengths.csv", step_histogram(data), digits=6)
    write_csv(out / "visited_cells.csv", visited_cells(data), digits=6)
    write_csv(out / "spread_curves.csv", spread_curves(execs), digits=6)
    atomic_write(out / "authors_check.json", lambda q: q.write_text(json.dumps(check, indent=2) + "\n"))
    systems = [{"name": s, "real": s.startswith("real"), "control_step_s": float(step_s), "data_key": keys[s],
                "learnability_protocol": learn[s]["protocol"],
                "matched_protocol": learn_matched[s]["protocol"] if s in learn_matched else None}
               for s, (_, step_s) in data.items()]
    write_study_manifest(out, "sim_to_real", command, sources, started, scenario=SCENARIO, profile=PROFILE,
                         seed=SEED, folds=FOLDS, windows=WINDOWS, equal_path_mm=EQUAL_PATH_MM,
                         equal_time_s=EQUAL_TIME_S, isrr_row_s=ISRR_ROW_S, systems=systems, horseshoe=horseshoe,
                         skipped=skipped)
    return rebuild(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--recorded", type=Path, required=True, help="an import of the real cyl35 files")
    p.add_argument("--git-dir", type=Path, required=True, help="git directory of avishais/t42_autonomous_system")
    p.add_argument("--commit", required=True)
    p.add_argument("--cache-dir", type=Path, default=Path(".cache/bench-critic"))
    p.add_argument("--horseshoe", type=Path, default=Path("results/horseshoe/default"))
    p.add_argument("--out", type=Path, default=Path("results/sim-to-real"))
    args = p.parse_args(argv)
    started = time.time()
    command = "OMP_NUM_THREADS=1 python scripts/sim_to_real.py " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))

    from bench_critic.real.t42 import load_recorded
    from bench_critic.scenario import load_scenario
    from bench_critic.tracking.tables import read_table

    real = load_recorded(args.recorded)
    if any(s.get("commit") != args.commit for s in real.meta["sources"]):
        raise SystemExit(f"{args.recorded}: imported from another commit than {args.commit}")
    base = load_scenario(SCENARIO, PROFILE)
    data, keys = {REAL_NAME: (real, REAL_STEP_S)}, {REAL_NAME: real.meta["key"]}
    learn, learn_matched = {REAL_NAME: learnability(real, real.meta["key"], base, args.cache_dir, real=True)}, {}
    train_size = int(round(len(real.table) * (FOLDS - 1) / FOLDS))
    for hand in HANDS:
        sc, ds, key = simulated(hand, args.cache_dir)
        name = f"{hand} (sim, {PROFILE})"
        data[name], keys[name] = (ds, sc.hand.control.time_step_s * sc.hand.control.substeps), key
        learn[name] = learnability(ds, key, sc, args.cache_dir, real=False)
        learn_matched[name] = learnability(ds, key, sc, args.cache_dir, real=False, matched_transitions=train_size)
    rows = []
    for s, (ds, step_s) in data.items():
        area = None if s == REAL_NAME else matched_area(ds.table, len(real.table), np.random.default_rng(SEED))
        rows += instrument_rows(s, step_s, ds, learn[s], learn_matched.get(s), area)

    execs, isrr_sources, skipped = isrr_executions(args.git_dir, args.commit)
    ours = table_executions(read_table(args.horseshoe / "paths"), OURS_NAME)
    check = authors_check(args.git_dir, args.commit, execs, isrr_sources)
    hs = json.loads((args.horseshoe / "manifest.json").read_text())
    imported = sorted({(s["repository"], s["path"], s["commit"], s["sha256"], s.get("bytes"))
                       for s in real.meta["sources"]})
    sources = [dict(zip(("repository", "path", "commit", "sha256", "bytes"), s, strict=True)) for s in imported]
    readme = write_study(args.out, command, started, data=data, keys=keys, learn=learn, learn_matched=learn_matched,
                         inst=pd.DataFrame(rows), execs=execs + ours, check=check, sources=sources + isrr_sources,
                         skipped=skipped, horseshoe={"path": str(args.horseshoe), "profile": hs.get("profile"),
                                                     "commit": hs.get("git", {}).get("commit")})
    print(readme)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
