"""The tree planner on a system with a known optimum: a single integrator around one disc obstacle."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from pydantic import ValidationError

from bench_critic.planning.config import GoalSpec
from bench_critic.planning.geometry import Circle, Polygon, horseshoe, obstacle_clearance
from bench_critic.planning.interfaces import make_cost
from bench_critic.planning.planner import Planner, TreePlannerConfig
from bench_critic.planning.problem import Problem, ProblemError, Workspace
from bench_critic.planning.tree_batch import ClearanceScreen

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


def test_the_plan_carries_the_tree_it_was_found_in():
    """The tree the recording draws: rooted at the start, parents before children, one node per expansion at
    most, and the plan's segment ends are a chain of its nodes whose costs end at the plan's cost."""
    prob = problem()
    plan = solve(make_cost("path_length"), 800, seed=2)
    tree = plan.tree
    assert plan.solved and tree is not None and len(tree.xy) == plan.stats.nodes <= 801
    assert tree.parent[0] == -1 and np.array_equal(tree.xy[0], prob.start[:2])
    assert (tree.parent[1:] >= 0).all() and (tree.parent[1:] < np.arange(1, len(tree.parent))).all()
    ends = np.cumsum(plan.segment_durations)
    chain = [int(np.flatnonzero(np.all(np.isclose(tree.xy, plan.states[t, :2]), axis=1))[0]) for t in ends]
    assert [int(tree.parent[c]) for c in chain[1:]] == chain[:-1] and tree.parent[chain[0]] == 0
    assert tree.cost[chain[-1]] == pytest.approx(plan.cost)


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


def test_the_authors_length_plus_critic_cost_matches_its_definition_and_avoids_the_bad_half():
    """Path length + multiplier x the sum of the critic's edge errors, recomputed from the plan's states; with the
    error high above the obstacle (5 mm per edge against 1) the plan goes round below it; monotone."""
    cost = make_cost({"name": "length_plus_critic", "multiplier": 2.0}, HalfPlaneCritic(1.0))
    assert cost.monotone and cost.multiplier == 2.0
    plan = solve(cost, 2000, seed=1)
    assert plan.solved
    starts = np.r_[0, np.cumsum(plan.segment_durations)[:-1]]
    edges = np.where(plan.states[starts, 1] > 0, 5.0, 1.0)
    assert plan.cost == pytest.approx(plan.path_length_mm + 2.0 * edges.sum())
    assert (plan.states[:, 1] <= 1e-9).mean() > 0.97
    assert plan.path_length_mm >= OPTIMUM - 0.05  # no shorter than the shortest way round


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


# ---------------------------------------------------------------------------------------------- batched expansion


class HistoryCritic:
    """Predicts more error for an action that turns away from the branch's past actions (it takes history), and a
    little more above the x axis."""

    with_history = True

    def predict(self, queries):
        q = np.asarray(queries)
        u, past = q[:, 2:4], q[:, 5:].reshape(len(q), -1, 2)
        return 1.0 + np.linalg.norm(u - past.mean(axis=1), axis=1) + 0.1 * (q[:, 1] > 0)


class LoadIntegrator:
    """(x, y, l1, l2): the position as the single integrator's, the loads following the actions at half speed."""

    def rollout(self, start_states, actions):
        a = np.asarray(actions)
        steps = np.cumsum(np.concatenate([a, 0.5 * a], axis=2), axis=1)
        s0 = np.asarray(start_states, float)[:, None, :]
        return np.concatenate([s0, s0 + steps], axis=1)


class UpperHalfFails:
    """A failure classifier: transitions starting above y = 2 fail."""

    def prob(self, states, actions):
        return np.where(np.asarray(states)[:, 1] > 2.0, 0.9, 0.1)


def load_problem() -> Problem:
    return Problem(start=np.array([*START, 0.0, 0.0]), goal_center=np.array(GOAL), goal_radius=GOAL_R,
                   obstacles=[OBSTACLE], workspace=Workspace.box((-30, -20), (30, 20)), clearance_mm=CLEARANCE,
                   load_range=(np.array([-5.0, -5.0]), np.array([5.0, 5.0])))


# (cost, iterations, seed, states with loads, one candidate per model call)
REFERENCE_CASES = {
    "path_length": (lambda: make_cost("path_length"), 1500, 0, False, False),
    "moving_average": (lambda: make_cost("moving_average", HalfPlaneCritic(1.0)), 800, 1, False, False),
    "history": (lambda: make_cost("duration_weighted", HistoryCritic(), n_history=3), 800, 2, False, False),
    "risk_aware": (lambda: make_cost({"name": "risk_aware_length", "kappa": 2.0}, ConstantCritic(1.0)), 1000, 3,
                   False, False),
    "loads": (lambda: make_cost("accumulated", LengthCritic()), 1000, 4, True, False),
    "one_at_a_time": (lambda: make_cost("path_length"), 600, 5, False, True),
}
# What the planner gave before batched expansion existed (computed with the unbatched planner's code, one node
# per iteration): sha256 of the plan's actions (first 16 hex digits), its segment durations, cost, tree size and
# solutions.
REFERENCE_PLANS = {
    "path_length": ("59fb3ba62722d118", [2, 5, 7, 3, 5, 10, 2, 2, 4, 3, 9, 3, 5, 4, 1, 2], 48.498512490011684, 735,
                    13),
    "moving_average": ("4e47f748cbc4a5e1", [8, 10, 4, 10, 8, 6, 7, 5, 9, 4, 6], 1.0, 52, 4),
    "history": ("603f6dd3d76db95f", [6, 8, 5, 3, 8, 8, 10, 10, 8, 1, 6, 5, 2], 1.37428983872725, 196, 14),
    "risk_aware": ("ffd11dfd1f998dc5", [10, 1, 1, 7, 5, 8, 8, 7, 1, 6, 3, 2, 1], 48.63935444919248, 450, 14),
    "loads": ("c121ae578c3a80e0", [6, 2, 4, 10, 1, 3, 9, 10, 8, 5, 2], 48.88652903086808, 805, 7),
    "one_at_a_time": ("72d6a79904659014", [4, 1, 9, 8, 3, 10, 7, 2, 2, 4, 9, 6, 4], 48.41395916621486, 346, 15),
}


def reference_run(name, **cfg):
    make, iterations, seed, loads, one_at_a_time = REFERENCE_CASES[name]
    prob, dynamics = (load_problem(), LoadIntegrator()) if loads else (problem(), SingleIntegrator())
    config = TreePlannerConfig(iterations=iterations, batch=not one_at_a_time, **cfg)
    return Planner(prob, dynamics, make(), config).solve(seed)


@pytest.mark.parametrize("name", list(REFERENCE_CASES))
def test_one_node_per_iteration_gives_exactly_the_plans_of_the_unbatched_planner(name):
    """nodes_per_iteration = 1 (the default) draws and plans as the planner did before batching: committed
    results depend on it. The references cover every path a draw or a cost takes (critic history, obstacle
    inflation, sampled loads, one model call per candidate)."""
    for plan in (reference_run(name), reference_run(name, nodes_per_iteration=1)):
        digest = hashlib.sha256(np.ascontiguousarray(plan.actions).tobytes()).hexdigest()[:16]
        actions, durations, cost, nodes, solutions = REFERENCE_PLANS[name]
        assert (digest, plan.segment_durations.tolist()) == (actions, durations)
        assert plan.cost == pytest.approx(cost, rel=1e-12, abs=0)
        assert (plan.stats.nodes, plan.stats.solutions) == (nodes, solutions)
        assert plan.stats.rounds == plan.stats.iterations == REFERENCE_CASES[name][1]


def test_batched_expansion_approaches_the_known_optimum_as_one_node_does():
    """B = 8 nodes per round, at the same budget of node expansions: as good as one node per iteration (within a
    few percent), never below the optimum, and anytime (a larger budget keeps the smaller one's bound)."""
    budgets = (1600, 4000)  # whole rounds of 8: the larger budget's first rounds are the smaller one's
    one, batched = ([[solve(make_cost("path_length"), n, seed=s, nodes_per_iteration=b).cost for n in budgets]
                     for s in range(3)] for b in (1, 8))
    one, batched = np.array(one), np.array(batched)
    assert np.isfinite(batched).all() and batched.min() >= OPTIMUM - 0.05, (batched, OPTIMUM)
    np.testing.assert_array_less(batched.mean(axis=0), 1.03 * one.mean(axis=0))
    assert batched.mean(axis=0)[1] < 1.08 * OPTIMUM
    assert (np.diff(batched, axis=1) <= 1e-9).all(), batched


def test_batched_expansion_counts_node_expansions_and_batches_its_calls():
    plan = solve(make_cost("accumulated", LengthCritic()), 1000, seed=3, nodes_per_iteration=8)
    one = solve(make_cost("accumulated", LengthCritic()), 1000, seed=3)
    s = plan.stats
    assert plan.solved and s.iterations == 1000 and s.rounds == 125 and 500 < s.nodes <= 1001
    # One critic call per round for all its new edges, one model call per step of all its candidates.
    assert s.critic_calls <= s.rounds < s.critic_queries
    assert s.model_calls <= s.rounds * 10 and s.model_calls < one.stats.model_calls / 3
    assert s.iteration_to_first <= s.best_cost_trace[-1][0] <= s.iterations
    partial = solve(make_cost("path_length"), 1003, seed=3, nodes_per_iteration=8).stats
    assert (partial.iterations, partial.rounds) == (1003, 126)  # a last, partial round of 3


def test_batched_plans_reach_the_goal_clear_of_obstacles_and_failures():
    prob, clf = problem(), UpperHalfFails()
    planner = Planner(prob, SingleIntegrator(), make_cost("path_length"),
                      TreePlannerConfig(iterations=2000, nodes_per_iteration=8), classifier=clf)
    plan = planner.solve(4)
    assert plan.solved
    xy = plan.states[:, :2]
    assert (obstacle_clearance(prob.obstacles, xy) >= CLEARANCE).all()
    assert prob.in_goal(xy[-1]) and not prob.in_goal(xy[:-1]).any()
    assert (clf.prob(plan.states[:-1], plan.actions) < prob.failure_threshold).all()  # so it goes below the disc
    assert 0 < plan.stats.classifier_calls <= plan.stats.rounds
    replay = SingleIntegrator().rollout(xy[:1], plan.actions[None])[0]
    np.testing.assert_allclose(replay, plan.states, atol=1e-9)
    assert plan.path_length_mm == pytest.approx(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    assert plan.cost == pytest.approx(plan.path_length_mm)


@pytest.mark.parametrize("bad_sign", [1.0, -1.0])
def test_batched_critic_cost_routes_through_the_low_error_half(bad_sign):
    plan = solve(make_cost("moving_average", HalfPlaneCritic(bad_sign)), 2000, seed=1, nodes_per_iteration=8)
    assert plan.solved
    assert (bad_sign * plan.states[:, 1] <= 1e-9).mean() > 0.97
    assert plan.cost == pytest.approx(1.0, abs=0.3)


def test_batched_expansion_queries_the_critic_with_each_nodes_own_history():
    """Every edge's cost is the critic's answer at its start with the n_h actions the branch took before it: the
    histories of all the round's selected nodes are gathered, each for its own edge."""
    n_h, critic = 3, HistoryCritic()
    plan = solve(make_cost("duration_weighted", critic, n_history=n_h), 1200, seed=2, nodes_per_iteration=8)
    assert plan.solved and len(plan.segment_durations) > 3
    starts = np.r_[0, np.cumsum(plan.segment_durations)[:-1]]
    padded = np.concatenate([np.zeros((n_h, 2)), plan.actions])  # the root's history is zeros
    histories = np.stack([padded[t:t + n_h] for t in starts])
    queries = np.concatenate([plan.states[starts], plan.segment_actions, plan.segment_durations[:, None],
                              histories.reshape(len(starts), -1)], axis=1)
    np.testing.assert_allclose(plan.segment_costs, critic.predict(queries), rtol=1e-12)
    assert plan.cost == pytest.approx(np.average(plan.segment_costs, weights=plan.segment_durations))


def test_batched_risk_aware_cost_keeps_the_critics_margin():
    cost = make_cost({"name": "risk_aware_length", "kappa": 2.0}, ConstantCritic(1.0))
    plan = solve(cost, 3000, seed=3, nodes_per_iteration=8)
    assert plan.solved and 0 < plan.stats.critic_calls <= plan.stats.rounds  # one inflation call per round
    margin = CLEARANCE + 2.0
    assert obstacle_clearance([OBSTACLE], plan.states[:, :2]).min() >= margin - 1e-9
    inflated = shortest_around_disc(START, GOAL, OBSTACLE.center, OBSTACLE.radius + margin) - GOAL_R
    assert plan.cost >= inflated - 0.05 and plan.cost == pytest.approx(plan.path_length_mm)


@pytest.mark.parametrize("b", [8, 32])
def test_batched_expansion_is_deterministic_under_a_seed(b):
    planner = Planner(load_problem(), LoadIntegrator(), make_cost("accumulated", LengthCritic()),
                      TreePlannerConfig(iterations=1200, nodes_per_iteration=b))
    a, again, other = planner.solve(7), planner.solve(7), planner.solve(8)
    assert a.solved
    np.testing.assert_array_equal(a.actions, again.actions)
    np.testing.assert_array_equal(a.states, again.states)
    assert a.cost == again.cost and a.stats.nodes == again.stats.nodes
    assert not np.array_equal(a.states, other.states)


def test_the_screened_clearance_answers_as_the_exact_one():
    """The planner's validity test skips the exact distance where a bounding circle proves the clearance; it
    must answer exactly as the problem's own test, at any threshold (the risk-aware cost's are per point)."""
    shoe = horseshoe((5.0, 2.0), 3.0, 5.0, opening_deg=100.0, direction_deg=100.0)
    obstacles = [shoe, Circle((-10.0, -5.0), 4.0)]
    prob = Problem(start=np.array([-25.0, 15.0]), goal_center=np.array([5.0, 2.0]), goal_radius=1.0,
                   obstacles=obstacles, workspace=Workspace.box((-30, -20), (30, 20)), clearance_mm=1.5)
    rng = np.random.default_rng(0)
    xy = np.concatenate([rng.uniform((-32, -22), (32, 22), size=(20000, 2)),
                         shoe.vertices + rng.normal(0, 1.5, size=shoe.vertices.shape)])
    planner = Planner(prob, SingleIntegrator(), make_cost("path_length"), TreePlannerConfig())
    np.testing.assert_array_equal(planner._valid_positions(xy), prob.valid_positions(xy))
    screen = ClearanceScreen(obstacles)
    for threshold in (0.0, 1.5, rng.uniform(0, 8, size=len(xy))):
        np.testing.assert_array_equal(screen.at_least(xy, threshold), obstacle_clearance(obstacles, xy) >= threshold)
    assert ClearanceScreen([]).at_least(xy[:3], 1.0).all()


def test_nodes_per_iteration_is_validated_and_left_out_of_the_settings_at_one():
    with pytest.raises(ValidationError):
        TreePlannerConfig(nodes_per_iteration=0)
    # At 1 (the planner as before batching) it is not written out, so every existing scenario keeps its hash.
    assert "nodes_per_iteration" not in TreePlannerConfig().model_dump()
    dumped = TreePlannerConfig(nodes_per_iteration=8).model_dump()
    assert dumped["nodes_per_iteration"] == 8 and TreePlannerConfig.model_validate(dumped).nodes_per_iteration == 8


def test_a_replan_from_inside_the_clearance_band_leaves_it_and_never_nears_the_obstacle():
    """A hand that drifted into an obstacle's clearance band (a replan's start, Problem.from_state): edges from nodes
    inside the band need only their node's clearance, so the tree gets out and never comes nearer than the start;
    without that rule every edge from the start is invalid (one step moves at most 1.4 mm, the band is 3 mm)."""
    from dataclasses import replace

    band = replace(problem(), clearance_mm=3.0)
    start_gap = 0.2
    posed = band.from_state(np.array([-(OBSTACLE.radius + start_gap), 0.0]))
    planner = Planner(posed, SingleIntegrator(), make_cost("path_length"), TreePlannerConfig(iterations=1500))
    plan = planner.solve(0)
    assert plan.solved
    gaps = obstacle_clearance([OBSTACLE], plan.states[:, :2])
    assert gaps.min() >= start_gap - 1e-9 and gaps[-1] >= 3.0
    starts = np.concatenate([[0], np.cumsum(plan.segment_durations)[:-1]])
    outside = np.flatnonzero(gaps[starts] >= 3.0)  # segments that start outside the band keep the band's clearance
    assert len(outside) and (gaps[starts[outside[0]]:] >= 3.0 - 1e-9).all()
    planner._band_start = False  # the strict rule: nothing leaves the start
    assert not planner.solve(0).solved
    strict = Planner(band, SingleIntegrator(), make_cost("path_length"), TreePlannerConfig(iterations=300))
    assert not strict._band_start  # a strict problem's planner is unchanged
