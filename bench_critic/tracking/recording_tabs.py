"""What each goal's tab of the recording shows by default, from the tables: the plans with detail, the plan each
variant's panel shows, the hands in their grid order, the region the panels frame.

The writer (:mod:`bench_critic.tracking.recording`) logs from the same answers (the hands' places in the grid), and
:func:`bench_critic.tracking.recording_blueprint.default_blueprint` lays the views out from them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from bench_critic.tracking.recording_blueprint import GoalTab
from bench_critic.tracking.recording_layout import obstacle_loops, xy_pairs

FRAME_MARGIN = 0.12
"""The 2-D panels frame the goal's paths, goal and start with this share of their larger extent around them (at
least :data:`FRAME_MIN_MARGIN_MM`)."""
FRAME_MIN_MARGIN_MM = 3.0


def featured_plans(plans: pd.DataFrame, hand_poses: pd.DataFrame, tree: pd.DataFrame) -> set[str]:
    """The plans with detail: those with a tree or hand poses; without either table's rows, the lowest solved plan
    seed of each goal and variant."""
    ids = set(hand_poses["plan_id"]) | set(tree["plan_id"])
    if ids:
        return ids
    solved = plans[plans["status"] == "solved"]
    return set(solved.sort_values("plan_seed", kind="stable").groupby(["goal", "variant"])["plan_id"].first())


def drawn_plans(plans: pd.DataFrame, paths: pd.DataFrame) -> pd.DataFrame:
    """The plans the recording draws in the plane: solved, with a path (in plans-table order)."""
    ids = set(paths["plan_id"]) if "plan_id" in paths else set()
    return plans[(plans["status"] == "solved") & plans["plan_id"].isin(ids)]


def _bounds(problem: dict[str, Any], paths: pd.DataFrame) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of ``paths``' finite positions, the goal's circles, the start and the obstacles
    that reach into that box, with a margin."""
    xy = paths[["x_mm", "y_mm"]].to_numpy(np.float64) if len(paths) else np.zeros((0, 2))
    xy = xy[np.isfinite(xy).all(axis=1)]
    center = xy_pairs([problem["goal_center"]], "goal_center")[0]
    r = max(float(problem["goal_radius"]), float(problem["success_radius"]))
    xy = np.vstack([xy, center - r, center + r, xy_pairs([problem["start"]], "start")])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    for loop in obstacle_loops(problem.get("obstacles", [])):  # whole, where they reach into the frame
        if (loop.min(axis=0) <= hi).all() and (loop.max(axis=0) >= lo).all():
            lo, hi = np.minimum(lo, loop.min(axis=0)), np.maximum(hi, loop.max(axis=0))
    pad = max(FRAME_MARGIN * float((hi - lo).max()), FRAME_MIN_MARGIN_MM)
    return float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad)


def goal_tabs(problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame, hand_poses: pd.DataFrame,
              tree: pd.DataFrame, featured: set[str]) -> list[GoalTab]:
    """One :class:`GoalTab` per problem (in goal order): each variant's panel shows its lowest drawn plan seed with
    detail (else its lowest drawn seed); its hands are the rollouts with a pose of the drawn plans, in plans-table
    order and by rollout (the order the writer places them in the grid); the panels frame the shown plans' paths (the
same frame in each, to compare them), the goal, the start and the obstacles nearby."""
    variants = list(dict.fromkeys(plans["variant"]))
    drawn = drawn_plans(plans, paths)
    chosen = plans[plans["plan_id"].isin(featured)].sort_values(["goal", "plan_seed"], kind="stable")
    poses = hand_poses.drop_duplicates(["plan_id", "rollout"]).sort_values("rollout", kind="stable")
    rollouts_of = {pid: [int(k) for k in g["rollout"]] for pid, g in poses.groupby("plan_id", sort=False)}
    with_tree = set(tree["plan_id"])
    tabs = []
    for problem in sorted(problems, key=lambda p: int(p["goal"])):
        goal = int(problem["goal"])
        mine = drawn[drawn["goal"] == goal]
        seeds = {str(v): sorted(int(s) for s in g["plan_seed"]) for v, g in mine.groupby("variant", sort=False)}
        detailed = set(mine.loc[mine["plan_id"].isin(featured), "plan_id"])
        shown = {}
        for variant, group in mine.sort_values("plan_seed", kind="stable").groupby("variant", sort=False):
            best = group[group["plan_id"].isin(detailed)]
            shown[str(variant)] = int((best if len(best) else group)["plan_seed"].iloc[0])
        hands = [(str(p.variant), int(p.plan_seed), k) for p in mine.itertuples(index=False)
                 for k in rollouts_of.get(p.plan_id, [])]
        trees = [(str(p.variant), int(p.plan_seed)) for p in mine.itertuples(index=False) if p.plan_id in with_tree]
        detail = [(str(r.variant), int(r.plan_seed)) for r in chosen[chosen["goal"] == goal].itertuples(index=False)]
        on_show = set(mine.loc[[shown.get(str(v)) == int(s) for v, s in zip(mine["variant"], mine["plan_seed"],
                                                                             strict=True)], "plan_id"])
        own = paths[paths["plan_id"].isin(on_show)] if on_show else paths.iloc[:0]
        tabs.append(GoalTab(goal=goal, variants=variants, seeds=seeds, shown=shown, trees=trees, featured=detail,
                            hands=hands, bounds=_bounds(problem, own)))
    return tabs
