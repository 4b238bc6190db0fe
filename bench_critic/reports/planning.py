"""Report of the planning experiments (paper Table I, Figs. 4 and 7), rebuilt from the stored tables only.

Inputs in the run directory: ``manifest.json``, the tables ``plans`` (one row per plan), ``rollouts`` (one
row per open-loop rollout of a solved plan) and ``paths`` (planned and rolled-out object positions), and
``problem.json`` (start, goal, obstacles and workspace mask per goal). Unsolved plans have no rollouts and
no paths. Outputs: ``summary`` and ``paired`` (parquet + csv + tex), ``table1.md/.csv/.tex``, ``plans.png``,
``success.png`` (each with its PDF twin) and ``report.md``; for a family of layouts (``problem.json`` names each
goal's layout) also ``family`` and ``family_layouts`` (reports/family.py: the verdict over the layouts and the
difference per layout).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.reports.common import fmt_interval, fmt_number, report_header, save_fig, write_report
from bench_critic.reports.family import (
    MARGIN_PTS,
    family_comparison,
    family_markdown,
    layout_differences,
    layouts_of,
)
from bench_critic.reports.feedback import feedback_grid, feedback_markdown, feedback_tables, particle_promises
from bench_critic.reports.latex import write_latex, write_report_table
from bench_critic.reports.planning_figures import anytime_figure, plans_figure, success_figure
from bench_critic.reports.planning_stats import (
    convergence_bullet,
    paired_comparison,
    plan_summary,
    rollout_correlation,
)
from bench_critic.tracking.atomic import atomic_write, atomic_write_json, atomic_write_text
from bench_critic.tracking.rundir import MANIFEST, read_manifest
from bench_critic.tracking.schemas import FAILURES, HAND_POSES, PATHS, PLANS, ROLLOUTS
from bench_critic.tracking.tables import read_table, write_table

# A family run's plans figure draws the goals of its first layouts only (every layout is in the recording).
FIGURE_LAYOUTS = 3
# A family run's copy (``bench-critic report --out``) keeps the paths of those layouts only when all of them would
# take more than this (the horseshoe family's 2.6 M rows are ~90 MB).
PATHS_LIMIT_BYTES = 20 * 2**20

# --- Table I ------------------------------------------------------------------------------------------------


TABLE_ROWS = (
    ("path length (mm)", lambda r: fmt_number(r["path_length_mm"])),
    ("path length 95% CI (bootstrap over plans)",
     lambda r: fmt_interval(r["path_length_ci_low"], r["path_length_ci_high"])),
    ("solved / plans", lambda r: f"{r['n_solved']}/{r['n_plans']}"),
    ("rollout success rate (%)", lambda r: fmt_number(r["success_rate_pct"])),
    ("success 95% CI, Wilson (rollouts independent)",
     lambda r: fmt_interval(r["success_ci_low"], r["success_ci_high"])),
    ("success 95% CI, bootstrap over plans",
     lambda r: fmt_interval(r["success_plan_ci_low"], r["success_plan_ci_high"])),
    ("successful / rollouts", lambda r: f"{r['n_success']}/{r['n_rollouts']}"),
    ("RMSE (mm), successful rollouts", lambda r: fmt_number(r["rmse_mm"], 2)),
    ("RMSE 95% CI (bootstrap over plans)", lambda r: fmt_interval(r["rmse_ci_low"], r["rmse_ci_high"], 2)),
    ("RMSE (mm), all rollouts", lambda r: fmt_number(r["rmse_all_mm"], 2)),
)


def table1(summary: pd.DataFrame) -> pd.DataFrame:
    """The paper's Table I layout: one row per quantity, one column per (goal, variant), cells as text."""
    cells = {f"goal {r['goal']}: {r['variant']}": [fmt(r) for _, fmt in TABLE_ROWS] for _, r in summary.iterrows()}
    return pd.DataFrame({"quantity": [name for name, _ in TABLE_ROWS], **cells})


def _table1_markdown(summary: pd.DataFrame) -> list[str]:
    """Table I as markdown: a goal header row, then the variants, then one row per quantity."""
    goals = [str(g) for g in summary["goal"]]
    lines = ["| goal | " + " | ".join(goals) + " |", "| --- | " + " | ".join("---" for _ in goals) + " |",
             "| variant | " + " | ".join(summary["variant"].astype(str)) + " |"]
    for name, fmt in TABLE_ROWS:
        lines.append(f"| {name} | " + " | ".join(fmt(r) for _, r in summary.iterrows()) + " |")
    return lines


def write_table1_tex(summary: pd.DataFrame, path: str | Path) -> Path:
    """Table I as LaTeX (:func:`write_latex`): the goals as column groups over their variants, one row per
    quantity, cells as in the markdown (``--`` where the markdown says NA)."""
    table = table1(summary)
    headers = {"quantity": "quantity", **{f"goal {r['goal']}: {r['variant']}": (f"goal {r['goal']}", str(r["variant"]))
                                          for _, r in summary.iterrows()}}
    return write_latex(table.mask(table == "NA"), path, headers, column_format="l" + "c" * (len(table.columns) - 1))


# The summary's LaTeX twin: grouped headers, numbers to the markdown's digits.
_CI = ("CI low", "CI high")
SUMMARY_HEADERS = {
    "goal": "goal", "variant": "variant", "n_plans": ("plans", "n"), "n_solved": ("plans", "solved"),
    "path_length_mm": ("path length (mm)", "mean"), "path_length_ci_low": ("path length (mm)", _CI[0]),
    "path_length_ci_high": ("path length (mm)", _CI[1]),
    "n_rollouts": ("rollouts", "n"), "n_success": ("rollouts", "successful"),
    "success_rate_pct": ("rollout success rate (%)", "rate"),
    "success_ci_low": ("rollout success rate (%)", "Wilson low"),
    "success_ci_high": ("rollout success rate (%)", "Wilson high"),
    "success_plan_ci_low": ("rollout success rate (%)", "plans low"),
    "success_plan_ci_high": ("rollout success rate (%)", "plans high"),
    "rmse_mm": ("RMSE (mm), successful rollouts", "mean"), "rmse_ci_low": ("RMSE (mm), successful rollouts", _CI[0]),
    "rmse_ci_high": ("RMSE (mm), successful rollouts", _CI[1]), "n_rmse": ("RMSE (mm), successful rollouts", "n"),
    "rmse_all_mm": ("RMSE (mm), successful rollouts", "all rollouts"),
    "median_time_to_first_s": ("median", "first solution (s)"), "median_plan_time_s": ("median", "plan time (s)"),
    "median_iterations": ("median", "iterations"),
    **{f"n_{o}": ("failed rollouts", o.replace("_", " ")) for o in FAILURES},
    "n_other_failure": ("failed rollouts", "other"), "n_missing_rmse": "no RMSE",
}
SUMMARY_FORMATS = {
    **dict.fromkeys(["path_length_mm", "path_length_ci_low", "path_length_ci_high", "success_rate_pct",
                     "success_ci_low", "success_ci_high", "success_plan_ci_low", "success_plan_ci_high"], "{:.1f}"),
    **dict.fromkeys(["rmse_mm", "rmse_ci_low", "rmse_ci_high", "rmse_all_mm", "median_time_to_first_s",
                     "median_plan_time_s"], "{:.2f}"),
    "median_iterations": "{:.0f}",
}
PAIRED_HEADERS = {"variant": "variant", "baseline": "baseline", "n_pairs": "pairs",
                  "success_diff_pts": ("success - baseline (points)", "mean"),
                  "ci_low_pts": ("success - baseline (points)", _CI[0]),
                  "ci_high_pts": ("success - baseline (points)", _CI[1]), "p_value": "p",
                  "plans_for_power": "pairs for 80 % power", "decided": "decided at 5 %"}
PAIRED_FORMATS = {"success_diff_pts": "{:.1f}", "ci_low_pts": "{:.1f}", "ci_high_pts": "{:.1f}", "p_value": "{:.3f}",
                  "plans_for_power": "{:.0f}", "decided": lambda d: "yes" if d else "no"}


# --- report -------------------------------------------------------------------------------------------------


def read_problems(run_dir: str | Path) -> dict[int, dict]:
    """The problems of ``problem.json`` keyed by goal ({} when the file is missing)."""
    path = Path(run_dir) / "problem.json"
    if not path.exists():
        return {}
    return {int(p["goal"]): p for p in json.loads(path.read_text())["problems"]}


def keep_figure_paths(run_dir: str | Path) -> int | None:
    """A family run's copy (``bench-critic report --out``, what ``results/`` commits): its ``paths`` table cut to the
    plans of the layouts its plans figure draws (the first ``FIGURE_LAYOUTS``; the rest are the recording's only)
    when the full table is larger than ``PATHS_LIMIT_BYTES`` (too large to commit), and its manifest's
    ``paths_layouts`` saying so. Returns the rows kept; None (nothing changed) for a run of one layout per goal, one
    whose paths are small enough, or one already cut."""
    run_dir = Path(run_dir)
    layouts = layouts_of(read_problems(run_dir))
    manifest = read_manifest(run_dir)
    stored = run_dir / f"{PATHS.name}.parquet"
    if not layouts or manifest.get("paths_layouts") is not None or stored.stat().st_size <= PATHS_LIMIT_BYTES:
        return None
    plans = read_table(run_dir / "plans", PLANS)
    shown = plans.loc[plans["goal"].map(lambda g: layouts.get(int(g), -1) < FIGURE_LAYOUTS), "plan_id"].astype(str)
    paths = read_table(run_dir / "paths", PATHS)
    kept = paths[paths["plan_id"].astype(str).isin(set(shown))].reset_index(drop=True)
    write_table(kept, run_dir / "paths", csv=False)
    (run_dir / "paths.csv").unlink(missing_ok=True)
    atomic_write_json(run_dir / MANIFEST, {**manifest, "paths_layouts": FIGURE_LAYOUTS})
    return len(kept)


def _span(values) -> str:
    """'k' or 'k-m' for a collection of integers."""
    values = sorted(int(v) for v in values)
    if not values:
        return "0"
    return str(values[0]) if values[0] == values[-1] else f"{values[0]}-{values[-1]}"


def _paired_markdown(paired: pd.DataFrame, rollouts: pd.DataFrame) -> list[str]:
    if not len(paired):
        return []
    base = paired["baseline"].iloc[0]
    icc = rollout_correlation(rollouts)
    weigh = ("" if not np.isfinite(icc["icc"]) else
             f" Rollouts of one plan are correlated: intra-plan correlation of success {icc['icc']:.2f}, design "
             f"effect {icc['design_effect']:.1f}, so the {icc['n']} rollouts weigh like "
             f"{icc['effective_n']:.0f} independent ones -- the plans are what count.")
    lines = [f"Paired comparison with {base} (same goal, planner seed and rollout seeds; a plan counts as the "
             "share of its rollouts that reached the goal, an unsolved plan as 0): the difference in success, a "
             "BCa bootstrap interval over plan pairs, a two-sided sign-flip permutation p-value, and the plan "
             "pairs a paired test would need for 80 % power at the 5 % level against a difference of this size."
             + weigh, "",
             f"| variant | pairs | success - {base} (points) | 95 % CI over pairs | p | pairs for 80 % power | "
             "decided at 5 % |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in paired.iterrows():
        power = "NA" if not np.isfinite(r["plans_for_power"]) else f"{int(r['plans_for_power'])}"
        lines.append(f"| {r['variant']} | {r['n_pairs']} | {fmt_number(r['success_diff_pts'])} | "
                     f"{fmt_interval(r['ci_low_pts'], r['ci_high_pts'])} | {fmt_number(r['p_value'], 3)} | {power} | "
                     f"{'yes' if r['decided'] else 'no'} |")
    return [*lines, ""]


def _caveats(summary: pd.DataFrame, plans: pd.DataFrame, rollouts: pd.DataFrame, open_loop: bool = True) -> list[str]:
    """The "What this does not show" bullets, from the data."""
    variants = list(dict.fromkeys(summary["variant"].astype(str)))
    per_variant = ", ".join(f"{v}: {_span(summary[summary['variant'] == v]['n_plans'])}" for v in variants)
    per_plan = rollouts.groupby("plan_id").size()
    iterations = ", ".join(f"{v}: {fmt_number(plans[plans['variant'] == v]['iterations'].median(), 0)}"
                           for v in variants)
    solved = summary["n_solved"]
    few = (f" With at most {int(solved.max())} solved plans per cell the bootstrap over plans can take only a few "
           "distinct values." if len(solved) and 1 <= solved.max() <= 5 else "")
    rolled = f", {_span(per_plan)} rollouts each" if len(per_plan) else ""
    out = [f"- Plans per goal and variant: {per_variant}; {len(per_plan)} solved plans were rolled out{rolled}.{few}",
           f"- One set of planner settings for every variant (the manifest's resolved scenario); they were not "
           f"tuned per variant. Median planner iterations per plan: {iterations}.",
           *convergence_bullet(plans, variants),
           "- The Wilson interval treats every rollout as independent, but rollouts of one plan share the plan "
           "and are correlated; the bootstrap over plans resamples whole plans and is the honest interval. "
           "It is NA with fewer than two rolled-out plans."]
    uniform = rollouts.groupby("plan_id")["success"].agg(lambda s: s.astype(bool).nunique() == 1)
    if len(uniform):
        out.append(f"- {int(uniform.sum())} of {len(uniform)} rolled-out plans had the same outcome (success or "
                   "failure) in all their rollouts; for those, repeating the rollout adds little beyond the plan.")
    unsolved = plans[plans["status"] != "solved"]
    by_variant = ", ".join(f"{v}: {n}" for v, n in unsolved.groupby("variant", sort=False).size().items())
    missing_rmse = int(summary["n_missing_rmse"].sum())
    out.append(f"- Missing data: {len(unsolved)} of {len(plans)} plans found no solution"
               f"{f' ({by_variant})' if len(unsolved) else ''} and have no rollouts; rollouts "
               f"with no RMSE: {missing_rmse}. Path lengths are means over solved plans only, RMSE over "
               "successful rollouts only (NA where none succeeded), so variants are compared on different subsets.")
    empty = summary[summary["n_solved"] == 0]
    if len(empty):
        cells = ", ".join(f"{r['variant']} at goal {r['goal']} ({r['n_plans']} plans)" for _, r in empty.iterrows())
        out.append(f"- Zero solved plans: {cells}; those cells have no path length, success rate or RMSE.")
    out.append(f"- {'Open-loop rollouts' if open_loop else 'Rollouts'} in the physics engine only: no real hand, and "
               "one transition model and one set of critics behind every plan.")
    return out


OPEN_LOOP = "rolled out open loop"


def _planning(manifest: dict, section: str) -> dict:
    """The manifest's resolved ``planning.<section>`` ({} where the run's resolved form has none: a default left
    out, or a run from before the section existed)."""
    return (((manifest.get("resolved") or {}).get("planning") or {}).get(section) or {})


def _executed(manifest: dict, run_dir: Path) -> str:
    """How the run executed its plans (``planning.execution``): open loop, or with its replans counted."""
    execution = _planning(manifest, "execution") or {"name": "open_loop"}
    variants = ((manifest.get("resolved") or {}).get("planning") or {}).get("variants") or []
    own = {v["name"]: v["execution"] for v in variants if isinstance(v, dict) and v.get("execution")}
    if not (run_dir / "replans.parquet").is_file():
        return OPEN_LOOP
    replans = read_table(run_dir / "replans")
    found = int((replans["status"] == "solved").sum()) if len(replans) else 0

    def mode(e: dict) -> str:
        settings = ", ".join(f"{k} {v}" for k, v in e.items() if k != "name")
        return f"`{e.get('name', execution['name'])}`" + (f" ({settings})" if settings else "")

    by = "; ".join(f"{name} with {mode(e)}" for name, e in own.items())
    return (f"executed with {mode(execution)}" + (f", and by variant: {by}" if by else "")
            + f" ({len(replans)} replans, {found} of them found a plan; the `replans` table has one row per replan)")


def _feedback_lines(manifest: dict, run_dir: Path, plans, rollouts, problems: dict[int, dict]) -> list[str]:
    """The section on open loop against feedback (reports/feedback.py), where some arm runs in more than one mode;
    its tables beside the report (feedback_success, feedback_critic, feedback_effect, feedback_longer,
    particle_promises)."""
    grid = feedback_grid(manifest.get("resolved") or {})
    if grid.empty:
        return []
    optional = {name: read_table(run_dir / name) if (run_dir / f"{name}.parquet").is_file() else None
                for name in ("replans", "particles")}
    tables = feedback_tables(grid, plans, rollouts, optional["replans"],
                             float(_planning(manifest, "family").get("margin_pts", MARGIN_PTS)),
                             int(manifest.get("seed", 0)))
    promises = None
    if optional["particles"] is not None:
        promises = particle_promises(plans, rollouts, optional["particles"], problems)
        write_report_table(promises, run_dir / "particle_promises")
    for name, table in (("feedback_success", tables["success"]), ("feedback_critic", tables["critic"]),
                        ("feedback_effect", tables["feedback"]), ("feedback_longer", tables["longer"])):
        if name == "feedback_longer" and table.empty:
            continue  # no arm searched longer
        write_report_table(table, run_dir / name)
    return feedback_markdown(tables, promises)


def write_planning_report(run_dir: str | Path) -> str:
    """Write summary, paired, table1.md/.csv/.tex, plans, success and anytime figures (.png/.pdf) and report.md into
    ``run_dir``; return the markdown."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    plans = read_table(run_dir / "plans", PLANS)
    rollouts = read_table(run_dir / "rollouts", ROLLOUTS)
    paths = read_table(run_dir / "paths", PATHS)
    problems = read_problems(run_dir)
    summary = plan_summary(plans, rollouts, seed=int(manifest.get("seed", 0)))
    write_report_table(summary, run_dir / "summary", SUMMARY_HEADERS, SUMMARY_FORMATS)
    table = table1(summary)
    atomic_write(run_dir / "table1.csv", lambda p: table.to_csv(p, index=False))
    write_table1_tex(summary, run_dir / "table1.tex")
    md_table = _table1_markdown(summary)
    atomic_write_text(run_dir / "table1.md", "\n".join(md_table) + "\n")
    layouts = layouts_of(problems)  # a family of layouts (planning.family): its plans figure shows the first few
    shown = summary if not layouts else summary[summary["goal"].map(lambda g: layouts.get(int(g), -1) < FIGURE_LAYOUTS)]
    save_fig(plans_figure(shown, paths, rollouts, plans, problems), run_dir / "plans.png")
    save_fig(success_figure(summary), run_dir / "success.png")
    traces = {r.plan_id: json.loads(r.best_cost_trace) if isinstance(r.best_cost_trace, str) else []
              for r in plans.itertuples(index=False)}
    save_fig(anytime_figure(plans, traces), run_dir / "anytime.png")

    executed = _executed(manifest, run_dir)
    lines = report_header(manifest, "Planning with competency-aware cost", run_dir)
    paired = paired_comparison(plans, rollouts, seed=int(manifest.get("seed", 0)))
    write_report_table(paired, run_dir / "paired", PAIRED_HEADERS, PAIRED_FORMATS)
    family_lines = []
    if layouts:
        margin = _planning(manifest, "family").get("margin_pts", MARGIN_PTS)
        family = family_comparison(plans, rollouts, layouts, margin=float(margin), seed=int(manifest.get("seed", 0)))
        per_layout = layout_differences(plans, rollouts, layouts, seed=int(manifest.get("seed", 0)))
        write_report_table(family, run_dir / "family")
        write_report_table(per_layout, run_dir / "family_layouts")
        family_lines = family_markdown(family, per_layout)
    family_lines += _feedback_lines(manifest, run_dir, plans, rollouts, problems)
    lines += [f"{len(plans)} plans ({int((plans['status'] == 'solved').sum())} solved) over "
              f"{summary['goal'].nunique()} goals and {summary['variant'].nunique()} variants; "
              f"{rollouts['plan_id'].nunique()} plans were {executed} on the simulated hand "
              f"({len(rollouts)} rollouts). Table I layout: "
              "planned path length (mean over solved plans), rollout success rate and the RMSE between the "
              "rollouts' and the plan's object positions (mean over successful rollouts; NA where none "
              "succeeded), each with n and a 95 % interval. Of the two success intervals the bootstrap over "
              "plans is the honest one (rollouts of one plan are correlated); the Wilson interval counts "
              "rollouts as independent.", "", *md_table, "", *_paired_markdown(paired, rollouts), *family_lines,
              "Failed rollouts by outcome:", "",
              "| goal | variant | rollouts | " + " | ".join(FAILURES) + " | other | no RMSE | median time to "
              "first solution (s) |", "| --- | --- | --- | " + " | ".join("---" for _ in FAILURES) +
              " | --- | --- | --- |"]
    for _, r in summary.iterrows():
        lines.append(f"| {r['goal']} | {r['variant']} | {r['n_rollouts']} | "
                     + " | ".join(str(r[f"n_{o}"]) for o in FAILURES)
                     + f" | {r['n_other_failure']} | {r['n_missing_rmse']} | "
                     f"{fmt_number(r['median_time_to_first_s'], 2)} |")
    lines += ["", "Plans (black) and their rollouts (blue: reached the goal, red: failed) over the workspace "
              "(yellow), obstacles grey, goal magenta (success radius dashed), start white (paper Figs. 4, 7)"
              + (f"; the goals of the first {FIGURE_LAYOUTS} layouts" if layouts else "") + ":", "",
              "![plans](plans.png)", "", "![success rate](success.png)", "",
              "Anytime behaviour: share of plans solved, best cost relative to each plan's final best, and the best "
              "solution's path length over the search's wall time (median and interquartile band over plans):", "",
              "![anytime](anytime.png)", "", *_time_lines(plans, manifest), *_replay_lines(run_dir),
              *_copy_lines(manifest),
              "## What this does not show", "",
              *_caveats(summary, plans, rollouts, executed == OPEN_LOOP), ""]
    return write_report(run_dir, lines)


def _time_lines(plans, manifest: dict) -> list[str]:
    """Where the plans' cells spent their time (the plans table's ``*_s`` parts; runs before them have none), and
    the driver's fit of the critics the cells were sent (``cells_context_s``; runs before it fitted them per worker,
    in the first cell's setup)."""
    parts = ("setup_s", "planning_s", "execution_s", "cell_s")
    if not set(parts) <= set(plans.columns) or plans["cell_s"].isna().all():
        return []
    total = plans.groupby("variant", sort=False)[list(parts)].sum()
    lines = ["## Where the time went", "",
             "Wall time of the plans' cells in their worker processes, summed per variant: the setup, planning, "
             "executing the plan (the rollouts, with any replans and the scoring of executed edges) and the rest "
             "(tables). Shares of each variant's total; the median cell beside them (this run's machine and load). "
             + (f"The driver built the models and critics the cells were sent before them, in "
                f"{fmt_number(fitted, 1)} s (`cells_context_s` in the manifest)."
                if (fitted := manifest.get("cells_context_s")) is not None else
                "This run's workers loaded or fitted the data, models and critics themselves, once per worker (in "
                "that worker's first cell's setup)."), "",
             "| variant | cells | total (s) | setup | planning | execution | rest | median cell (s) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for variant, r in total.iterrows():
        rest = r["cell_s"] - r["setup_s"] - r["planning_s"] - r["execution_s"]
        share = [fmt_number(100 * v / r["cell_s"], 0) + " %" for v in (r["setup_s"], r["planning_s"],
                                                                        r["execution_s"], rest)]
        median = plans.loc[plans["variant"] == variant, "cell_s"].median()
        lines.append(f"| {variant} | {int((plans['variant'] == variant).sum())} | {fmt_number(r['cell_s'], 0)} | "
                     + " | ".join(share) + f" | {fmt_number(median, 1)} |")
    return [*lines, ""]


def _copy_lines(manifest: dict) -> list[str]:
    """What a family run's copy (``keep_figure_paths``) left behind."""
    kept = manifest.get("paths_layouts")
    if kept is None:
        return []
    return [f"This copy of the run (`bench-critic report --out`) keeps the planned and rolled-out paths of the first "
            f"{kept} layouts only, those the plans figure draws, and no recording: the full `paths` table and the "
            "recording are in the run directory that made it (rerun the scenario's command).", ""]


def _replay_lines(run_dir: Path) -> list[str]:
    """What the run's Rerun recording shows, which rollouts carry the 3-D hand, and its screenshots if any."""
    lines = ["## Replay", ""]
    poses = run_dir / f"{HAND_POSES.name}.parquet"
    if not poses.exists():
        return [*lines, "`bench-critic replay` on this directory opens `recording.rrd` in the Rerun viewer. This run "
                "predates the recorded hand poses and planner trees, and its recording keeps the layout of the commit "
                "that made it (one 2-D view per goal); `bench-critic report --recording` on this directory rewrites "
                "it in the current layout, without the 3-D hand (whose poses only a rerun records).", ""]
    lines.append("`bench-critic replay` on this directory opens `recording.rrd` in the Rerun viewer: per goal one 2-D "
                 "panel per variant, framed on the paths, showing one plan (the variant's plan with detail) and its "
                 "rollouts as thin lines coloured by outcome with a marker where each ended, over the goal, the "
                 "obstacles and the workspace; the variant's other plans and the planner's tree are in the recording "
                 "but hidden (the viewer's blueprint panel shows them). Beside the panels the 3-D hand of the first "
                 "rollout with a recorded pose (the other hands hidden in the same view), and below, for that hand's "
                 "plan, the tendon loads (planned and measured), the plan's actions and the critic's predicted error "
                 "against the model's actual error along the plan; a last tab holds the planner's best cost over "
                 "iterations.")
    chosen = read_table(run_dir / HAND_POSES.name, HAND_POSES).drop_duplicates(["plan_id", "rollout"])
    if len(chosen):
        named = ", ".join(f"{r.plan_id} rollout {r.rollout}" for r in chosen.itertuples(index=False))
        lines += ["", f"The 3-D hand and the measured loads are recorded for {len(chosen)} rollouts (the first "
                  "`planning.detail_rollouts` rollouts of the first `planning.detail_plans` plan seeds of each goal "
                  f"and variant): {named}."]
    else:
        lines += ["", "No rollout recorded the hand's pose (no plan with detail was solved)."]
    shots = sorted(run_dir.glob("replay_*.png"), key=lambda p: (len(p.stem), p.stem))  # step60 before step250
    if shots:
        lines += ["", "The recording in the Rerun web viewer (headless Chromium; `scripts/replay_screenshots.py`), as "
                  "it opens, with the time cursor moved to each step (the field at the bottom right shows it):"]
        for shot in shots:
            step = shot.stem.removeprefix("replay_step")
            lines += ["", f"![the recording at step {step}]({shot.name})" if step.isdigit()
                      else f"![{shot.stem}]({shot.name})"]
    return [*lines, ""]
