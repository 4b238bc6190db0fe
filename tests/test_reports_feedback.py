"""The report's open loop against feedback section, on synthetic tables with known differences."""

from __future__ import annotations

import numpy as np
import pandas as pd

from bench_critic.reports.feedback import OPEN, feedback_grid, feedback_markdown, feedback_tables, particle_promises

RESOLVED = {"planning": {"variants": [
    "STANDARD", "H-CRITIC",
    {"name": "STANDARD-R", "cost": {"name": "path_length"}, "execution": {"name": "replan", "k": 40}},
    {"name": "H-CRITIC-R", "cost": {"name": "moving_average"}, "critic": "H-CRITIC",
     "execution": {"name": "replan", "k": 40}},
    {"name": "PARTICLE", "cost": {"name": "path_length"}, "planner": {"particles": {"count": 4}}}]}}
SEEDS = 30


def _tables(successes: dict[str, np.ndarray]):
    """Plans and rollouts with 10 rollouts per plan, ``successes[variant][seed]`` of them reaching the goal."""
    plans, rollouts = [], []
    for v, hits in successes.items():
        for s, h in enumerate(hits):
            pid = f"{v}/g0/s{s}"
            plans.append({"plan_id": pid, "variant": v, "goal": 0, "plan_seed": s, "status": "solved",
                          "plan_time_s": 2.0})
            rollouts += [{"plan_id": pid, "variant": v, "goal": 0, "plan_seed": s, "rollout": k, "success": k < h,
                          "outcome": "success" if k < h else "collision"} for k in range(10)]
    return pd.DataFrame(plans), pd.DataFrame(rollouts)


def test_the_grid_pairs_arms_across_modes_and_is_empty_without_feedback():
    grid = feedback_grid(RESOLVED).set_index("variant")
    assert grid.loc["STANDARD-R", "arm"] == "STANDARD" and grid.loc["H-CRITIC-R", "arm"] == "H-CRITIC"
    assert grid.loc["STANDARD", "mode"] == OPEN and grid.loc["STANDARD-R", "mode"] == "replan (k 40)"
    assert grid.loc["PARTICLE", "arm"] == "PARTICLE" and grid.loc["PARTICLE", "particles"]
    assert feedback_grid({"planning": {"variants": ["STANDARD", "H-CRITIC"]}}).empty
    # A scenario-wide replan with an open-loop variant of its own: the modes swap, the arms stay.
    swapped = {"planning": {"execution": {"name": "replan", "k": 10}, "variants": [
        "STANDARD", {"name": "STANDARD-OL", "cost": {"name": "path_length"}, "execution": {"name": "open_loop"}}]}}
    grid = feedback_grid(swapped).set_index("variant")
    assert grid.loc["STANDARD", "mode"] == "replan (k 10)" and grid.loc["STANDARD-OL", "mode"] == OPEN
    assert set(grid["arm"]) == {"STANDARD-OL"}


def test_known_effects_end_in_their_verdicts():
    rng = np.random.default_rng(0)
    base = rng.integers(0, 6, SEEDS)
    noise = rng.integers(-1, 2, SEEDS)
    successes = {"STANDARD": base, "H-CRITIC": np.clip(base + noise, 0, 10),  # the same, within a point or so
                 "STANDARD-R": np.clip(base + 4, 0, 10),  # feedback: +40 points
                 "H-CRITIC-R": np.clip(base + 4 + noise, 0, 10), "PARTICLE": np.zeros(SEEDS, int)}
    plans, rollouts = _tables(successes)
    replans = pd.DataFrame([{"plan_id": f"STANDARD-R/g0/s{s}", "rollout": k, "plan_time_s": 0.5}
                            for s in range(SEEDS) for k in range(10)])
    t = feedback_tables(feedback_grid(RESOLVED), plans, rollouts, replans)
    critic = t["critic"].set_index(["mode", "arm"])
    assert critic.loc[(OPEN, "H-CRITIC"), "verdict"] == "equivalent"
    assert critic.loc[("replan (k 40)", "H-CRITIC"), "verdict"] == "equivalent"
    assert critic.loc[(OPEN, "PARTICLE"), "verdict"] == "worse"
    effect = t["feedback"].set_index("arm")
    assert effect.loc["STANDARD", "verdict"] == "better" and 35 < effect.loc["STANDARD", "diff_pts"] <= 40
    assert effect.loc["STANDARD", "n_pairs"] == SEEDS
    success = t["success"].set_index("variant")
    assert success.loc["STANDARD-R", "replans_per_rollout"] == 1.0
    assert np.isclose(success.loc["STANDARD-R", "planning_s_per_rollout"], (SEEDS * 2.0 + SEEDS * 10 * 0.5)
                      / (SEEDS * 10))
    assert np.isnan(success.loc["PARTICLE", "planning_s_per_success"])  # no rollout reached the goal
    lines = "\n".join(feedback_markdown(t))
    assert "## Open loop against feedback" in lines and "| replan (k 40) | STANDARD | 30 |" in lines


def test_an_arm_that_searches_longer_is_that_arms_mode_and_replanning_is_set_against_it():
    resolved = {"planning": {"variants": [*RESOLVED["planning"]["variants"][:3],
                                          {"name": "STANDARD-L", "cost": {"name": "path_length"},
                                           "planner": {"iterations": 5300}},
                                          {"name": "PARTICLE-L", "cost": {"name": "path_length"},
                                           "planner": {"particles": {"count": 4}, "iterations": 900}}]}}
    grid = feedback_grid(resolved).set_index("variant")
    assert grid.loc["STANDARD-L", "arm"] == "STANDARD"
    assert grid.loc["STANDARD-L", "mode"] == "open loop (5300 iterations)"
    # Another planner's longer search is not STANDARD's, and an arm in one mode only has no longer search.
    assert grid.loc["PARTICLE-L", "arm"] == "PARTICLE-L" and grid.loc["PARTICLE-L", "mode"] == OPEN
    assert "iterations" not in grid.loc["H-CRITIC", "mode"]
    # The arm's budget from the scenario's planner where the variant gives none; a shorter search is no longer one.
    own = {"planning": {"planner": {"iterations": 4000}, "variants": [
        {"name": "A", "cost": {"name": "path_length"}, "planner": {"iterations": 3000}},
        {"name": "A-R", "cost": {"name": "path_length"}, "planner": {"iterations": 3000},
         "execution": {"name": "replan", "k": 40}},
        "STANDARD", {"name": "S", "cost": {"name": "path_length"}, "planner": {"iterations": 2000}}]}}
    grid = feedback_grid(own).set_index("variant")
    assert grid.loc["STANDARD", "arm"] == "A" and grid.loc["STANDARD", "mode"] == "open loop (4000 iterations)"
    assert grid.loc["S", "arm"] == "S" and grid.loc["S", "mode"] == OPEN
    # Two arms in several modes alike but for their iterations: whose longer search is whose is left unsaid.
    two = {"planning": {"variants": [
        "STANDARD", {"name": "STANDARD-R", "cost": {"name": "path_length"}, "execution": {"name": "replan", "k": 40}},
        {"name": "L", "cost": {"name": "path_length"}, "planner": {"iterations": 5000}},
        {"name": "L-R", "cost": {"name": "path_length"}, "planner": {"iterations": 5000},
         "execution": {"name": "replan", "k": 40}}]}}
    grid = feedback_grid(two).set_index("variant")
    assert grid.loc["L-R", "arm"] == "L" and grid.loc["L", "mode"] == OPEN
    assert grid.loc["STANDARD-R", "arm"] == "STANDARD"
    rng = np.random.default_rng(1)
    base = rng.integers(0, 6, SEEDS)
    successes = {"STANDARD": base, "H-CRITIC": base, "STANDARD-R": np.clip(base + 4, 0, 10),
                 "STANDARD-L": np.clip(base + 1, 0, 10), "PARTICLE-L": base}
    plans, rollouts = _tables(successes)
    plans.loc[plans["variant"] == "STANDARD-L", "plan_time_s"] = 3.0
    replans = pd.DataFrame([{"plan_id": f"STANDARD-R/g0/s{s}", "rollout": k, "plan_time_s": 0.1}
                            for s in range(SEEDS) for k in range(10)])
    t = feedback_tables(feedback_grid(resolved), plans, rollouts, replans)
    longer = t["longer"].set_index("arm")
    assert list(longer.index) == ["STANDARD"] and longer.loc["STANDARD", "against"] == "open loop (5300 iterations)"
    assert longer.loc["STANDARD", "verdict"] == "better" and 25 < longer.loc["STANDARD", "diff_pts"] <= 30
    assert "open loop (5300 iterations)" in set(t["feedback"]["mode"])  # the longer search against the open loop
    assert set(t["critic"]["mode"]) == {OPEN}  # H-CRITIC in the open loop only: no baseline searched as long
    success = t["success"].set_index("variant")
    # Per execution: the whole first plan (2 s) and the rollout's replan (0.1 s); per rollout, the plan is shared.
    assert np.isclose(success.loc["STANDARD-R", "planning_s_per_execution"], 2.1)
    assert np.isclose(success.loc["STANDARD-R", "planning_s_per_rollout"], 0.3)
    assert np.isclose(success.loc["STANDARD-L", "planning_s_per_execution"], 3.0)
    lines = "\n".join(feedback_markdown(t))
    assert "Feedback against searching longer" in lines
    assert "| STANDARD | replan (k 40) | open loop (5300 iterations) | 30 |" in lines


def test_the_particle_promise_counts_the_living_inside_the_goal():
    plans, rollouts = _tables({"PARTICLE": np.array([10, 0])})
    rows = []
    for s in range(2):  # plan 0: 3 of 4 alive, 2 inside the disc; plan 1: all alive, none inside
        for i in range(4):
            inside = s == 0 and i < 2
            rows.append({"plan_id": f"PARTICLE/g0/s{s}", "variant": "PARTICLE", "goal": 0, "plan_seed": s,
                         "segment": 3, "step": 9, "particle": i, "alive": not (s == 0 and i == 3),
                         "x_mm": 0.0 if inside else 5.0, "y_mm": 0.0})
    promise = particle_promises(plans, rollouts, pd.DataFrame(rows), {0: {"goal_center": [0, 0], "goal_radius": 1}})
    r = promise.iloc[0]
    assert r["promised_success_pct"] == 25.0 and r["promised_alive_pct"] == 87.5 and r["rollout_success_pct"] == 50.0
