"""OMPL's planners (the ``ompl`` extra) on our propagator, validity checking and costs: the single integrator around
a disc of tests/test_planner.py (known optimum), a loaded toy with a failure classifier, and the hand's learned model.

The registry and config tests run without OMPL too; the planning tests need it (CI installs the extra)."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from pydantic import ValidationError

from bench_critic.planning import ompl_planner
from bench_critic.planning.geometry import Polygon, obstacle_clearance
from bench_critic.planning.interfaces import PLANNERS, make_cost, make_planner
from bench_critic.planning.ompl_planner import OmplRRTConfig, OmplSSTConfig
from bench_critic.planning.problem import Problem, Workspace
from bench_critic.scenario import ScenarioError, load_scenario

from conftest import SCENARIOS, run_in_pool, suite_quick
from test_planner import CLEARANCE, GOAL, GOAL_R, OBSTACLE, OPTIMUM, START, HalfPlaneCritic, SingleIntegrator, problem

needs_ompl = pytest.mark.skipif(importlib.util.find_spec("ompl") is None, reason="needs the ompl extra")
NAMES = ["ompl-sst", "ompl-rrt"]


def solve(name, cost=None, seed=0, prob=None, dynamics=None, classifier=None, **cfg):
    planner = make_planner({"name": name, **cfg}, prob or problem(), dynamics or SingleIntegrator(),
                           cost or make_cost("path_length"), classifier)
    return planner.solve(seed)


# ---------------------------------------------------------------------- registry and settings (no OMPL needed)
def test_both_planners_are_registered_with_their_settings():
    assert {"tree", *NAMES} <= set(PLANNERS.names()) and PLANNERS.names()[0] == "tree"
    assert PLANNERS.entry("ompl-sst").config is OmplSSTConfig and PLANNERS.entry("ompl-rrt").config is OmplRRTConfig
    cfg = PLANNERS.validate_config({"name": "ompl-sst", "pruning_radius": 0.5, "duration": [2, 8]})
    assert isinstance(cfg, OmplSSTConfig) and cfg.pruning_radius == 0.5 and cfg.duration == (2, 8)
    assert cfg.iterations == 4000 and cfg.selection_radius == 2.0 and OmplRRTConfig().duration == (1, 10)


@pytest.mark.parametrize("bad, message", [
    ({"duration": [5, 2]}, "low <= high"),
    ({"iterations": None}, "at least one budget"),
    ({"pruning_radius": -1.0}, "pruning_radius"),
    ({"selection_radius": 1.0, "candidates": 8}, "candidates"),  # a tree planner setting
])
def test_bad_settings_are_refused(bad, message):
    with pytest.raises(ValidationError, match=message):
        OmplSSTConfig(**bad)


def test_a_scenario_selects_an_ompl_planner_by_name():
    sc = load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides={
        "planning": {"planner": {"name": "ompl-sst", "iterations": None, "propagations": 20000, "goal_bias": 0.1}}})
    assert isinstance(sc.planning.planner, OmplSSTConfig) and sc.planning.planner.propagations == 20000
    with pytest.raises(ScenarioError, match="selection_radius"):
        load_scenario(SCENARIOS / "horseshoe.yaml", "quick",
                      overrides={"planning": {"planner": {"name": "ompl-rrt", "selection_radius": 1.0}}})


def test_without_ompl_the_planner_names_the_extra_but_settings_still_validate(monkeypatch):
    ompl_planner._ompl.cache_clear()
    monkeypatch.setitem(sys.modules, "ompl", None)  # import ompl -> ImportError
    try:
        assert isinstance(PLANNERS.validate_config({"name": "ompl-rrt"}), OmplRRTConfig)
        with pytest.raises(ImportError, match="ompl==2.0.1"):
            make_planner("ompl-sst", problem(), SingleIntegrator(), make_cost("path_length"))
    finally:
        ompl_planner._ompl.cache_clear()


# ---------------------------------------------------------------------- planning (OMPL)
@needs_ompl
@pytest.mark.parametrize("name", NAMES)
def test_a_plan_replays_on_the_dynamics_and_stays_valid(name):
    prob = problem()
    plan = solve(name, iterations=3000, seed=4)
    assert plan.solved, plan.stats.summary()
    xy = plan.states[:, :2]
    assert (obstacle_clearance(prob.obstacles, xy) >= CLEARANCE).all() and prob.workspace.contains(xy).all()
    assert prob.in_goal(xy[-1]) and not prob.in_goal(xy[:-1]).any()  # ends at its first step inside the goal
    replay = SingleIntegrator().rollout(plan.states[:1], plan.actions[None])[0]
    np.testing.assert_allclose(replay, plan.states, atol=1e-9)
    assert len(plan.actions) == plan.segment_durations.sum() and len(plan.states) == len(plan.actions) + 1
    assert ((plan.segment_durations >= 1) & (plan.segment_durations <= 10)).all()
    assert np.abs(plan.actions).max() <= 1.0
    length = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
    assert plan.path_length_mm == pytest.approx(length) and plan.cost == pytest.approx(length)
    np.testing.assert_allclose(np.add.reduceat(np.linalg.norm(np.diff(xy, axis=0), axis=1),
                                               np.r_[0, np.cumsum(plan.segment_durations)[:-1]]), plan.segment_costs)
    stats = plan.stats
    assert stats.model_transitions > 0 and stats.iterations <= 3000 and 0 < stats.iteration_to_first <= stats.iterations
    assert stats.best_cost_trace[-1][2] == pytest.approx(plan.cost) and stats.time_to_first_s <= stats.plan_time_s


@needs_ompl
def test_sst_cost_never_gets_worse_with_budget_and_never_beats_the_optimum():
    budgets = (500, 2000, 6000)
    costs = np.array([[solve("ompl-sst", iterations=n, seed=s).cost for n in budgets] for s in range(2)])
    assert np.isfinite(costs).all(), costs
    assert costs.min() >= OPTIMUM - 0.05, (costs, OPTIMUM)  # steps may cut the disc's arc by a chord (~0.01 mm)
    assert (np.diff(costs, axis=1) <= 1e-9).all(), costs  # same seed, larger budget: the earlier bound is kept
    assert costs[:, -1].mean() < 1.3 * OPTIMUM, (costs, OPTIMUM)
    trace = solve("ompl-sst", iterations=6000, seed=0).stats.best_cost_trace
    assert (np.diff([c for _, _, c, _ in trace]) < 0).all() and (np.diff([i for i, *_ in trace]) > 0).all()


@needs_ompl
@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_plan_and_the_budgets_hold(name):
    a, b, c = (solve(name, iterations=800, seed=s) for s in (7, 7, 8))
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)
    by_steps = solve(name, iterations=None, propagations=2000, seed=1)
    assert by_steps.stats.model_transitions <= 2000 + 10 and by_steps.stats.plan_time_s < 60
    by_time = solve(name, iterations=None, time_limit_s=0.3, seed=1)
    assert by_time.stats.plan_time_s < 5.0


@needs_ompl
@pytest.mark.parametrize("name", NAMES)
def test_an_unreachable_goal_ends_without_a_solution(name):
    wall = Polygon([(-1.0, -25.0), (1.0, -25.0), (1.0, 25.0), (-1.0, 25.0)])
    plan = solve(name, iterations=300, prob=problem(obstacles=[wall]))
    assert plan.status == "no_solution" and np.isnan(plan.cost) and len(plan.actions) == 0
    assert plan.stats.iterations == 300 and plan.stats.nodes > 20 and np.isnan(plan.stats.time_to_first_s)


class LoadedIntegrator:
    """(x, y, load_l, load_r): positions as the single integrator, loads relax towards the action."""

    def rollout(self, start_states, actions):
        s = np.asarray(start_states, float)
        out = [s]
        for t in range(np.asarray(actions).shape[1]):
            u = np.asarray(actions)[:, t]
            s = np.concatenate([s[:, :2] + u, s[:, 2:] + 0.5 * (u - s[:, 2:])], axis=1)
            out.append(s)
        return np.stack(out, axis=1)


class AboveFails:
    """A failure classifier: a transition from above the x axis fails."""

    def prob(self, states, actions):
        return np.where(np.asarray(states)[:, 1] > 0.0, 0.9, 0.1)


@needs_ompl
@pytest.mark.parametrize("name", NAMES)
def test_loads_and_the_failure_classifier_are_respected(name):
    prob = Problem(start=np.array([*START, 0.0, 0.0]), goal_center=np.array(GOAL), goal_radius=GOAL_R,
                   obstacles=[OBSTACLE], workspace=Workspace.box((-30, -20), (30, 20)), clearance_mm=CLEARANCE,
                   load_range=(np.array([-1.0, -1.0]), np.array([1.0, 1.0])))
    plan = solve(name, iterations=4000, seed=2, prob=prob, dynamics=LoadedIntegrator(), classifier=AboveFails())
    assert plan.solved and plan.states.shape[1] == 4
    assert (plan.states[:-1, 1] <= 0.0).all()  # no transition leaves a state above the axis: round the bottom
    assert (AboveFails().prob(plan.states[:-1], plan.actions) < prob.failure_threshold).all()
    np.testing.assert_allclose(LoadedIntegrator().rollout(plan.states[:1], plan.actions[None])[0], plan.states,
                               atol=1e-9)
    assert plan.stats.classifier_calls >= plan.stats.model_transitions > 0


@needs_ompl
@pytest.mark.parametrize("bad_sign", [1.0, -1.0])
def test_sst_with_the_accumulated_critic_cost_routes_through_the_low_error_half(bad_sign):
    """Each edge costs the critic's error at its start (5 in the bad half, 1 in the good), summed over the plan."""
    plan = solve("ompl-sst", make_cost("accumulated", HalfPlaneCritic(bad_sign)), iterations=8000, seed=1)
    assert plan.solved
    assert (bad_sign * plan.states[:, 1] <= 1e-9).mean() > 0.9, plan.states[:, 1]
    assert (plan.segment_costs == 1.0).mean() > 0.9, plan.segment_costs
    starts = np.r_[0, np.cumsum(plan.segment_durations)[:-1]]
    np.testing.assert_array_equal(plan.segment_costs, np.where(bad_sign * plan.states[starts, 1] > 0, 5.0, 1.0))
    assert plan.cost == pytest.approx(plan.segment_costs.sum()) and plan.stats.critic_calls > 0


@needs_ompl
def test_sst_plans_on_the_hands_learned_model_with_its_classifier(quick_data, quick_model, tmp_path):
    from bench_critic.experiments.planning import start_and_loads
    from bench_critic.models.config import ModelsConfig
    from bench_critic.models.fitting import failure_classifier

    ds, key, model_eps, _ = quick_data
    clf = failure_classifier(ds, key, model_eps, ModelsConfig(), 0, tmp_path)
    start, loads = start_and_loads(ds)
    ws = Workspace.from_positions(ds.table[["x_mm", "y_mm"]].to_numpy(), 2.0, 3)
    prob = Problem(start=start, goal_center=start[:2] + [0.0, 5.0], goal_radius=1.5, obstacles=[], workspace=ws,
                   success_radius=4.0, load_range=loads)
    # SST's radii at the scale of this 5 mm problem (its defaults, 2 and 1 mm, suit the horseshoe: here they keep
    # the search near the grasp). Measured over models of 4 training seeds x 4 plan seeds (another CPU's rounding
    # is a far smaller change than another training seed): first solution after 65-1,162 iterations, median ~250,
    # so 3,000 iterations solve with room to spare and three seeds all failing would take a broken planner.
    tries = []
    for seed in range(3):
        plan = solve("ompl-sst", seed=seed, prob=prob, dynamics=quick_model, classifier=clf, iterations=3000,
                     selection_radius=0.5, pruning_radius=0.25)
        tries.append(plan.stats.summary())
        if plan.solved:
            break
    assert plan.solved, tries
    assert prob.valid_positions(plan.states[:, :2]).all() and prob.in_goal(plan.states[-1, :2])
    assert (clf.prob(plan.states[:-1], plan.actions) < prob.failure_threshold).all()
    # The model's float32 rollout of the whole plan against its steps one at a time: equal to ~1e-6 mm.
    np.testing.assert_allclose(quick_model.rollout(plan.states[:1], plan.actions[None])[0], plan.states, atol=1e-4)
    assert plan.stats.classifier_calls == plan.stats.model_transitions


@needs_ompl
def test_a_planning_run_plans_rolls_out_and_reports_with_ompl(quick_cache, quick_data, tmp_path):
    """The planning experiment with ``planning.planner: {name: ompl-rrt}``: plans, rollouts and their tables."""
    from bench_critic.tracking.tables import read_table

    goal = {"center": [0.0, -95.0], "radius": 1.5, "success_radius": 4.0}
    sc = suite_quick({"planning": {
        "variants": ["STANDARD"], "seeds": 1, "rollouts": 2, "goals": [goal],
        "planner": {"name": "ompl-rrt", "iterations": 6000}}})  # RRT stops at its first solution: measured after
    # 31-880 iterations over models of 4 training seeds x 3 plan seeds, so this budget holds on any CPU's model
    run_in_pool(sc, tmp_path / "run", quick_cache)
    plans = read_table(tmp_path / "run" / "plans")
    assert list(plans["status"]) == ["solved"] and plans["nodes"].iloc[0] > 1
    assert len(read_table(tmp_path / "run" / "rollouts")) == 2
