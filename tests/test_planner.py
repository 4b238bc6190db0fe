"""The tree planner on a system with a known optimum: a single integrator around one disc obstacle."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from bench_critic.planning.config import GoalSpec
from bench_critic.planning.geometry import Circle, Polygon, horseshoe, obstacle_clearance
from bench_critic.planning.interfaces import make_cost
from bench_critic.planning.planner import Planner, TreePlannerConfig
from bench_critic.planning.problem import Problem, ProblemError, Workspace

SPEED = 1.0  # mm per step at |u_i| = 1
OBSTACLE = Circle((0.0, 0.0), 8.0)
CLEARANCE = 0.5
START, GOAL, GOAL_R = (-20.0, 0.0), (20.0, 0.0), 1.0


class SingleIntegrator:
    """x_{t+1} = x_t + SPEED * u_t: the shortest path around a disc is known in closed form."""

    def rollout(self, start_states, actions):
        steps = np.cumsum(SPEED * np.asarray(actions), axis=1)
        s0 = np.asarray(start_states, float)[:, None, :]
        return np.concatenate([s0, s0 + steps], axis=1)


def shortest_around_disc(a, b, centre, radius) -> float:
    """Length of the shortest path from a to b around a disc (the segment ab crosses it)."""
    a, b, o = (np.asarray(v, float) for v in (a, b, centre))
    da, db = np.linalg.norm(a - o), np.linalg.norm(b - o)
    angle = np.arccos(np.dot(a - o, b - o) / (da * db))
    arc = angle - np.arccos(radius / da) - np.arccos(radius / db)
    return float(np.sqrt(da**2 - radius**2) + np.sqrt(db**2 - radius**2) + radius * arc)


# Shortest path to the goal disc = shortest path to its centre less its radius.
OPTIMUM = shortest_around_disc(START, GOAL, OBSTACLE.center, OBSTACLE.radius + CLEARANCE) - GOAL_R


def problem(obstacles=(OBSTACLE,), goal=GOAL) -> Problem:
    return Problem(start=np.array(START), goal_center=np.array(goal), goal_radius=GOAL_R, obstacles=list(obstacles),
                   workspace=Workspace.box((-30, -20), (30, 20)), clearance_mm=CLEARANCE)


class HalfPlaneCritic:
    """A synthetic critic: high predicted error in one half of the plane (y > 0 or y < 0)."""

    with_history = False

    def __init__(self, bad_sign: float):
        self.bad_sign = bad_sign

    def predict(self, queries):
        y = np.asarray(queries)[:, 1]
        return np.where(self.bad_sign * y > 0, 5.0, 1.0)


def solve(cost, iterations, seed=0, prob=None, **cfg):
    planner = Planner(prob or problem(), SingleIntegrator(), cost, TreePlannerConfig(iterations=iterations, **cfg))
    return planner.solve(seed)


def test_known_optimum_is_approached_and_never_beaten():
    """Path length converges toward the optimum as the budget grows, and never goes below it."""
    budgets = (300, 1500, 6000)
    costs = np.array([[solve(make_cost("path_length"), n, seed=s).cost for n in budgets] for s in range(3)])
    assert np.isfinite(costs).all(), costs
    # The plan's length is measured between its steps, which may cut the disc's arc by a chord: at most
    # ~0.01 mm here (1.4 mm steps on an 8.5 mm radius).
    assert costs.min() >= OPTIMUM - 0.05, (costs, OPTIMUM)
    means = costs.mean(axis=0)
    assert means[0] > means[1] > means[2], means
    assert means[2] < 1.08 * OPTIMUM, (means, OPTIMUM)
    # Anytime: a larger budget from the same seed keeps the earlier solution's bound.
    assert (np.diff(costs, axis=1) <= 1e-9).all(), costs


def test_the_anytime_trace_records_each_improvement_and_ends_at_the_plan():
    plan = solve(make_cost("path_length"), 1500, seed=1)
    trace = plan.stats.best_cost_trace
    iterations, times, costs, lengths = (np.array(c) for c in zip(*trace, strict=True))
    assert len(trace) >= 2 and (np.diff(iterations) > 0).all() and (np.diff(times) >= 0).all()
    assert (np.diff(costs) < 0).all()  # only improvements are traced
    assert costs[-1] == pytest.approx(plan.cost) and lengths[-1] == pytest.approx(plan.path_length_mm)
    assert np.allclose(costs, lengths)  # for path length the cost is the length


def test_plans_stay_clear_of_obstacles_and_reach_the_goal():
    prob = problem()
    plan = solve(make_cost("path_length"), 1500, seed=4)
    assert plan.solved
    xy = plan.states[:, :2]
    assert (obstacle_clearance(prob.obstacles, xy) >= CLEARANCE).all()
    assert prob.in_goal(xy[-1]) and not prob.in_goal(xy[:-1]).any()
    # The plan is the dynamics applied to its own actions, and its length is what was reported.
    replay = SingleIntegrator().rollout(xy[:1], plan.actions[None])[0]
    np.testing.assert_allclose(replay, plan.states, atol=1e-9)
    assert plan.path_length_mm == pytest.approx(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    assert len(plan.actions) == plan.segment_durations.sum()


@pytest.mark.parametrize("bad_sign", [1.0, -1.0])
def test_critic_cost_routes_through_the_low_error_half(bad_sign):
    """With the critic's error high above (or below) the obstacle, the plan goes round the other side."""
    plan = solve(make_cost("moving_average", HalfPlaneCritic(bad_sign)), 2000, seed=1)
    assert plan.solved
    y = plan.states[:, 1]
    assert (bad_sign * y <= 1e-9).mean() > 0.97, y
    assert plan.cost == pytest.approx(1.0, abs=0.3)  # the moving average of edges in the good half


def test_cumulative_moving_average_of_edge_costs():
    """The plan's edge costs and its cost, recomputed from its states alone: each segment's edge cost is the
    critic's answer at the segment's start state (5 above the x axis, 1 below), and eq. 2 unrolled over the
    path is the arithmetic mean of eq. 1's edge costs (computed here as a plain mean, not by eq. 2's recursion)."""
    plan = solve(make_cost("moving_average", HalfPlaneCritic(1.0)), 800, seed=2)
    assert plan.solved
    starts = np.r_[0, np.cumsum(plan.segment_durations)[:-1]]
    expected = np.where(plan.states[starts, 1] > 0, 5.0, 1.0)
    np.testing.assert_array_equal(plan.segment_costs, expected)
    assert plan.cost == pytest.approx(float(np.mean(expected)))
    # Each control step carries the edge cost of the segment it belongs to.
    per_step = plan.step_edge_costs()
    owner = np.searchsorted(np.cumsum(plan.segment_durations), np.arange(len(plan.actions)), side="right")
    np.testing.assert_array_equal(per_step, expected[owner])


def test_same_seed_same_plan_and_batching_changes_nothing():
    a = solve(make_cost("path_length"), 600, seed=7)
    b = solve(make_cost("path_length"), 600, seed=7)
    c = solve(make_cost("path_length"), 600, seed=7, batch=False)
    d = solve(make_cost("path_length"), 600, seed=8)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.actions, c.actions)
    assert a.stats.model_calls < c.stats.model_calls  # one call per step for all candidates at once
    assert not np.array_equal(a.states, d.states)


def test_unreachable_goal_ends_without_a_solution():
    wall = Polygon([(-1.0, -25.0), (1.0, -25.0), (1.0, 25.0), (-1.0, 25.0)])
    plan = solve(make_cost("path_length"), 400, prob=problem(obstacles=[wall]))
    assert plan.status == "no_solution" and not plan.solved
    assert np.isnan(plan.cost) and len(plan.actions) == 0
    assert plan.stats.iterations == 400 and plan.stats.nodes > 50 and plan.stats.solutions == 0
    assert np.isnan(plan.stats.time_to_first_s)


def test_goal_in_an_obstacle_or_outside_the_workspace_is_rejected():
    with pytest.raises(ProblemError, match="inside an obstacle"):
        problem(goal=(0.5, 0.0))
    with pytest.raises(ProblemError, match="outside the workspace"):
        problem(goal=(40.0, 0.0))
    with pytest.raises(ValidationError, match="inside obstacles\\[0\\]"):
        GoalSpec(center=(0.0, 0.0), obstacles=[{"circle": {"center": (0.0, 0.0), "radius": 2.0}}])
    with pytest.raises(ValidationError, match="exactly one of"):
        GoalSpec(center=(5.0, 5.0), obstacles=[{}])


def test_horseshoe_geometry():
    shoe = horseshoe((0.0, 0.0), 3.0, 5.0, opening_deg=90.0, direction_deg=90.0)
    assert shoe.signed_distance((0.0, 0.0)) > 0  # the goal inside the shoe is free
    assert shoe.signed_distance((0.0, -4.0)) < 0  # the closed side is solid
    assert shoe.signed_distance((0.0, 4.0)) > 0  # the opening faces +y
    corner = 5 * np.array([np.sin(np.pi / 4), np.cos(np.pi / 4)])  # the mouth's outer corner, nearest (0, 10)
    assert shoe.signed_distance((0.0, 10.0)) == pytest.approx(np.hypot(corner[0], 10 - corner[1]), rel=0.02)
    disc = Circle((1.0, 1.0), 2.0)
    assert disc.signed_distance([(1.0, 1.0), (4.0, 1.0)]) == pytest.approx([-2.0, 1.0])


def test_workspace_from_positions():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 10, size=(5000, 2))
    ws = Workspace.from_positions(np.concatenate([xy, [[50.0, 50.0]]]), cell_mm=1.0, min_visits=5)
    assert ws.contains([(5.0, 5.0), (0.5, 9.5)]).all()
    assert not ws.contains([(50.0, 50.0), (-3.0, 5.0), (20.0, 5.0)]).any()  # one lone visit is not enough
    samples = ws.sample(rng, 200)
    assert ws.contains(samples).all()


class LengthCritic:
    """Predicts exactly the single integrator's path length over the edge: n steps of |u| * SPEED."""

    with_history = False

    def predict(self, queries):
        q = np.asarray(queries)
        return SPEED * q[:, -1] * np.linalg.norm(q[:, -3:-1], axis=1)  # (x, u, n): n last, u before it


class ConstantCritic:
    with_history = False

    def __init__(self, value: float):
        self.value = value

    def predict(self, queries):
        return np.full(len(queries), self.value)


def test_the_accumulated_critic_cost_is_monotone_and_reaches_the_known_optimum():
    """Summing a critic that predicts each edge's length is path length by another route: monotone, so branch
    and bound retires nodes, and the plans approach the closed-form optimum without beating it."""
    cost = make_cost("accumulated", LengthCritic())
    assert cost.monotone
    plans = [solve(cost, 3000, seed=s) for s in range(3)]
    costs = np.array([p.cost for p in plans])
    assert all(p.solved for p in plans) and costs.min() >= OPTIMUM - 0.05, (costs, OPTIMUM)
    assert costs.mean() < 1.12 * OPTIMUM, (costs, OPTIMUM)
    for p in plans:  # the cost is the plan's length, recomputed from its states
        assert p.cost == pytest.approx(p.path_length_mm, rel=1e-9)


def test_duration_weighted_and_length_penalized_averages_match_their_definitions():
    critic = HalfPlaneCritic(1.0)
    weighted = solve(make_cost("duration_weighted", critic), 800, seed=2)
    starts = np.r_[0, np.cumsum(weighted.segment_durations)[:-1]]
    edges = np.where(weighted.states[starts, 1] > 0, 5.0, 1.0)
    assert weighted.cost == pytest.approx(np.average(edges, weights=weighted.segment_durations))
    cfg = {"name": "average_plus_length", "weight_per_mm": 0.05}
    penalized = solve(make_cost(cfg, critic), 800, seed=2)
    starts = np.r_[0, np.cumsum(penalized.segment_durations)[:-1]]
    edges = np.where(penalized.states[starts, 1] > 0, 5.0, 1.0)
    assert penalized.cost == pytest.approx(edges.mean() + 0.05 * penalized.path_length_mm)


def test_the_risk_aware_cost_keeps_the_critics_margin_from_obstacles():
    """Obstacles inflated by kappa x the predicted error (here a constant 1 mm): every planned position keeps
    the clearance plus 2 mm, and the path is no shorter than the optimum around the inflated disc."""
    cost = make_cost({"name": "risk_aware_length", "kappa": 2.0}, ConstantCritic(1.0))
    plan = solve(cost, 3000, seed=3)
    assert plan.solved and plan.stats.critic_calls > 0
    margin = CLEARANCE + 2.0
    assert obstacle_clearance([OBSTACLE], plan.states[:, :2]).min() >= margin - 1e-9
    inflated = shortest_around_disc(START, GOAL, OBSTACLE.center, OBSTACLE.radius + margin) - GOAL_R
    assert plan.cost >= inflated - 0.05 and plan.cost == pytest.approx(plan.path_length_mm)
