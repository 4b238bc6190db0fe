"""The report of the critics-on-real-plans study (issue 24, item 5), written from its tables and manifest alone.

``scripts/real_plan_scoring.py`` scores the authors' ISRR plans with every critic (computation:
``bench_critic/real/plan_scoring.py``) and writes ``scores.csv`` (one row per plan), ``ranking.csv`` (per scorer,
outcome and statistic, with its bootstrap interval over plans), ``clustered.csv`` (the same resampling whole goals)
and ``manifest.json`` (the set-up, the entries skipped, the cross-check with the authors' results files, the power
analysis, each source file's repository, path, commit and sha256). :func:`rebuild` writes ``README.md`` from those
files, so ``bench-critic report`` rebuilds it without the authors' files, the recordings or the cache.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.real.plan_scoring import OUTCOMES
from bench_critic.reports.common import md_cell
from bench_critic.reports.studies import sources_table, study_header
from bench_critic.tracking.atomic import atomic_write_text, read_json_object

TABLES = ("scores.csv", "ranking.csv", "clustered.csv")
SHOWN = ("planned steps", "path length (mm)")  # ranking_rows' names of the two plan-size scorers
RANKING_COLUMNS = (("rmse_authors_mm", "spearman"), ("rmse_ours_mm", "spearman"), ("miss_rate", "spearman"),
                   ("miss_rate", "auc"), ("failure_rate", "spearman"), ("failure_rate", "auc"))
RANKING_HEADS = ("Spearman, RMSE to authors' prediction", "Spearman, RMSE to our model's", "Spearman, miss rate",
                 "AUC, goal missed", "Spearman, failure rate", "AUC, failed")


def fmt(v: float, lo: float, hi: float) -> str:
    """``+v [+lo, +hi]`` with two decimals; ``+v`` without an interval; ``--`` without an estimate."""
    if not np.isfinite(v):
        return "--"
    return f"{v:+.2f} [{lo:+.2f}, {hi:+.2f}]" if np.isfinite(lo) else f"{v:+.2f}"


def scorers(critics: list[str]) -> list[str]:
    """The ranking table's rows, in order: each critic's mean and sum, the plan sizes, each sum given the steps."""
    return ([f"{n}:{s}" for n in critics for s in ("mean_mm", "sum_mm")] + list(SHOWN)
            + [f"{n}:sum_mm | steps" for n in critics])


def ranking_markdown(ranking: pd.DataFrame, rows: list[str]) -> list[str]:
    """The ranking table: one row per scorer in ``rows`` (those ``ranking`` lacks are left out)."""
    lines = ["| score | plans | " + " | ".join(RANKING_HEADS) + " |", "|---|---|" + "---|" * len(RANKING_COLUMNS)]
    for s in rows:
        d = ranking[ranking["score"] == s]
        if d.empty:
            continue
        cells = []
        for outcome, stat in RANKING_COLUMNS:
            r = d[(d["outcome"] == outcome) & (d["statistic"] == stat)]
            cells.append(fmt(*r.iloc[0][["estimate", "low", "high"]]) if len(r) else "--")
        lines.append(f"| {md_cell(s)} | {int(d['plans'].iloc[0])} | " + " | ".join(cells) + " |")
    return lines


def cross_check_sentence(check: dict) -> str:
    """The manifest's ``cross_check`` (``plans``, ``same``, ``differ``) as the README says it."""
    differ = check.get("differ") or []
    return (f"Counting frozen rollouts as the authors did, our complete and goal-reaching shares equal their "
            f"results files' (% not failed, % reached goal) for {check['same']} of {check['plans']} plans"
            + (f"; differ: {'; '.join(differ)}" if differ else "") + ".")


def _setup(m: dict, table: pd.DataFrame) -> list[str]:
    s, n_range = m["setup"], list(m["setup"]["n_range"])
    samples = f", critics.samples={m['samples']}" if m.get("samples") else ""
    return [
        "## Set-up", "",
        f"- Scenario `{m['scenario']}`, profile `{m['profile']}`, `data.recorded={m['recorded']}` "
        f"({s['recorded_episodes']} episodes, {s['recorded_steps']:,} steps at 2.5 Hz){samples}: the transition "
        f"model trains on {s['model_episodes']} H_model episodes ({s['model_transitions']:,} transitions), the "
        f"critics on Algorithm 1's {s['critic_samples']:,} samples (n in {n_range}, n_h = {s['n_history']}) from "
        f"{s['critic_episodes']} H_critic episodes ({s['critic_transitions']:,} transitions; "
        f"{s['critic_samples'] / s['critic_transitions']:.2f} samples per transition, drawn with replacement). "
        f"Critics: {', '.join(m['critics'])}.",
        f"- Plans: {len(table)} ({(table['variant'] == 'naive').sum()} naive, "
        f"{(table['variant'] == 'robust').sum()} robust) towards {table['goal'].nunique()} goals; "
        f"{int(table['rollouts'].sum())} kept rollouts ({int(table['frozen'].sum())} frozen ones left out). "
        "Skipped: " + ("; ".join(m["skipped"]) if m["skipped"] else "none") + ".",
        "- **Our step.** A plan's 10 Hz ticks map as the import maps a recording: 4 ticks per step, the step's "
        "state the mean of its 4 predicted states (the authors' `_traj.txt`), its action the first tick's "
        "x 1/1.5, loads x 15/280 with load 2's sign flipped; positions stay in the camera frame. N ticks make "
        "ceil(N/4) states and one action fewer. The plans' actions are constant for 7-1,062 ticks, so taking the "
        "first tick or the mean of 4 differs only at the 2-17 action changes per plan.",
        f"- **Segments.** Each run of one action, split into ceil(L / {n_range[1]}) near-equal pieces (the "
        f"critics' trained n range is {n_range}); each is scored from the predicted state at its start with the "
        f"{s['n_history']} steps of plan actions before it (zero-padded at the plan's start) as history, by "
        "`segment_scores` as our ranking study does. Scores: the mean (`mean_mm`) and the sum (`sum_mm`) of the "
        "segment scores; `| steps`: the sum with the planned steps partialled out.",
        "- **Outcomes** (each: larger is worse). RMSE of each kept rollout to the authors' predicted trajectory, "
        "start-aligned, at 10 Hz (real/instrument.py's `rmse_to_plan_aligned_mm`), averaged over rollouts; the "
        "same against our model's open-loop prediction of the plan from its first state at our step (the "
        "rollout block-averaged as the import does); the miss rate: the share of rollouts whose last position is "
        "not within 10 mm of the goal (the authors' `run_plans.py` rule, on the recorded frame, failed rollouts "
        "included); the failure rate: the share not complete (more than 2 rows shorter than the trajectory). "
        + cross_check_sentence(m["cross_check"]),
        f"- **Statistics.** `reports/ranking.py`'s `ranking_table`: Spearman over plans, AUC at the rollout level "
        f"(the chance that a missed / failed rollout's plan scores higher than a reaching / complete one's, ties "
        f"half), 95 % percentile intervals from {m['resamples']:,} bootstrap resamples of plans (seed "
        f"{m['seed']}). A scorer that ranks well has a positive Spearman and an AUC above 0.5.", ""]


def _outcomes(table: pd.DataFrame) -> list[str]:
    t = table
    return ["## Outcomes", "",
            f"Per plan (mean, range): RMSE to the authors' prediction {t['rmse_authors_mm'].mean():.1f} mm "
            f"({t['rmse_authors_mm'].min():.1f}-{t['rmse_authors_mm'].max():.1f}), to ours "
            f"{t['rmse_ours_mm'].mean():.1f} mm ({t['rmse_ours_mm'].min():.1f}-{t['rmse_ours_mm'].max():.1f}); "
            f"{int(t['reached'].sum())} of {int(t['rollouts'].sum())} rollouts reached the goal, in "
            f"{(t['reached'] > 0).sum()} of {len(t)} plans; {int(t['complete'].sum())} were complete, in "
            f"{(t['complete'] > 0).sum()} plans. Planned steps {t['planned_steps'].min()}-"
            f"{t['planned_steps'].max()}, paths {t['path_length_mm'].min():.0f}-{t['path_length_mm'].max():.0f} mm. "
            "Per plan in `scores.csv`.", ""]


def _ranking(m: dict, ranking: pd.DataFrame, clustered: pd.DataFrame) -> list[str]:
    lines = ["## Ranking", "", *ranking_markdown(ranking, scorers(m["critics"]))]
    c = clustered[clustered["score"].str.endswith(":mean_mm") | ~clustered["score"].str.contains(":")]
    lines += ["", "Estimate [95 % bootstrap interval over plans]. All rows in `ranking.csv` (the duration-weighted "
              "mean too).", "",
              f"Resampling whole goals instead of plans ({int(c['clusters'].iloc[0])} goals; plans towards one goal "
              "share its region and the hand's behaviour there), Spearman of the mean score (`clustered.csv`):", "",
              "| score | " + " | ".join(OUTCOMES) + " |", "|---|" + "---|" * len(OUTCOMES)]
    for s in dict.fromkeys(c["score"]):
        d = c[c["score"] == s].set_index("outcome")
        lines.append(f"| {md_cell(s)} | " + " | ".join(fmt(*d.loc[o, ["spearman", "spearman_low", "spearman_high"]])
                                            for o in OUTCOMES) + " |")
    spear = ranking[ranking["statistic"] == "spearman"]
    excl = spear[(spear["low"] > 0) | (spear["high"] < 0)]
    best = spear.loc[spear.groupby("outcome")["estimate"].idxmax()].set_index("outcome")
    lines += ["", "## Reading", "",
              f"- {len(excl)} of {len(spear)} Spearman intervals over plans exclude 0 (by chance alone about "
              f"{0.05 * len(spear):.0f} would, were the scorers independent; they are not: the sums of all critics "
              "track the plan's length). Largest per outcome: "
              + "; ".join(f"{o}: {best.loc[o, 'score']} {fmt(*best.loc[o, ['estimate', 'low', 'high']])}"
                          for o in OUTCOMES if o in best.index) + ".",
              "- The critics are trained to predict *our* model's error, yet the RMSE to our model's prediction "
              "is the outcome they rank least: their queries start from the authors' predicted states, and where "
              "that trajectory leaves our few thousand training transitions the GP critics revert to their "
              "pessimistic prior (ENSEMBLE and MC-DROPOUT have no such prior and rank the other way); this reading "
              "is a hypothesis the table does not test.",
              "- Compare each critic's `sum_mm` with `planned steps`: a sum grows with the number of segments, so "
              "where the two rank alike the critic adds nothing a step count does not; the `| steps` rows are "
              "what is left."]
    return lines


def _limits(m: dict, table: pd.DataFrame, ranking: pd.DataFrame) -> list[str]:
    power = m["power"]
    width = ranking[ranking["statistic"] == "spearman"].eval("high - low")
    return [
        "", f"## What {len(table)} plans can and cannot decide", "",
        f"- **Interval widths.** The Spearman intervals over plans are {width.median():.2f} wide in the "
        f"median ({width.min():.2f}-{width.max():.2f}); resampling goals widens them further.",
        f"- **Detectable correlation.** With {power['plans']} independent plans a Spearman needs "
        f"|rho| >= {power['critical_abs_rho']:.2f} to differ from 0 at the {100 * power['alpha']:g} % level, and a "
        f"true rho of {power['rho_at_power']:.2f} is found with {100 * power['power']:g} % power; with "
        f"{table['goal'].nunique()} goals as the independent units, more. Only strong rank agreement can show. What "
        "a critic adds beyond the step count in our simulated ranking study (`results/plan_ranking/default`, 60 "
        "plans: |Spearman| <= 0.16 for every `| steps` row) is far below that, and two critics whose correlations "
        "differ by less than about 0.5 cannot be told apart here.",
        f"- **Binary outcomes.** Only {(table['reached'] > 0).sum()} plans ever reach the goal and "
        f"{(table['complete'] > 0).sum()} ever complete, so the miss and failure rates are mostly 1: the "
        "Spearman with them rests on those few plans, and the rollout-level AUC counts a plan's ten rollouts "
        "as ten though they share its score (the bootstrap over plans accounts for that, not the estimate).",
        "- **Confounds.** A rollout's reach also depends on where the regrasp put the object (six robust and "
        "one naive plan start 6-7 mm off the plan's start), which no score sees; failures on the real hand "
        "(drops) are not what the critics predict (the model's position error); longer plans fail and miss "
        "more simply by running longer, which is what the step count and length rows measure and the "
        "`| steps` rows remove.",
        "- **What it can show.** Whether any score, critic or not, orders these plans' real errors strongly; "
        "whether a critic's mean score carries anything beyond plan length (compare the `| steps` rows and "
        "the length rows).",
        "- **What it cannot.** Whether a critic would pick better plans in a search (these plans were made by "
        "the authors' planner with their model, not scored by ours during the search); any claim for a "
        "critic trained on the paper's 328 k-point data set (ours: a few thousand transitions from 16 "
        "episodes of test paths and keyboard sessions, not random actions).", ""]


def _sources(m: dict) -> list[str]:
    lines = ["## Sources", "", *sources_table(m["sources"])]
    keys = m.get("keys") or {}
    return lines + ["", f"The recordings' import: `{m['cache_dir']}/recorded/{m['recorded']}` (data key "
                    f"`{keys.get('data')}`, model key `{keys.get('model')}`; docs/real_t42.md lists its source "
                    "files and their sha256). Nothing from the authors' files is stored here; every number is "
                    "computed. This README rebuilds from the tables and `manifest.json` with `bench-critic report`.",
                    ""]


def report(manifest: dict, table: pd.DataFrame, ranking: pd.DataFrame, clustered: pd.DataFrame) -> str:
    """The README's text from the manifest and the three tables (as read from their CSV files)."""
    lines = [*study_header(manifest, "Critics on real plan rollouts (issue 24, item 5)"), "",
             "The authors' ISRR plans, each rolled out ten times open loop on the real hand, scored before execution "
             "by each of our critics and ranked against what their rollouts did. Model and critics are trained on the "
             "imported cyl35 recordings, not on these rollouts.", "",
             *_setup(manifest, table), *_outcomes(table), *_ranking(manifest, ranking, clustered),
             *_limits(manifest, table, ranking), *_sources(manifest)]
    return "\n".join(lines)


def rebuild(out_dir: str | Path) -> str:
    """Write ``out_dir/README.md`` from ``manifest.json`` and the tables there and return its text: what
    ``bench-critic report`` calls for this study (and the script, after writing them)."""
    out = Path(out_dir)
    manifest = read_json_object(out / "manifest.json", f"real_plan_scoring study manifest in {out}")
    table, ranking, clustered = (pd.read_csv(out / name) for name in TABLES)
    text = report(manifest, table, ranking, clustered)
    atomic_write_text(out / "README.md", text)
    return text
