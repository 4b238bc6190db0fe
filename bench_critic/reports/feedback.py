"""Open loop against feedback in one run: the arms of a planning run grouped by how they plan (cost, critic,
planner settings) and how they execute (a variant's own ``execution``, else the scenario's).

Two variants that plan alike and execute differently are one *arm* in two *modes*; the run's variants then form
an arm x mode grid (``feedback_grid``), and a plan seed gives each cell of the grid the very same first plan
(the plan stream does not depend on the variant's name). Three questions, each answered with plan pairs (a plan's
value: the share of its rollouts that reached the goal, 0 unsolved), a bootstrap interval over pairs, a sign-flip
p-value and TOST at +/- ``margin`` points, ending as one of better / worse / equivalent / undecided (with the pairs a
decision would need, the normal approximation at the pairs' spread):

- *the critic's effect within each mode*: every arm against the baseline arm (the path-length one, STANDARD's) in
  the same mode -- does it shrink, vanish or grow with feedback?
- *the feedback's effect on each arm*: an arm's replanning rollouts against its open-loop ones, on the same plans;
- *what feedback costs*: replans per rollout, planning seconds per rollout (the first plan's share plus the
  rollout's replans), per execution (the whole first plan plus the rollout's replans: what an execution from a
  new start costs) and per rollout that reached the goal;
- *feedback against searching longer*: an open-loop-only variant that plans like an arm (in several modes) but for
  more ``planner.iterations`` is that arm's *longer search* (mode ``open loop (N iterations)``); each replanning mode is
  compared with it, on the same seeds -- with N set to the iterations a replanning execution spends in all (the
  first plan's and its replans'), the two modes plan equally long per execution.

A variant that plans over particles (``planner.particles``) is its own arm; its particles' promise (the share alive
and inside the goal disc at the plan's end, the share alive) is set beside what its rollouts did.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from bench_critic.plan_names import STANDARD, shorthand
from bench_critic.reports.common import fmt_interval, fmt_number, md_cell
from bench_critic.reports.family import MARGIN_PTS, _pairs_needed, paired_tost
from bench_critic.reports.intervals import bootstrap_mean_ci, paired_difference
from bench_critic.reports.paper_anchor import verdict
from bench_critic.reports.planning_stats import plan_rates

OPEN = "open loop"


def _mode(execution: dict | None, default: dict) -> str:
    """A variant's mode label: its own execution over the scenario's (the same mode) or instead of it."""
    e = dict(execution or {})
    if e.get("name", default.get("name")) == default.get("name"):
        e = {**default, **e}
    if e.get("name", "open_loop") == "open_loop":
        return OPEN
    settings = ", ".join(f"{k} {v}" for k, v in sorted(e.items()) if k in ("k", "iterations"))
    return f"{e['name']} ({settings})" if settings else str(e["name"])


def feedback_grid(resolved: dict) -> pd.DataFrame:
    """The variants of a resolved scenario (``manifest["resolved"]``) as an arm x mode grid: columns ``variant``,
    ``arm`` (the name of the arm's open-loop variant, else its first), ``mode`` and ``particles``; empty unless
    some arm runs in more than one mode."""
    planning = resolved.get("planning") or {}
    default = planning.get("execution") or {"name": "open_loop"}
    rows = []
    for v in planning.get("variants") or []:
        spec = shorthand(v) if isinstance(v, str) else dict(v)
        planner = dict(spec.get("planner") or {})
        iterations = planner.pop("iterations", (planning.get("planner") or {}).get("iterations"))
        plan_key = json.dumps({k: spec.get(k) for k in ("cost", "critic", "planner")}, sort_keys=True)
        base = json.dumps({"cost": spec.get("cost"), "critic": spec.get("critic"), "planner": planner}, sort_keys=True)
        rows.append({"variant": spec["name"], "key": plan_key, "base": base, "iterations": iterations,
                     "mode": _mode(spec.get("execution"), default), "particles": bool(planner.get("particles"))})
    grid = pd.DataFrame(rows, columns=["variant", "key", "base", "iterations", "mode", "particles"])
    for _, group in grid.groupby("base", sort=False):  # an arm's longer search: open loop only, more iterations
        modes = group.groupby("key", sort=False)["mode"].agg(set)
        arms = [k for k, m in modes.items() if len(m) > 1 and OPEN in m]
        if len(arms) != 1:  # no arm in several modes, or several: whose longer search it is would be a guess
            continue
        main = arms[0]
        budget = group.loc[group["key"] == main, "iterations"].iloc[0]
        budget = 0 if pd.isna(budget) else budget  # the planner's own default (a scenario's resolved form has it)
        only_open = [k for k, m in modes.items() if m == {OPEN}]
        longer = group.index[group["key"].isin(only_open) & (group["iterations"].fillna(-1) > budget)]
        grid.loc[longer, "mode"] = [f"{OPEN} ({int(n)} iterations)" for n in grid.loc[longer, "iterations"]]
        grid.loc[longer, "key"] = main
    if grid.empty or grid.groupby("key")["mode"].nunique().max() < 2:
        return grid.iloc[0:0].drop(columns=["key", "base", "iterations"]).assign(arm=pd.Series(dtype=str))
    names = {}
    for key, group in grid.groupby("key", sort=False):
        open_loop = group[group["mode"] == OPEN]
        names[key] = str((open_loop if len(open_loop) else group)["variant"].iloc[0])
    return grid.assign(arm=grid["key"].map(names)).drop(columns=["key", "base", "iterations"])


def _longer(mode: str) -> bool:
    return mode.startswith(f"{OPEN} (")


def _rates(plans: pd.DataFrame, rollouts: pd.DataFrame) -> pd.DataFrame:
    """(goal, plan_seed) x variant: each plan's success share in points."""
    per_plan = plan_rates(plans, rollouts)
    return 100 * per_plan.pivot_table(index=["goal", "plan_seed"], columns="variant", values="rate", aggfunc="first")


def _compare(wide: pd.DataFrame, a: str, b: str, margin: float, seed: int) -> dict:
    d = (wide[a] - wide[b]).to_numpy(dtype=float)
    r = paired_difference(wide[a].to_numpy(), wide[b].to_numpy(), seed=seed)
    tost = paired_tost(d, margin)
    sd = float(np.nanstd(d, ddof=1)) if np.isfinite(d).sum() > 1 else float("nan")
    differ, same = _pairs_needed(r["mean_diff"], sd, 1.0, margin, 0.05, 0.8)
    decided = verdict(r["mean_diff"], r["p_value"], tost["equivalent"])
    needed = float("nan") if decided != "undecided" else np.nanmin([differ, same]) if np.isfinite(
        [differ, same]).any() else float("nan")
    return {"a": a, "b": b, "n_pairs": r["n_pairs"], "diff_pts": r["mean_diff"], "ci_low_pts": r["ci_low"],
            "ci_high_pts": r["ci_high"], "p_value": r["p_value"], "tost_p": tost["p"], "margin_pts": margin,
            "verdict": decided, "pairs_needed": needed}


def feedback_tables(grid: pd.DataFrame, plans: pd.DataFrame, rollouts: pd.DataFrame, replans: pd.DataFrame | None,
                    margin: float = MARGIN_PTS, seed: int = 0) -> dict[str, pd.DataFrame]:
    """``success`` (arm x mode: plan success share with a bootstrap interval over plans, replans and planning time
    per rollout and per success), ``critic`` (each arm against the baseline arm within each mode) and ``feedback``
    (each arm's other modes against its open loop) -- the module docstring."""
    wide = _rates(plans, rollouts)
    replans = replans if replans is not None else pd.DataFrame(columns=["plan_id", "rollout", "plan_time_s"])
    replan_s = replans.groupby("plan_id")["plan_time_s"].sum() if len(replans) else pd.Series(dtype=float)
    replan_n = replans.groupby("plan_id").size() if len(replans) else pd.Series(dtype=float)
    rows = []
    for r in grid.itertuples(index=False):
        mine = plans[plans["variant"] == r.variant]
        ran = rollouts[rollouts["variant"] == r.variant]
        mean, lo, hi, n = bootstrap_mean_ci(wide[r.variant].to_numpy() if r.variant in wide else [], seed=seed)
        replanned = float(replan_s.reindex(mine["plan_id"]).fillna(0.0).sum())
        planning = float(mine["plan_time_s"].sum()) + replanned
        # An unsolved plan has no rollouts but stands for as many failed executions as a solved one has rollouts.
        per_plan = ran.groupby("plan_id").size().reindex(mine["plan_id"]).fillna(0).to_numpy()
        slots = np.where(per_plan > 0, per_plan, per_plan.max() if len(per_plan) and per_plan.max() > 0 else 1)
        execution = (float((mine["plan_time_s"].to_numpy() * slots).sum()) + replanned) / max(float(slots.sum()), 1.0)
        successes = int(ran["success"].astype(bool).sum())
        rows.append({"arm": r.arm, "mode": r.mode, "variant": r.variant, "plans": n, "success_pct": mean,
                     "ci_low_pct": lo, "ci_high_pct": hi, "rollouts": len(ran),
                     "replans_per_rollout": float(replan_n.reindex(mine["plan_id"]).fillna(0).sum() / max(len(ran), 1)),
                     "planning_s_per_rollout": planning / max(len(ran), 1),
                     "planning_s_per_execution": execution,
                     "planning_s_per_success": planning / successes if successes else float("nan")})
    success = pd.DataFrame(rows)
    baseline = next((a for a in grid["arm"].unique() if a == STANDARD), grid["arm"].iloc[0] if len(grid) else None)
    critic, feedback, longer = [], [], []
    for mode, group in grid.groupby("mode", sort=False):
        base = group[group["arm"] == baseline]
        for r in group.itertuples(index=False):
            if len(base) and r.arm != baseline and r.variant in wide and base["variant"].iloc[0] in wide:
                critic.append({"mode": mode, "arm": r.arm, **_compare(wide, r.variant, base["variant"].iloc[0],
                                                                       margin, seed)})
    for arm, group in grid.groupby("arm", sort=False):
        ref = group[group["mode"] == OPEN]
        for r in group[group["mode"] != OPEN].itertuples(index=False):
            if len(ref) and r.variant in wide and ref["variant"].iloc[0] in wide:
                feedback.append({"arm": arm, "mode": r.mode, **_compare(wide, r.variant, ref["variant"].iloc[0],
                                                                        margin, seed)})
        for r in group[(group["mode"] != OPEN) & ~group["mode"].map(_longer)].itertuples(index=False):
            for o in group[group["mode"].map(_longer)].itertuples(index=False):
                if r.variant in wide and o.variant in wide:
                    longer.append({"arm": arm, "mode": r.mode, "against": o.mode,
                                   **_compare(wide, r.variant, o.variant, margin, seed)})
    return {"success": success, "critic": pd.DataFrame(critic), "feedback": pd.DataFrame(feedback),
            "longer": pd.DataFrame(longer)}


def particle_promises(plans: pd.DataFrame, rollouts: pd.DataFrame, particles: pd.DataFrame,
                      problems: dict[int, dict]) -> pd.DataFrame:
    """Per particle variant: its plans' promised success (share of particles alive inside the goal disc at the end)
    and survival (share alive), means over solved plans, beside its rollouts' success and non-collision shares."""
    rows = []
    for variant, mine in particles.groupby("variant", sort=False):
        last = mine[mine["segment"] == mine.groupby("plan_id")["segment"].transform("max")]
        goal = last["goal"].map(lambda g: np.asarray(problems[int(g)]["goal_center"], dtype=float))
        radius = last["goal"].map(lambda g: float(problems[int(g)]["goal_radius"]))
        xy = last[["x_mm", "y_mm"]].to_numpy(dtype=float)
        inside = last["alive"].to_numpy(bool) & (np.linalg.norm(xy - np.stack(goal.to_list()), axis=1) <= radius)
        ran = rollouts[rollouts["variant"] == variant]
        rows.append({"variant": variant, "plans": last["plan_id"].nunique(),
                     "promised_success_pct": 100 * float(pd.Series(inside).groupby(last["plan_id"].to_numpy()).mean()
                                                         .mean()),
                     "promised_alive_pct": 100 * float(last.groupby("plan_id")["alive"].mean().mean()),
                     "rollout_success_pct": 100 * float(ran["success"].astype(bool).mean()) if len(ran) else np.nan,
                     "rollout_no_collision_pct": 100 * float((ran["outcome"] != "collision").mean()) if len(ran)
                     else np.nan,
                     "solved_pct": 100 * float((plans.loc[plans["variant"] == variant, "status"] == "solved").mean())})
    return pd.DataFrame(rows)


def _verdict_cell(r) -> str:
    extra = f" (~{int(r.pairs_needed)} pairs)" if r.verdict == "undecided" and np.isfinite(r.pairs_needed) else ""
    return f"{r.verdict}{extra}"


def feedback_markdown(tables: dict[str, pd.DataFrame], promises: pd.DataFrame | None = None) -> list[str]:
    """The report's section on open loop against feedback (``feedback_tables``' and ``particle_promises``')."""
    s, c, f = tables["success"], tables["critic"], tables["feedback"]
    margin = float(c["margin_pts"].iloc[0]) if len(c) else MARGIN_PTS
    lines = ["## Open loop against feedback", "",
             "Each arm plans alike in every mode (the same first plan per seed) and executes open loop or with "
             "feedback. Success: mean over plans of the share of their rollouts that reached the goal, with a "
             "bootstrap interval over plans; planning time: the first plan's and every replan's seconds, per rollout "
             "(the first plan shared by its rollouts), per execution (the whole first plan and the rollout's "
             "replans: an execution from a start of its own) and per rollout that reached the goal.", "",
             "| arm | mode | plans | success % [95 % CI] | replans / rollout | planning s / rollout | "
             "planning s / execution | planning s / success |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in s.itertuples(index=False):
        lines.append(f"| {md_cell(r.arm)} | {md_cell(r.mode)} | {r.plans} | {fmt_number(r.success_pct)} "
                     f"{fmt_interval(r.ci_low_pct, r.ci_high_pct)} | {fmt_number(r.replans_per_rollout)} | "
                     f"{fmt_number(r.planning_s_per_rollout, 2)} | {fmt_number(r.planning_s_per_execution, 2)} | "
                     f"{fmt_number(r.planning_s_per_success, 2)} |")
    for title, table in (("Each arm against the baseline arm within each mode (arm minus baseline, points)", c),
                         ("Feedback's effect on each arm (the mode minus the arm's open loop, points)", f)):
        if not len(table):
            continue
        lines += ["", f"{title}; paired by plan seed, sign-flip p, TOST at +/-{margin:g} points; verdict: better / "
                  "worse / equivalent / undecided (with the pairs a decision would need):", "",
                  "| mode | arm | pairs | difference [95 % CI] | p | TOST p | verdict |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in table.itertuples(index=False):
            lines.append(f"| {md_cell(r.mode)} | {md_cell(r.arm)} | {r.n_pairs} | {fmt_number(r.diff_pts)} "
                         f"{fmt_interval(r.ci_low_pts, r.ci_high_pts)} | {fmt_number(r.p_value, 3)} | "
                         f"{fmt_number(r.tost_p, 3)} | {_verdict_cell(r)} |")
    longer = tables.get("longer")
    if longer is not None and len(longer):
        lines += ["", "Feedback against searching longer: each arm's replanning minus its open loop with a longer "
                  "search (the iterations in the mode's name), points; paired by plan seed, sign-flip p, TOST at "
                  f"+/-{margin:g} points:", "",
                  "| arm | mode | against | pairs | difference [95 % CI] | p | TOST p | verdict |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in longer.itertuples(index=False):
            lines.append(f"| {md_cell(r.arm)} | {md_cell(r.mode)} | {md_cell(r.against)} | {r.n_pairs} | "
                         f"{fmt_number(r.diff_pts)} {fmt_interval(r.ci_low_pts, r.ci_high_pts)} | "
                         f"{fmt_number(r.p_value, 3)} | {fmt_number(r.tost_p, 3)} | {_verdict_cell(r)} |")
    if promises is not None and len(promises):
        lines += ["", "The particle planner's promise against its rollouts (means over its solved plans; promised: "
                  "the share of its particles alive inside the goal disc, and alive, at the plan's end):", "",
                  "| variant | plans solved % | promised success % | rollouts' success % | promised alive % | "
                  "rollouts without collision % |", "| --- | --- | --- | --- | --- | --- |"]
        for r in promises.itertuples(index=False):
            lines.append(f"| {md_cell(r.variant)} | {fmt_number(r.solved_pct)} | {fmt_number(r.promised_success_pct)} "
                         f"| {fmt_number(r.rollout_success_pct)} | {fmt_number(r.promised_alive_pct)} | "
                         f"{fmt_number(r.rollout_no_collision_pct)} |")
    return [*lines, ""]
