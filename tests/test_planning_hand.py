"""Planning on the learned model of the real (simulated) hand, rolled out open loop on the hand."""

from __future__ import annotations

import numpy as np
import pytest

from bench_critic.cli import main
from bench_critic.evaluation.rollouts import outcome_of, roll_out, tracking_rmse
from bench_critic.experiments.planning import build_problems, start_and_loads
from bench_critic.hand.hand import Failure
from bench_critic.models.config import ModelsConfig
from bench_critic.models.fitting import failure_classifier
from bench_critic.planning.geometry import Circle
from bench_critic.planning.interfaces import make_cost
from bench_critic.planning.planner import Planner, TreePlannerConfig
from bench_critic.planning.problem import Problem, Workspace
from bench_critic.scenario import load_scenario
from bench_critic.tracking.recording import recording_summary
from bench_critic.tracking.rundir import read_manifest
from bench_critic.tracking.schemas import OUTCOMES
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS, suite_quick, suite_quick_args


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
    planner = Planner(hand_problem, quick_model, make_cost("path_length"), TreePlannerConfig(iterations=600), clf)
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


def test_the_readme_main_command_makes_a_complete_run(quick_cache, quick_data, tmp_path, capsys):
    """`bench-critic run scenarios/horseshoe.yaml --profile quick` (the README's main command, at the suite's sizes
    and into this session's cache): one row per plan and per rollout, a report, a recording, a complete manifest."""
    out = tmp_path / "run"
    code = main(["run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", *suite_quick_args(), "--no-progress",
                 "--out", str(out), "--cache-dir", str(quick_cache)])
    assert code == 0
    assert "Table I" in capsys.readouterr().out or (out / "report.md").is_file()
    sc = suite_quick()
    cfg = sc.planning
    problems = build_problems(sc, quick_data[0])
    assert len(problems) == 1 and len(problems[0].obstacles) == 1
    plans, rollouts = read_table(out / "plans"), read_table(out / "rollouts")
    assert len(plans) == len(cfg.variants) * cfg.seeds and plans["plan_id"].is_unique
    assert set(plans["variant"]) == {v.name for v in cfg.variants}
    solved = plans[plans["status"] == "solved"]
    assert len(solved) >= 1
    assert len(rollouts) == cfg.rollouts * len(solved) and rollouts["outcome"].isin(OUTCOMES).all()
    # Whether the main job's rollouts reach the goal depends on the plans, so on the weights this machine trained: it
    # is checked over seeds 1-10 (tests/test_quick_seeds.py, slow), not here on one seed.
    assert set(rollouts["plan_id"]) == set(solved["plan_id"])
    # Paired design: every variant plans with the same seeds.
    assert all(sorted(g) == list(range(cfg.seeds)) for _, g in plans.groupby("variant")["plan_seed"])
    summary = recording_summary(out / "recording.rrd")
    assert summary["rollouts"] == len(rollouts) and summary["plans"] == len(solved)
    # The recording's detail: the first plan seed of each variant shows its tree and its first rollout the 3-D hand,
    # posed at every step the rollout ran, from the poses recorded while it ran.
    poses, tree = read_table(out / "hand_poses"), read_table(out / "tree")
    detailed = solved[solved["plan_seed"] < cfg.detail_plans]
    assert set(poses["plan_id"]) == set(detailed["plan_id"]) and set(poses["rollout"]) == {0}
    ran = rollouts[rollouts["plan_id"].isin(detailed["plan_id"]) & (rollouts["rollout"] == 0)]
    assert len(poses) == int((ran["steps_executed"] + 1).sum())
    assert set(tree["plan_id"]) == set(plans[plans["plan_seed"] < cfg.detail_plans]["plan_id"])
    assert summary["hands"] == len(detailed) and summary["hand_steps"] == len(poses)
    paths = read_table(out / "paths")
    planned, rolled = paths[paths["kind"] == "plan"], paths[paths["kind"] == "rollout"]
    assert planned["u_left"].abs().max() <= 1.0 and planned["load_left_n"].notna().all()
    assert rolled["load_right_n"].notna().all() and rolled["u_left"].isna().all()
    # the yardstick's target, measured where each rollout really was: finite where a segment ran in full
    assert rolled["actual_mm"].notna().any() and (rolled["actual_mm"].dropna() >= 0).all()
    for name in ("report.md", "table1.md", "table1.tex", "plans.png", "success.png", "problem.json",
                 "instrument.json"):
        assert (out / name).is_file(), name
    # the system under test, measured beside the result
    assert "Hand: padded (version 2), measured on this run's data" in (out / "report.md").read_text()
    manifest = read_manifest(out)
    assert manifest["status"] == "complete" and "classifier" in manifest["cache_keys"]
    assert manifest["git"]["commit"] and manifest["packages"]["rerun-sdk"]
    assert main(["report", str(out)]) == 0  # rebuilt from the stored tables alone
    table1 = (out / "table1.md").read_text()
    assert main(["report", str(out), "--out", str(tmp_path / "elsewhere")]) == 0
    assert (tmp_path / "elsewhere" / "table1.md").read_text() == table1
    assert "Hand: padded" in (tmp_path / "elsewhere" / "report.md").read_text()
    (out / "instrument.json").unlink()  # a run made before instruments were measured
    assert main(["instrument", str(out), "--cache-dir", str(quick_cache)]) == 0
    assert "Hand: padded" in (out / "report.md").read_text()
    assert not (tmp_path / "elsewhere" / "cells").exists()
    assert main(["report", str(out), "--out", str(tmp_path / "rerecorded"), "--recording"]) == 0
    size = (tmp_path / "rerecorded" / "recording.rrd").stat().st_size
    assert read_manifest(tmp_path / "rerecorded")["recording_bytes"] == size  # the size of the recording rewritten
    assert main(["replay", str(out), "--print-only"]) == 0
    assert str(out / "recording.rrd") in capsys.readouterr().out


def test_the_five_goals_scenario_poses_separated_valid_goals(quick_data):
    sc = load_scenario(SCENARIOS / "five_goals.yaml", "quick")
    problems = build_problems(sc, quick_data[0])
    spec = sc.planning.random_goals
    assert len(problems) == spec.count
    centres = np.array([p.goal_center for p in problems])
    assert min(np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1:]) >= 2 * spec.success_radius
    for p in problems:
        assert len(p.obstacles) == spec.obstacles
        assert np.linalg.norm(p.goal_center - p.start[:2]) >= spec.min_start_distance_mm
        assert p.valid_positions(p.goal_center[None])[0]
    again = build_problems(sc, quick_data[0])  # seeded: the same goals and obstacles
    assert [q.spec() for q in again] == [q.spec() for q in problems]


def test_the_quick_horseshoe_runs_on_the_rigid_palm_hand_too(tmp_path):
    """Every shipped scenario runs on either registered hand: the first (rigid-palm) hand, selected with
    --hand, collects its own data, plans and rolls out through the same pipeline."""
    out = tmp_path / "rigid"
    code = main(["run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", *suite_quick_args(),
                 "--hand", "rigid-palm", "--no-progress", "--out", str(out), "--cache-dir", str(tmp_path / "cache")])
    assert code == 0
    manifest = read_manifest(out)
    assert manifest["resolved"]["hand"]["model"] == "rigid-palm"
    assert manifest["resolved"]["hand"]["params"]["palm_pad"] is False
    plans = read_table(out / "plans")
    sc = suite_quick(hand="rigid-palm")
    assert len(plans) == len(sc.planning.variants) * sc.planning.seeds
    assert (out / "report.md").is_file()
