"""Sim-to-real instrument (issue 24, item 2): the real Model-T42 recordings beside both simulated hands.

    OMP_NUM_THREADS=1 python scripts/sim_to_real.py --recorded /tmp/t42store \\
        --git-dir /work/.mirror/avishais+t42_autonomous_system/repo/.git \\
        --commit c5a5cc8dbf86691d9a88e6a696c5b8d51829e76f --cache-dir /tmp/h5cache --out results/sim-to-real

reads an import of the real cyl35 recordings (``bench-critic import t42``, docs/real_t42.md), the quick-profile
horseshoe data of both simulated hands (collected or reused from ``--cache-dir``), the authors' ISRR plans and
their ten real open-loop rollouts each (from a clone of ``avishais/t42_autonomous_system`` at ``--commit``; a
bare git directory is enough) and our horseshoe study's plans and rollouts (``--horseshoe``), and writes under
``--out``: ``instrument.csv`` (one row per system and figure), ``spread.csv`` (one row per plan),
``sim_to_real.png`` (+ ``.pdf``) and ``README.md``. The computation is ``bench_critic/real/instrument.py``; no
raw data from the authors' files are written.
"""

from __future__ import annotations

import argparse
import hashlib
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.real.instrument import (
    HORIZONS,
    at_path,
    episode_folds,
    execution_spread,
    instrument_rows,
    learnability_summary,
    matched_area,
    model_errors,
    read_isrr_plan,
    spread_curve,
    table_executions,
)
from bench_critic.reports.intervals import bootstrap_mean_ci
from bench_critic.tracking.atomic import atomic_write, atomic_write_text
from bench_critic.tracking.provenance import git_state, host_info

REPOSITORY = "avishais/t42_autonomous_system"
ISRR_DIR = "hand_control/plans/ISRR_submission"
REAL_STEP_S = 0.4  # the actor's 2.5 Hz commands (the import's control step)
ISRR_ROW_S = 0.1  # the plans' rows: one action per 10 Hz tick of the rollout publisher
SCENARIO, PROFILE, HANDS = "scenarios/horseshoe.yaml", "quick", ("padded", "rigid-palm")
FOLDS, WINDOWS, SEED = 4, 1000, 1
EQUAL_PATH_MM = 15.0


def git(git_dir: Path, *args: str) -> bytes:
    r = subprocess.run(["git", f"--git-dir={git_dir}", *args], capture_output=True)
    if r.returncode:
        raise SystemExit(f"git {' '.join(args)}: {r.stderr.decode().strip()}")
    return r.stdout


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
                sources.append({"repository": REPOSITORY, "path": p, "commit": commit, "bytes": len(data),
                                "sha256": hashlib.sha256(data).hexdigest()})
            out.append(read_isrr_plan(files[path], files[traj], system="real T42 (ISRR)"))
        skipped += [f"{p}/ (another format: its actions were thinned to every third row before the rollouts, "
                    "so rollout rows do not align with its predicted trajectory)" for meta, p in entries
                    if meta.split()[1] == "tree"]
        skipped += [f"{p} (no _plan.pkl: not rolled out)" for p in names
                    if p.endswith("_plan.txt") and p.removesuffix(".txt") + ".pkl" not in names]
    return out, sources, skipped


def authors_check(git_dir: Path, commit: str, execs: list, sources: list[dict]) -> str:
    """Our complete rollouts (before leaving frozen ones out) against the authors' own per-plan "% not failed"
    (``hand_control/plans/results/{naive,robust}.txt``: ``<plan>_plan: <% not failed>, <% reached>``)."""
    from bench_critic.real.instrument import execution_spread, parse_authors_results

    theirs = {}
    for arm in ("naive", "robust"):
        path = f"hand_control/plans/results/{arm}.txt"
        data = git(git_dir, "show", f"{commit}:{path}")
        sources.append({"repository": REPOSITORY, "path": path, "commit": commit, "bytes": len(data),
                        "sha256": hashlib.sha256(data).hexdigest()})
        theirs.update({name: not_failed for name, (not_failed, _) in parse_authors_results(data.decode()).items()})
    ours = {e.plan: 100 * execution_spread(e, max_frozen_share=1.1)["complete"] / len(e.rollouts) for e in execs}
    same = [p for p in ours if p in theirs and abs(ours[p] - theirs[p]) < 1e-9]
    differ = [f"{p} (ours {ours[p]:.0f} %, theirs {theirs.get(p, float('nan')):.0f} %)" for p in ours if p not in same]
    return (f"cross-check: counting frozen rollouts as the authors did, our complete rollouts equal their "
            f"'% not failed' (results/naive.txt, robust.txt) for {len(same)} of {len(ours)} plans"
            + (f"; differ: {', '.join(differ)}" if differ else ""))


def simulated(hand: str, cache_dir: Path):
    from bench_critic.data.store import Collector
    from bench_critic.executors import LocalExecutor
    from bench_critic.scenario import load_scenario

    sc = load_scenario(SCENARIO, PROFILE, hand=hand)
    collector = Collector(sc, cache_dir, LocalExecutor(1))
    return sc, collector.collect(), collector.key


def learnability(dataset, key, sc, cache_dir, real: bool, matched_transitions: int | None = None) -> dict:
    """Real: ``FOLDS``-fold cross-validation over episodes (16 are too few for one split). Simulated: the
    instrument's split (H_model trains, H_critic is held out); with ``matched_transitions`` the model trains on
    a seeded subset of H_model with about that many transitions (the real folds' training size)."""
    from bench_critic.data.store import split_episodes
    from bench_critic.models.fitting import transition_model
    from bench_critic.seeding import generator

    horizon = max(HORIZONS)
    if real:
        parts = []
        for k, held in enumerate(episode_folds(dataset.episode_ids, FOLDS, generator(SEED, "sim-to-real:folds"))):
            train = np.setdiff1d(dataset.episode_ids, held)
            model = transition_model(dataset, key, train, sc.models, SEED, "single", cache_dir, name=f"cv{k}of{FOLDS}")
            parts.append(model_errors(model, dataset.subset(held), horizon, WINDOWS // FOLDS,
                                      generator(SEED, "sim-to-real:windows", k)))
        out = learnability_summary(parts, rng=generator(SEED, "sim-to-real:boot"))
        out["protocol"] = f"{FOLDS}-fold cross-validation over the {len(dataset.episode_ids)} episodes"
        return out
    model_eps, held = split_episodes(dataset.episode_ids, sc.data.split.model_fraction, sc.seed)
    name = "model"
    if matched_transitions:
        sizes = dataset.table.groupby("episode").size()
        order = generator(SEED, "sim-to-real:matched").permutation(model_eps)
        n_eps = int(np.searchsorted(np.cumsum(sizes.loc[order].to_numpy()), matched_transitions)) + 1
        model_eps = np.sort(order[:n_eps])
        name = f"matched{matched_transitions}"
    model = transition_model(dataset, key, model_eps, sc.models, sc.seed, "single", cache_dir, name=name)
    part = model_errors(model, dataset.subset(held), horizon, WINDOWS, generator(SEED, "sim-to-real:windows"))
    out = learnability_summary([part], rng=generator(SEED, "sim-to-real:boot"))
    out["protocol"] = (f"trained on {len(model_eps)} H_model episodes ({int(dataset.subset(model_eps).table.shape[0])} "
                       f"transitions), {len(held)} H_critic episodes held out")
    return out


def spread_summary(spread: pd.DataFrame) -> list[str]:
    figs = [("planned_path_mm", "planned path (mm)", 1), ("planned_steps", "planned steps", 0),
            ("rollouts", "rollouts kept", 1), ("frozen", "rollouts left out: position frozen (lost track)", 1),
            ("complete_share", "kept rollouts complete, not failed (%)", 0),
            ("start_spread_mm", "spread at the start (mm)", 2), ("final_spread_mm", "spread at the end (mm)", 2),
            ("final_spread_aligned_mm", "spread at the end, start-aligned (mm)", 2),
            ("final_spread_aligned_per_mm", "... per mm of planned path", 3),
            ("rmse_to_plan_mm", "RMSE to the predicted trajectory (mm)", 2),
            ("rmse_to_plan_aligned_mm", "RMSE to the predicted trajectory, start-aligned (mm)", 2),
            ("rmse_to_plan_aligned_per_mm", "... per mm of planned path", 3),
            ("final_error_aligned_mm", "end-point error to the prediction, start-aligned (mm)", 2)]
    spread = spread.assign(complete_share=100 * spread["complete"] / spread["rollouts"])
    groups = [(g, d) for g, d in spread.groupby("group", sort=False)]
    lines = ["| per plan: mean [95 % CI] (n plans) | " + " | ".join(g for g, _ in groups) + " |",
             "| --- |" + " --- |" * len(groups)]
    for col, label, dig in figs:
        cells = []
        for _, d in groups:
            m, lo, hi, n = bootstrap_mean_ci(d[col].to_numpy(float), seed=SEED)
            cells.append(f"{m:.{dig}f} [{lo:.{dig}f}, {hi:.{dig}f}] ({n})" if np.isfinite(lo) else f"{m:.{dig}f} ({n})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def instrument_table(inst: pd.DataFrame, systems: list[str]) -> list[str]:
    lines = ["| figure | " + " | ".join(systems) + " |", "| --- |" + " --- |" * len(systems)]
    for fig in dict.fromkeys(inst["figure"]):
        cells = []
        for s in systems:
            r = inst[(inst["system"] == s) & (inst["figure"] == fig)]
            if r.empty:
                cells.append("")
                continue
            v, lo, hi = r.iloc[0][["value", "low", "high"]]
            big = max(abs(x) for x in (v, lo, hi) if np.isfinite(x))
            d = 0 if big >= 1000 or float(v).is_integer() else 1 if big >= 20 else 2 if big >= 0.5 else 3
            text = "" if not np.isfinite(v) else f"{v:,.{d}f}"
            if np.isfinite(lo):
                text += (" " if text else "") + (f"[{lo:,.{d}f}, {hi:,.{d}f}]" if np.isfinite(hi) else f"({lo:.3f})")
            cells.append(text)
        lines.append(f"| {fig} | " + " | ".join(cells) + " |")
    return lines


def figure(out: Path, data: dict, learn: dict, execs: list, spread: pd.DataFrame) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bench_critic.evaluation.instrument import step_lengths
    colors = dict(zip(data, ("k", "tab:blue", "tab:orange"), strict=False))
    fig, ax = plt.subplots(2, 3, figsize=(16, 9.5))
    for s, (ds, step_s) in data.items():
        d = np.sort(np.clip(step_lengths(ds.table), 1e-4, None))
        ax[0, 0].plot(d, np.arange(1, len(d) + 1) / len(d), color=colors[s], label=f"{s} ({step_s:g} s step)")
        lr = learn[s]
        h = np.arange(len(lr["curve_model_mm"]))[1:]
        ax[0, 1].plot(h, lr["curve_model_mm"][1:], color=colors[s], label=f"{s}: model")
        ax[0, 1].plot(h, lr["curve_zero_mm"][1:], color=colors[s], ls=":", label=f"{s}: no change")
        xy = ds.table[["x_mm", "y_mm"]].to_numpy(float)
        xy = xy - np.median(xy, axis=0)
        edges = np.arange(-100, 102, 2.0)  # the visited 2 mm cells' outline: a count, not the recorded points
        occupied, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=[edges, edges])
        ax[0, 2].contour(edges[:-1] + 1, edges[:-1] + 1, (occupied > 0).T.astype(float), levels=[0.5],
                         colors=[colors[s]], linewidths=1)
        ax[0, 2].plot([], [], color=colors[s], label=s)
    ax[0, 0].set(xscale="log", xlabel="object step length per control step (mm; 0 shown at 1e-4)",
                 ylabel="share of steps at most this long", title="(a) step lengths (non-failing steps)")
    ax[0, 0].axvline(1.0, color="grey", lw=0.8)
    ax[0, 1].set(xlabel="open-loop steps (each system's own step)", ylabel="position RMSE (mm)", xscale="log",
                 yscale="log",
                 title="(b) open loop from recorded starts, recorded actions")
    ax[0, 2].set(xlabel="x - median (mm)", ylabel="y - median (mm)", aspect="equal",
                 title="(c) visited 2 mm cells, outline (real: camera frame)")
    for a in ax[0]:
        a.legend(fontsize=7)
    groups = {"real T42 (ISRR)": "k", "ours (padded, horseshoe)": "tab:blue"}
    grid = np.linspace(0, 100, 101)
    for system, color in groups.items():
        curves = []
        for ex in (e for e in execs if e.system == system):
            path, sp = spread_curve(ex)
            ax[1, 0].plot(path, sp, color=color, alpha=0.15, lw=0.6)
            ok = np.isfinite(sp)
            curves.append(np.interp(grid, path[ok], sp[ok], right=np.nan) if ok.sum() > 1
                          else np.full_like(grid, np.nan))
        curves = np.array(curves)
        enough = np.sum(np.isfinite(curves), axis=0) >= 5
        median = np.full(len(grid), np.nan)
        median[enough] = np.nanmedian(curves[:, enough], axis=0)
        ax[1, 0].plot(grid, median, color=color, lw=2, label=f"{system}: median (>= 5 plans)")
        d = spread[spread["system"] == system]
        ax[1, 1].scatter(d["planned_path_mm"], d["rmse_to_plan_aligned_mm"], s=12, color=color, alpha=0.6, label=system)
    ax[1, 0].set(xlabel="planned path travelled (mm)", ylabel="RMS spread between rollouts, start-aligned (mm)",
                 title="(d) spread of repeated open-loop rollouts", xlim=(0, 100))
    ax[1, 1].set(xlabel="planned path length (mm)", ylabel="RMSE to the predicted trajectory, start-aligned (mm)",
                 title="(e) rollouts vs the model's prediction, per plan")
    groups_present = [g for g in dict.fromkeys(spread["group"])]
    ax[1, 2].boxplot([spread.loc[spread["group"] == g, "final_spread_aligned_per_mm"].dropna() for g in groups_present],
                     showfliers=True)
    ax[1, 2].set_xticks(range(1, len(groups_present) + 1), [g.replace(" (", "\n(") for g in groups_present], fontsize=7)
    ax[1, 2].set(ylabel="end spread (start-aligned) per mm of planned path", title="(f) spread per mm of path")
    for a in ax[1, :2]:
        a.legend(fontsize=7)
    fig.tight_layout()
    atomic_write(out / "sim_to_real.png", lambda q: fig.savefig(q, dpi=110, format="png"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--recorded", type=Path, required=True, help="an import of the real cyl35 files")
    p.add_argument("--git-dir", type=Path, required=True, help="git directory of avishais/t42_autonomous_system")
    p.add_argument("--commit", required=True)
    p.add_argument("--cache-dir", type=Path, default=Path(".cache/bench-critic"))
    p.add_argument("--horseshoe", type=Path, default=Path("results/horseshoe/default"))
    p.add_argument("--out", type=Path, default=Path("results/sim-to-real"))
    args = p.parse_args(argv)

    from bench_critic.real.t42 import load_recorded
    from bench_critic.scenario import load_scenario
    from bench_critic.tracking.tables import read_table

    real = load_recorded(args.recorded)
    if any(s.get("commit") != args.commit for s in real.meta["sources"]):
        raise SystemExit(f"{args.recorded}: imported from another commit than {args.commit}")
    base = load_scenario(SCENARIO, PROFILE)
    data, learn, learn_matched, keys, scen = {"real T42 cyl35": (real, REAL_STEP_S)}, {}, {}, {}, {}
    learn["real T42 cyl35"] = learnability(real, real.meta["key"], base, args.cache_dir, real=True)
    train_size = int(round(len(real.table) * (FOLDS - 1) / FOLDS))
    for hand in HANDS:
        sc, ds, key = simulated(hand, args.cache_dir)
        name = f"{hand} (sim, {PROFILE})"
        step_s = sc.hand.control.time_step_s * sc.hand.control.substeps
        data[name], keys[name], scen[name] = (ds, step_s), key, sc
        learn[name] = learnability(ds, key, sc, args.cache_dir, real=False)
        learn_matched[name] = learnability(ds, key, sc, args.cache_dir, real=False, matched_transitions=train_size)
    rows = []
    for s, (ds, step_s) in data.items():
        area = None if s.startswith("real") else matched_area(ds.table, len(real.table), np.random.default_rng(SEED))
        rows += instrument_rows(s, step_s, ds, learn[s], learn_matched.get(s), area)
    inst = pd.DataFrame(rows)

    execs, sources, skipped = isrr_executions(args.git_dir, args.commit)
    paths = read_table(args.horseshoe / "paths")
    ours = table_executions(paths, "ours (padded, horseshoe)")
    spread = pd.DataFrame([execution_spread(e) for e in execs + ours])
    spread["group"] = [f"{s} {v}" if s.startswith("real") else s for s, v in zip(spread["system"], spread["variant"],
                                                                                 strict=True)]
    check = authors_check(args.git_dir, args.commit, execs, sources)

    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / "instrument.csv", lambda q: inst.to_csv(q, index=False, float_format="%.6g"))
    atomic_write(args.out / "spread.csv", lambda q: spread.to_csv(q, index=False, float_format="%.6g"))
    figure(args.out, data, learn, execs + ours, spread)
    spread = pd.concat([spread, spread[spread["system"].str.startswith("real")].assign(group="real T42 (ISRR) all")])
    import json

    manifest = json.loads((args.horseshoe / "manifest.json").read_text())
    readme = report(args, inst, spread, data, learn, learn_matched, keys, real, sources, skipped, manifest, check)
    atomic_write_text(args.out / "README.md", readme)
    print(readme)
    return 0


def report(args, inst, spread, data, learn, learn_matched, keys, real, sources, skipped, manifest, check) -> str:
    from bench_critic.reports.common import fmt_number

    systems = list(data)
    g, h = git_state(), host_info()
    cmd = "OMP_NUM_THREADS=1 python scripts/sim_to_real.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    protocols = "\n".join(f"- {s}: {learn[s]['protocol']}" + (f"; data-matched: {learn_matched[s]['protocol']}"
                                                                 if s in learn_matched else "") for s in systems)
    src = sorted({(s["repository"], s["path"], s["commit"], s["sha256"]) for s in real.meta["sources"]})
    src_rows = [f"| {r} | `{p}` | `{c[:12]}` | `{sha}` |" for r, p, c, sha in src]
    src_rows += [f"| {s['repository']} | `{s['path']}` | `{s['commit'][:12]}` | `{s['sha256']}` |" for s in sources]
    steps = {s: d for s, (_, d) in data.items()}
    at4 = {s: learn[s]["curve_model_mm"][int(round(4.0 / d))] for s, d in steps.items()
           if int(round(4.0 / d)) < len(learn[s]["curve_model_mm"])}
    equal_path = {s: at_path(learn[s], EQUAL_PATH_MM) for s in systems}
    lines = [
        "# Sim-to-real: the instrument on the real Model-T42 beside our simulated hands",
        "",
        f"Command (repository root): `{cmd}`  ",
        f"Code: bench-critic at `{g['commit']}`{' (uncommitted changes in the tree)' if g['dirty'] else ''}; "
        f"machine: {h['cpu']}, {h['cores']} cores, {h['os']}.  ",
        f"Simulated data: `{SCENARIO}`, **profile `{PROFILE}`** (not the committed default profile), root seed 1, "
        f"data keys {', '.join(f'{k}: `{v}`' for k, v in keys.items())}. Real data: an import of the cyl35 recordings "
        f"(`bench-critic import t42`, key `{real.meta['key']}`, docs/real_t42.md). Repeated executions: the authors' "
        f"ISRR plans (real hand) and our `{args.horseshoe}` study (padded hand, profile "
        f"`{manifest.get('profile')}`, commit `{str(manifest.get('git', {}).get('commit'))[:12]}`).",
        "",
        "**Control steps.** Real: one step = one actuator command, 2.5 Hz (0.4 s; the import's step, 4 recorder "
        "rows). Simulated hands: 0.05 s (1 ms physics x 50 substeps, from the scenario). The ISRR plans and their "
        "rollouts: one row per 10 Hz tick (0.1 s), the rate the authors' publisher sent actions at (their actor "
        "still changes the servo command at 2.5 Hz). Every figure per step is at the system's own step.",
        "",
        "## The instrument",
        "",
        "Values; in brackets an interval or range: for step lengths the named percentiles, for the workspace the "
        "1st-99th percentile coordinates, for loads the 1st-99th percentile, for the learnability ratio and open-loop "
        "RMSE a 95 % percentile interval from resampling whole held-out episodes, for the matched area the range "
        "over draws. Loads: newtons on the simulators, raw servo units x 15/280 on the real hand (not newtons; "
        "docs/real_t42.md).",
        "",
        *instrument_table(inst, systems),
        "",
        "Learnability protocol (the scenario's transition model, 128 x 2 MLP, default training, seed 1):",
        protocols,
        "",
        "At equal time, 4 s of open loop: " + "; ".join(f"{s} {fmt_number(v, 2)} mm" for s, v in at4.items())
        + " (real: 10 steps, simulated: 80 steps). After the object covered "
        f"{EQUAL_PATH_MM:g} mm of path on average: "
        + "; ".join(f"{s} {fmt_number(v['position_rmse_mm'], 2)} mm at {v['horizon']} steps (no change "
                    f"{fmt_number(v['zero_change_rmse_mm'], 1)} mm)" for s, v in equal_path.items() if v) + ".",
        "",
        "## Repeated open-loop executions",
        "",
        "Each plan was executed open loop ten times: on the real hand after a fresh regrasp each time (the ISRR "
        "plans), on our padded hand after a fresh reset with the scenario's per-reset variation. Rows are aligned by "
        "step index (row t = after t actions). *Spread*: RMS distance of the rollouts to their centroid; *at the "
        "end*: among the complete rollouts (at most 2 rows short of the predicted trajectory), at the last step they "
        "all reach. *Start-aligned*: each rollout shifted to start where the plan starts, so that the regrasp's "
        "offset is not counted. *Per mm*: divided by the predicted trajectory's path length.",
        "",
        *spread_summary(spread),
        "",
        "Skipped in the ISRR folder: " + "; ".join(f"`{s}`" for s in skipped) + ".",
        "",
        check[0].upper() + check[1:] + ".",
        "",
        "![sim-to-real](sim_to_real.png)",
        "",
        "(a) step lengths per control step; (b) open-loop position RMSE of the model (solid) and of predicting no "
        "change (dotted) against the horizon, each at its own step; (c) outline of the visited 2 mm cells about "
        "the median position; (d) spread between start-aligned rollouts against the planned path travelled "
        "(thin: plans, thick: median); (e) "
        "per plan, the start-aligned RMSE to the predicted trajectory against its length; (f) end spread per mm.",
        "",
        "## What the numbers mean, and what they cannot tell",
        "",
        "- The real data are 16 episodes of scripted test paths and keyboard sessions, the simulated ones 128 random-"
        "action episodes: different policies visit different places at different speeds. Workspace extent and area "
        "say where each *dataset* went, not what each hand can reach; the matched area compares equal state counts.",
        "- Steps differ 8-fold in duration (0.4 s vs 0.05 s), so step lengths and k-step errors are not comparable "
        "as raw numbers; the median speed, the error per mm of path covered and the 4 s comparison are.",
        "- Real positions are camera readings (pixel-quantised, ~0.4 mm in x, repeated frames): the one-step "
        "no-change error and the learnability ratio include that noise, which no model can predict. A ratio near 1 "
        "there means 'one step moves about as much as the camera jitters', not 'nothing to learn'; the open-loop "
        "error against no change says more.",
        "- The real model learns from ~5 k transitions per fold, the simulated ones from their H_model "
        "(~14-16 k); the data-matched rows train the simulated model on about as many transitions as a real fold.",
        "- Open-loop windows are drawn from episodes at least 100 regular steps long; windows of one episode "
        "overlap, so the intervals resample episodes, not windows.",
        "- The ISRR rollouts were recorded at 10 Hz with the camera's repeated frames and noise left in; their "
        "plans come from the authors' model (trained on their 328 k-point data set), ours from our quick model on "
        "our hand: the RMSE to the prediction measures model and hand together. Real rollouts regrasp (start "
        "spread); the start-aligned figures remove the offset but not a different grasp's different dynamics.",
        "- 'Steps > 1 mm' looks for snaps at each system's own resolution: a real step lasts eight simulated ones, "
        "so the shares are not one test at a common time scale.",
        "- The end spread counts the complete rollouts only: on the real hand about 60 % fail (drop) on the way, so "
        "it is the survivors' spread; plans with fewer than two complete rollouts have none (n in the table). "
        "Rollouts frozen in place for more than half their rows (a lost camera track) are left out.",
        "- Nothing here is a statistical test of sim-vs-real; the intervals are descriptive.",
        "",
        "## Sources (read, not copied; no raw data are committed here)",
        "",
        "| repository | path | commit | sha256 |",
        "| --- | --- | --- | --- |",
        *src_rows,
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
