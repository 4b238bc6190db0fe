"""The sim-to-real study's report (``scripts/sim_to_real.py``): ``README.md`` and ``sim_to_real.png`` rebuilt from
the study directory's tables and ``manifest.json`` alone (``bench-critic report results/sim-to-real``).

Tables the script writes: ``instrument.csv`` (system, figure, value, low, high), ``spread.csv`` (one row per plan
executed open loop), ``curves.csv`` (per system and open-loop horizon: the model's and no change's position RMSE
and the path covered), ``step_lengths.csv`` (per system, a histogram of the step lengths on log-spaced bins),
``visited_cells.csv`` (per system, the ``VISIT_CELL_MM`` cells its states visited, about their median, with a count),
``spread_curves.csv`` (per plan, the rollouts' spread on a ``SPREAD_GRID_MM`` grid of the planned path) and
``authors_check.json`` (our complete rollouts against the authors' own counts); settings, data keys, skipped files
and sources in the manifest (``bench_critic.reports.studies.write_study_manifest``). No raw data from the authors'
files are among them. The header helpers and ``instrument_table`` serve ``bench_critic/reports/observation_model.py``
too.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.real.instrument import at_path
from bench_critic.reports.common import fmt_number
from bench_critic.reports.intervals import bootstrap_mean_ci
from bench_critic.reports.studies import sources_table, study_header
from bench_critic.tracking.atomic import atomic_write, atomic_write_text, read_json_object

STEP_BINS_PER_DECADE, STEP_RANGE_MM = 40, (1e-4, 1e2)  # step_lengths.csv's bins; lengths clipped into the range
VISIT_CELL_MM, VISIT_HALF_RANGE_MM = 2.0, 100.0  # visited_cells.csv's grid about the median position
SPREAD_GRID_MM = 1.0  # spread_curves.csv: one value per mm of planned path
SPREAD_GRID_MAX_MM = 100.0
MEDIAN_MIN_PLANS = 5  # the figure's median spread curve where at least this many plans have a value
FIGURE = "sim_to_real.png"


def step_edges() -> np.ndarray:
    """The bin edges (mm) of ``step_lengths.csv``: ``STEP_BINS_PER_DECADE`` log-spaced bins per decade."""
    lo, hi = np.log10(STEP_RANGE_MM)
    return np.logspace(lo, hi, int(round((hi - lo) * STEP_BINS_PER_DECADE)) + 1)


def visit_edges() -> np.ndarray:
    """The cell edges (mm, both axes, about the median position) of ``visited_cells.csv``."""
    return np.arange(-VISIT_HALF_RANGE_MM, VISIT_HALF_RANGE_MM + VISIT_CELL_MM, VISIT_CELL_MM)


def spread_grid() -> np.ndarray:
    """The planned-path grid (mm) of ``spread_curves.csv``."""
    return np.linspace(0.0, SPREAD_GRID_MAX_MM, int(round(SPREAD_GRID_MAX_MM / SPREAD_GRID_MM)) + 1)


# --------------------------------------------------------------------------- shared by the studies' reports


def instrument_table(inst: pd.DataFrame, systems: list[str]) -> list[str]:
    """``instrument.csv`` as a markdown table, one column per system (intervals in brackets, digits by size)."""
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


def protocol_lines(systems: list[dict]) -> str:
    """One line per system: how its learnability figures were trained and scored (the manifest's ``systems``)."""
    return "\n".join(f"- {s['name']}: {s['learnability_protocol']}"
                     + (f"; data-matched: {s['matched_protocol']}" if s.get("matched_protocol") else "")
                     for s in systems)


# --------------------------------------------------------------------------- the study's own tables


def spread_summary(spread: pd.DataFrame, seed: int) -> list[str]:
    """Per group of plans, the mean [bootstrap 95 % CI] (n plans) of ``spread.csv``'s figures."""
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
            m, lo, hi, n = bootstrap_mean_ci(d[col].to_numpy(float), seed=seed)
            cells.append(f"{m:.{dig}f} [{lo:.{dig}f}, {hi:.{dig}f}] ({n})" if np.isfinite(lo) else f"{m:.{dig}f} ({n})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def with_all_real(spread: pd.DataFrame) -> pd.DataFrame:
    """``spread`` with every real plan once more in a group of its own ("real T42 (ISRR) all")."""
    real = spread[spread["system"].str.startswith("real")]
    return pd.concat([spread, real.assign(group=f"{real['system'].iloc[0]} all")]) if len(real) else spread


def curve_summary(curves: pd.DataFrame, system: str) -> dict:
    """``curves.csv``'s rows of ``system`` as ``learnability_summary``'s curve fields (for ``at_path``)."""
    d = curves[curves["system"] == system].sort_values("horizon")
    return {"curve_model_mm": d["model_mm"].tolist(), "curve_zero_mm": d["zero_mm"].tolist(),
            "curve_path_mm": d["path_mm"].tolist()}


def check_line(check: dict) -> str:
    """``authors_check.json`` as the README's cross-check sentence."""
    pct = lambda v: "NA" if v is None else f"{v:.0f}"  # noqa: E731
    differ = [f"{d['plan']} (ours {pct(d['ours_pct'])} %, theirs {pct(d['theirs_pct'])} %)" for d in check["differ"]]
    files = ", ".join("/".join(Path(f).parts[-2:]) for f in check["files"])
    return (f"Cross-check: counting frozen rollouts as the authors did, our complete rollouts equal their "
            f"'% not failed' ({files}) for {check['agree']} of {check['plans']} plans"
            + (f"; differ: {', '.join(differ)}" if differ else "") + ".")


def figure(out: Path, systems: list[dict], steps: pd.DataFrame, curves: pd.DataFrame, cells: pd.DataFrame,
           spread_curves: pd.DataFrame, spread: pd.DataFrame) -> None:
    """``sim_to_real.png`` from the tables: (a) step-length CDFs, (b) open-loop curves, (c) visited cells' outlines,
    (d) spread curves, (e) RMSE to the prediction per plan, (f) end spread per mm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = dict(zip((s["name"] for s in systems), ("k", "tab:blue", "tab:orange"), strict=False))
    fig, ax = plt.subplots(2, 3, figsize=(16, 9.5))
    centres = visit_edges()[:-1] + VISIT_CELL_MM / 2
    index = {round(float(c), 6): i for i, c in enumerate(centres)}
    for sys_ in systems:
        s = sys_["name"]
        h = steps[steps["system"] == s]
        cdf = np.r_[0.0, np.cumsum(h["steps"].to_numpy(float)) / h["steps"].sum()]
        ax[0, 0].plot(np.r_[h["low_mm"].to_numpy(float)[:1], h["high_mm"].to_numpy(float)], cdf, color=colors[s],
                      label=f"{s} ({sys_['control_step_s']:g} s step)")
        c = curves[(curves["system"] == s) & (curves["horizon"] >= 1)].sort_values("horizon")
        ax[0, 1].plot(c["horizon"], c["model_mm"], color=colors[s], label=f"{s}: model")
        ax[0, 1].plot(c["horizon"], c["zero_mm"], color=colors[s], ls=":", label=f"{s}: no change")
        occupied = np.zeros((len(centres), len(centres)))
        v = cells[cells["system"] == s]
        for x, y in zip(v["x_mm"], v["y_mm"], strict=True):
            occupied[index[round(float(x), 6)], index[round(float(y), 6)]] = 1.0
        ax[0, 2].contour(centres, centres, occupied.T, levels=[0.5], colors=[colors[s]], linewidths=1)
        ax[0, 2].plot([], [], color=colors[s], label=s)
    ax[0, 0].set(xscale="log", xlabel="object step length per control step (mm; 0 shown at 1e-4)",
                 ylabel="share of steps at most this long", title="(a) step lengths (non-failing steps)")
    ax[0, 0].axvline(1.0, color="grey", lw=0.8)
    ax[0, 1].set(xlabel="open-loop steps (each system's own step)", ylabel="position RMSE (mm)", xscale="log",
                 yscale="log", title="(b) open loop from recorded starts, recorded actions")
    ax[0, 2].set(xlabel="x - median (mm)", ylabel="y - median (mm)", aspect="equal",
                 title=f"(c) visited {VISIT_CELL_MM:g} mm cells, outline (real: camera frame)")
    for a in ax[0]:
        a.legend(fontsize=7)
    grid = spread_grid()
    for system, color in zip(dict.fromkeys(spread_curves["system"]), ("k", "tab:blue", "tab:orange"), strict=False):
        d = spread_curves[spread_curves["system"] == system]
        for _, p in d.groupby("plan", sort=False):
            ax[1, 0].plot(p["path_mm"], p["spread_mm"], color=color, alpha=0.15, lw=0.6)
        wide = d.pivot(index="plan", columns="path_mm", values="spread_mm").reindex(columns=grid).to_numpy(float)
        enough = np.sum(np.isfinite(wide), axis=0) >= MEDIAN_MIN_PLANS
        median = np.full(len(grid), np.nan)
        median[enough] = np.nanmedian(wide[:, enough], axis=0)
        ax[1, 0].plot(grid, median, color=color, lw=2, label=f"{system}: median (>= {MEDIAN_MIN_PLANS} plans)")
        e = spread[spread["system"] == system]
        ax[1, 1].scatter(e["planned_path_mm"], e["rmse_to_plan_aligned_mm"], s=12, color=color, alpha=0.6,
                         label=system)
    ax[1, 0].set(xlabel="planned path travelled (mm)", ylabel="RMS spread between rollouts, start-aligned (mm)",
                 title="(d) spread of repeated open-loop rollouts", xlim=(0, SPREAD_GRID_MAX_MM))
    ax[1, 1].set(xlabel="planned path length (mm)", ylabel="RMSE to the predicted trajectory, start-aligned (mm)",
                 title="(e) rollouts vs the model's prediction, per plan")
    groups = list(dict.fromkeys(spread["group"]))
    ax[1, 2].boxplot([spread.loc[spread["group"] == g, "final_spread_aligned_per_mm"].dropna() for g in groups],
                     showfliers=True)
    ax[1, 2].set_xticks(range(1, len(groups) + 1), [g.replace(" (", "\n(") for g in groups], fontsize=7)
    ax[1, 2].set(ylabel="end spread (start-aligned) per mm of planned path", title="(f) spread per mm of path")
    for a in ax[1, :2]:
        a.legend(fontsize=7)
    fig.tight_layout()
    # No "Software" entry (the matplotlib version) in the PNG: a rebuild is byte-identical to the script's figure.
    atomic_write(out / FIGURE, lambda q: fig.savefig(q, dpi=110, format="png", metadata={"Software": None}))
    plt.close(fig)


def rebuild(out_dir: str | Path) -> str:
    """Write ``README.md`` and ``sim_to_real.png`` in ``out_dir`` from its tables and manifest; return the README."""
    out = Path(out_dir)
    m = read_json_object(out / "manifest.json", "study manifest")
    inst = pd.read_csv(out / "instrument.csv")
    spread = pd.read_csv(out / "spread.csv")
    curves = pd.read_csv(out / "curves.csv")
    check = json.loads((out / "authors_check.json").read_text())
    figure(out, m["systems"], pd.read_csv(out / "step_lengths.csv"), curves, pd.read_csv(out / "visited_cells.csv"),
           pd.read_csv(out / "spread_curves.csv"), spread)
    readme = "\n".join(report_lines(m, inst, with_all_real(spread), curves, check))
    atomic_write_text(out / "README.md", readme)
    return readme


def report_lines(m: dict, inst: pd.DataFrame, spread: pd.DataFrame, curves: pd.DataFrame, check: dict) -> list[str]:
    systems = m["systems"]
    names = [s["name"] for s in systems]
    real = [s for s in systems if s["real"]]
    simulated = [s for s in systems if not s["real"]]
    t, path_mm = m["equal_time_s"], m["equal_path_mm"]
    at_t = {s["name"]: int(round(t / s["control_step_s"])) for s in systems}
    at_time = {}
    for s in names:
        c = curve_summary(curves, s)["curve_model_mm"]
        if at_t[s] < len(c):
            at_time[s] = c[at_t[s]]
    equal_path = {s: at_path(curve_summary(curves, s), path_mm) for s in names}
    hs = m["horseshoe"]
    count = inst[inst["figure"] == "episodes"].set_index("system")["value"]
    episodes = lambda group: " / ".join(dict.fromkeys(f"{count[s['name']]:.0f}" for s in group))  # noqa: E731
    real_plans = spread[spread["system"].str.startswith("real")].drop_duplicates(["system", "plan"])
    # The table's "kept rollouts complete" over all real plans, the other way round.
    failed_pct = 100 - 100 * float(np.mean(real_plans["complete"] / real_plans["rollouts"]))
    steps_at_t = (f"real: {at_t[real[0]['name']]} steps, " if real else "") + \
        (f"simulated: {at_t[simulated[0]['name']]} steps" if simulated else "")
    return [
        *study_header(m, "Sim-to-real: the instrument on the real Model-T42 beside our simulated hands"),
        f"Simulated data: `{m['scenario']}`, **profile `{m['profile']}`** (not the committed default profile), root "
        f"seed {m['seed']}, data keys {', '.join(s['name'] + ': `' + s['data_key'] + '`' for s in simulated)}. "
        "Real data: "
        f"an import of the cyl35 recordings (`bench-critic import t42`, key "
        f"`{', '.join(s['data_key'] for s in real)}`, docs/real_t42.md). Repeated executions: the authors' "
        f"ISRR plans (real hand) and our `{hs['path']}` study (padded hand, profile "
        f"`{hs['profile']}`, commit `{str(hs['commit'])[:12]}`).",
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
        *instrument_table(inst, names),
        "",
        f"Learnability protocol (the scenario's transition model, 128 x 2 MLP, default training, seed {m['seed']}):",
        protocol_lines(systems),
        "",
        f"At equal time, {t:g} s of open loop: " + "; ".join(f"{s} {fmt_number(v, 2)} mm" for s, v in at_time.items())
        + f" ({steps_at_t}). After the object covered "
        f"{path_mm:g} mm of path on average: "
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
        *spread_summary(spread, m["seed"]),
        "",
        "Skipped in the ISRR folder: " + "; ".join(f"`{s}`" for s in m["skipped"]) + ".",
        "",
        check_line(check),
        "",
        f"![sim-to-real]({FIGURE})",
        "",
        "(a) step lengths per control step; (b) open-loop position RMSE of the model (solid) and of predicting no "
        "change (dotted) against the horizon, each at its own step; (c) outline of the visited 2 mm cells about "
        "the median position; (d) spread between start-aligned rollouts against the planned path travelled "
        "(thin: plans, thick: median); (e) "
        "per plan, the start-aligned RMSE to the predicted trajectory against its length; (f) end spread per mm.",
        "",
        "## What the numbers mean, and what they cannot tell",
        "",
        f"- The real data are {episodes(real)} episodes of scripted test paths and keyboard sessions, the simulated "
        f"ones {episodes(simulated)} random-action episodes: different policies visit different places at different "
        "speeds. Workspace extent and area say where each *dataset* went, not what each hand can reach; the matched "
        "area compares equal state counts.",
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
        f"- The end spread counts the complete rollouts only: on the real hand about {failed_pct:.0f} % fail (drop) on "
        "the way, so "
        "it is the survivors' spread; plans with fewer than two complete rollouts have none (n in the table). "
        "Rollouts frozen in place for more than half their rows (a lost camera track) are left out.",
        "- The figure is drawn from the committed tables: (a) from a histogram of the step lengths "
        f"({STEP_BINS_PER_DECADE} bins per decade), (c) from the visited cells, (d) from each plan's spread every "
        f"{SPREAD_GRID_MM:g} mm of planned path.",
        "- Nothing here is a statistical test of sim-vs-real; the intervals are descriptive.",
        "",
        "## Sources (read, not copied; no raw data are committed here)",
        "",
        *sources_table(m["sources"]),
        "",
    ]
