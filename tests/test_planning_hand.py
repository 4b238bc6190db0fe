"""Planning on the learned model of the real (simulated) hand, rolled out open loop on the hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench_critic.evaluation.rollouts import OUTCOMES, outcome_of, roll_out, tracking_rmse
from bench_critic.experiments import get_kind
from bench_critic.experiments.planning import build_problems, start_and_loads
from bench_critic.hand.hand import Failure
from bench_critic.models.config import ModelsConfig
from bench_critic.models.fitting import failure_classifier
from bench_critic.planning.config import PlannerConfig
from bench_critic.planning.costs import make_cost
from bench_critic.planning.geometry import Circle
from bench_critic.planning.planner import Planner
from bench_critic.planning.problem import Problem, Workspace
from bench_critic.scenario import load_scenario
from bench_critic.tracking.recording import recording_summary
from bench_critic.tracking.rundir import RunDir, read_manifest
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS


@pytest.fixture(scope="module")
def hand_problem(quick_scenario, quick_data):
    """A short, open problem: from the grasp 5 mm up towards the palm (both fingers closing)."""
    ds = quick_data[0]
    start, loads = start_and_loads(ds)
    ws = Workspace.from_positions(ds.table[["x_mm", "y_mm"]].to_numpy(), 2.0, 3)
    return Problem(start=start, goal_center=start[:2] + [0.0, 5.0], goal_radius=1.5, obstacles=[], workspace=ws,
                   success_radius=4.0, load_range=loads)


def test_a_short_plan_on_the_hand_rolls_out_with_success(quick_scenario, quick_data, quick_model, hand_problem,
                                                          tmp_path):
    ds, key, model_eps, _ = quick_data
    clf = failure_classifier(ds, key, model_eps, ModelsConfig(), 0, tmp_path)
    planner = Planner(hand_problem, quick_model, make_cost("STANDARD"), PlannerConfig(iterations=600), clf)
    plan = planner.solve(0)
    assert plan.solved, plan.stats.summary()
    assert hand_problem.valid_positions(plan.states[:, :2]).all()
    assert (clf.prob(plan.states[:-1], plan.actions) < hand_problem.failure_threshold).all()
    assert hand_problem.in_goal(plan.states[-1, :2])
    rollouts = roll_out(quick_scenario.hand, quick_scenario.seed, plan.actions, plan.states, hand_problem, 5, (0,))
    assert {r.outcome for r in rollouts} <= set(OUTCOMES)
    assert sum(r.success for r in rollouts) >= 1, [(r.outcome, r.final_distance_mm) for r in rollouts]
    # Rollouts differ (each its own variation seed) but follow the plan to within a few mm.
    assert len({round(r.rmse_mm, 6) for r in rollouts}) == 5
    assert max(r.rmse_mm for r in rollouts) < 5.0
    again = roll_out(quick_scenario.hand, quick_scenario.seed, plan.actions, plan.states, hand_problem, 2, (0,))
    np.testing.assert_array_equal(again[1].positions, rollouts[1].positions)  # same seed, same rollout


def test_rollout_outcomes_and_tracking_error(hand_problem):
    wall = Circle(tuple(hand_problem.start[:2] + [0.0, 2.0]), 1.0)
    blocked = Problem(start=hand_problem.start, goal_center=hand_problem.goal_center, goal_radius=1.5,
                      obstacles=[wall], workspace=hand_problem.workspace, success_radius=4.0,
                      load_range=hand_problem.load_range)
    up = hand_problem.start[:2] + np.linspace(0, 1, 6)[:, None] * [0.0, 5.0]
    assert outcome_of(up, Failure.NONE, hand_problem) == "success"
    assert outcome_of(up, Failure.NONE, blocked) == "collision"
    assert outcome_of(up, Failure.DROP, hand_problem) == "drop"
    assert outcome_of(up[:1], Failure.NONE, hand_problem) == "missed_goal"  # 5 mm short of a 4 mm radius
    assert tracking_rmse(up + [3.0, 4.0], up) == pytest.approx(5.0)
    assert tracking_rmse(up[:3] + [0.0, 1.0], up) == pytest.approx(1.0)  # over the steps both have


def test_planning_experiment_tables_report_and_recording(quick_cache, quick_data, tmp_path):
    """The horseshoe scenario's quick profile, shrunk: one row per plan and per rollout, a report, a recording."""
    sc = load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides={
        "planning": {"variants": ["STANDARD", "H-CRITIC"], "seeds": 2, "rollouts": 2, "planner": {"iterations": 300}}})
    problems = build_problems(sc, quick_data[0])
    assert len(problems) == 1 and len(problems[0].obstacles) == 1
    run_dir = RunDir.create(sc, "test", tmp_path / "run")
    from bench_critic.executors import SerialExecutor

    tables = get_kind("planning").run(sc, run_dir, quick_cache, SerialExecutor())
    run_dir.complete()
    plans, rollouts = read_table(run_dir.path / "plans"), read_table(run_dir.path / "rollouts")
    assert len(plans) == 4 and set(plans["variant"]) == {"STANDARD", "H-CRITIC"}
    solved = plans[plans["status"] == "solved"]
    assert len(rollouts) == 2 * len(solved) and rollouts["outcome"].isin(OUTCOMES).all()
    assert set(rollouts["plan_id"]) == set(solved["plan_id"])
    pd.testing.assert_frame_equal(plans.drop(columns=["plan_time_s", "nodes_per_s", "time_to_first_s",
                                                      "best_cost_trace"]),
                                  tables["plans"].drop(columns=["plan_time_s", "nodes_per_s", "time_to_first_s",
                                                                "best_cost_trace"]))
    # Paired design: both variants plan with the same seeds and roll out with the same variation seeds.
    assert (plans.groupby("variant")["plan_seed"].apply(list).apply(sorted) == [[0, 1], [0, 1]]).all()
    summary = recording_summary(run_dir.path / "recording.rrd")
    assert summary["rollouts"] == len(rollouts) and summary["plans"] == len(solved)
    for name in ("report.md", "table1.md", "table1.tex", "plans.png", "problem.json"):
        assert (run_dir.path / name).is_file(), name
    manifest = read_manifest(run_dir.path)
    assert manifest["status"] == "complete" and "classifier" in manifest["cache_keys"]
