"""Many searches in lockstep (planning/lockstep.py): each plan is exactly the lone search's, on real float32 networks
and a local GP history critic (no physics: the networks are built by hand to move like an integrator)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bench_critic.critics.gp_model import GPCritic, GPHyper
from bench_critic.critics.local_gp import LocalGP
from bench_critic.models.classifier import FailureClassifier
from bench_critic.models.config import ClassifierConfig, TransitionConfig
from bench_critic.models.nets import mlp
from bench_critic.models.transition import TransitionModel
from bench_critic.planning.geometry import Circle
from bench_critic.planning.interfaces import make_cost
from bench_critic.planning.lockstep import (
    MIN_ROWS,
    NETWORKS_MERGE,
    SIMD_ROWS,
    LockstepStats,
    answer_calls,
    plan_lockstep,
)
from bench_critic.planning.planner import Planner, TreePlannerConfig
from bench_critic.planning.problem import Problem, Workspace
from bench_critic.planning.tree_batch import PROB, Call

N_H = 8  # history actions: 4 + 2 + 1 + 16 = 23-D H-CRITIC queries, so the GP's neighbours are brute-force searched

pytestmark = pytest.mark.usefixtures("one_torch_thread")
avx512_only = pytest.mark.skipif(not NETWORKS_MERGE, reason="MKL's AVX2 sgemm is not row-independent: lockstep makes "
                                                           "network calls per search there")


def integrator_net(seed: int) -> torch.nn.Sequential:
    """A 6-128-128-4 MLP whose change of state is about (u, u / 2) plus a small nonlinear wobble of the state."""
    g = torch.Generator().manual_seed(seed)
    net = mlp(6, 4, 128, 2, 0.0)
    first, second, last = (m for m in net if isinstance(m, torch.nn.Linear))
    with torch.no_grad():
        first.weight.copy_(torch.randn(128, 6, generator=g) * 0.05)
        first.bias.copy_(torch.randn(128, generator=g) * 0.1)
        second.weight.copy_(torch.randn(128, 128, generator=g) * 0.05)
        second.bias.copy_(torch.randn(128, generator=g) * 0.1)
        last.weight.copy_(torch.randn(4, 128, generator=g) * 0.02)
        last.bias.zero_()
        for unit, (col, sign) in enumerate([(4, 1.0), (4, -1.0), (5, 1.0), (5, -1.0)]):  # relu(+u), relu(-u)
            first.weight[unit].zero_()
            first.weight[unit, col] = sign
            first.bias[unit] = 0.0
            second.weight[unit].zero_()
            second.weight[unit, unit] = 1.0
            second.bias[unit] = 0.0
        for out, (plus, minus, gain) in enumerate([(0, 1, 1.0), (2, 3, 1.0), (0, 1, 0.5), (2, 3, 0.5)]):
            last.weight[out, plus] += gain
            last.weight[out, minus] -= gain
    return net


def failure_net(seed: int) -> torch.nn.Sequential:
    """A 6-64-64-1 logit: failures likelier at large loads and fast actions, rare elsewhere."""
    g = torch.Generator().manual_seed(seed)
    net = mlp(6, 1, 64, 2, 0.0)
    with torch.no_grad():
        for m in net:
            if isinstance(m, torch.nn.Linear):
                m.weight.copy_(torch.randn(m.weight.shape, generator=g) * 0.3)
                m.bias.copy_(torch.randn(m.bias.shape, generator=g) * 0.1)
        net[-1].bias.fill_(-3.0)
    return net


@pytest.fixture(scope="module")
def parts():
    model = TransitionModel([integrator_net(0)], TransitionConfig())
    classifier = FailureClassifier(failure_net(1), ClassifierConfig(), state_dim=4)
    rng = np.random.default_rng(2)
    n = 3000
    state = np.column_stack([rng.uniform(-30, 30, n), rng.uniform(-20, 20, n), rng.uniform(-5, 5, (n, 2))])
    action, steps = rng.uniform(-1, 1, (n, 2)), rng.integers(1, 11, n)
    history = rng.uniform(-1, 1, (n, N_H, 2))
    x = np.column_stack([state, action, steps, history.reshape(n, -1)])
    e = 0.2 + np.linalg.norm(action - history.mean(axis=1), axis=1) + 0.05 * steps + 0.3 * (state[:, 1] > 0)
    from bench_critic.standardize import Standardizer

    gp = LocalGP(x, e, 10, GPHyper(np.full(x.shape[1], 2.0), 0.5, 0.01, float(np.quantile(e, 0.9))),
                 Standardizer.fit(x))
    assert gp.neighbour_index == "brute"
    problem = Problem(start=np.array([-20.0, 0.0, 0.0, 0.0]), goal_center=np.array([20.0, 0.0]), goal_radius=1.0,
                      obstacles=[Circle((0.0, 0.0), 8.0)], workspace=Workspace.box((-30, -20), (30, 20)),
                      clearance_mm=0.5, failure_threshold=0.3,
                      load_range=(np.array([-5.0, -5.0]), np.array([5.0, 5.0])))
    return model, classifier, GPCritic(gp, with_history=True), problem


COSTS = {"STANDARD": lambda critic: make_cost("path_length"),
         "H-CRITIC": lambda critic: make_cost("moving_average", critic, n_history=N_H),
         "risk-aware": lambda critic: make_cost({"name": "risk_aware_length", "kappa": 1.0}, critic, n_history=N_H)}


def planner(parts, cost: str, **cfg) -> Planner:
    model, classifier, critic, problem = parts
    config = TreePlannerConfig(iterations=cfg.pop("iterations", 400), **cfg)
    return Planner(problem, model, COSTS[cost](critic), config, classifier)


def same_plan(a, b) -> bool:
    return (a.status == b.status and np.array_equal(a.actions, b.actions)
            and np.array_equal(a.segment_durations, b.segment_durations)
            and np.array_equal(a.segment_costs, b.segment_costs) and a.stats.nodes == b.stats.nodes
            and (a.cost == b.cost or (np.isnan(a.cost) and np.isnan(b.cost)))
            and np.array_equal(a.tree.cost, b.tree.cost) and a.stats.model_transitions == b.stats.model_transitions)


@avx512_only
def test_the_model_answers_each_row_of_a_batch_as_it_answers_it_alone(parts):
    """The premise of exact lockstep: MKL's sgemm gives a row the same bits whatever the other rows (from MIN_ROWS
    rows on), so a merged rollout answers each search as its own call would."""
    model, _, _, _ = parts
    rng = np.random.default_rng(3)
    states = np.column_stack([rng.uniform(-30, 30, (600, 2)), rng.uniform(-5, 5, (600, 2))])
    held = np.repeat(rng.uniform(-1, 1, (600, 2))[:, None], 7, axis=1)
    whole = model.rollout(states, held)
    for rows in (MIN_ROWS, 13, 40, 96):
        for start in range(0, 600 - rows, 97):
            part = slice(start, start + rows)
            assert np.array_equal(model.rollout(states[part], held[part, :5]), whole[part, :6])


@avx512_only
def test_merged_classifier_calls_answer_each_search_as_its_own_call(parts):
    """The sigmoid's SIMD blocks and scalar tail round differently: the merged call keeps each call's split."""
    _, classifier, _, _ = parts
    rng = np.random.default_rng(5)
    sizes = [8, 13, 31, 32, 40, 96, 131, 8, 64, 70, *rng.integers(8, 400, 30)]
    calls = [Call(PROB, classifier, (np.column_stack([rng.uniform(-30, 30, (n, 2)), rng.uniform(-5, 5, (n, 2))]),
                                     rng.uniform(-1, 1, (n, 2)))) for n in sizes]
    stats = LockstepStats()
    merged = answer_calls(calls, stats)
    assert all(np.array_equal(m, c.run()) for m, c in zip(merged, calls, strict=True))
    assert stats.merged_calls == {"prob": 1} and stats.solo_calls["prob"] == sum(n % SIMD_ROWS > 0 for n in sizes)


def test_the_local_gp_answers_each_query_of_a_batch_as_it_answers_it_alone(parts):
    _, _, critic, _ = parts
    rng = np.random.default_rng(4)
    q = np.column_stack([rng.uniform(-30, 30, (300, 2)), rng.uniform(-5, 5, (300, 2)), rng.uniform(-1, 1, (300, 2)),
                         rng.integers(1, 11, 300), rng.uniform(-1, 1, (300, 2 * N_H))])
    whole = critic.predict(q)
    for rows in (1, 3, 8, 33):
        parts_ = np.concatenate([critic.predict(q[i:i + rows]) for i in range(0, len(q), rows)])
        assert np.array_equal(parts_, whole)


@pytest.mark.parametrize("b", [1, 8])
@pytest.mark.parametrize("cost", list(COSTS))
def test_lockstep_plans_are_exactly_the_lone_plans(parts, cost, b):
    p = planner(parts, cost, nodes_per_iteration=b, iterations=300 if b == 1 else 600)
    seeds = [0, 1, 2, 3, 4, 5]
    stats = LockstepStats()
    together = plan_lockstep(p, seeds, stats=stats)
    alone = [p.solve(s) for s in seeds]
    assert [same_plan(t, a) for t, a in zip(together, alone, strict=True)] == [True] * len(seeds)
    assert sum(a.solved for a in alone) >= 1  # the problem is solvable at this budget: the plans are not all empty
    # One rollout per merged round in place of one per search (where networks merge), the critic's calls merged.
    if NETWORKS_MERGE:
        assert stats.merged_calls["rollout"] < sum(a.stats.model_calls for a in alone) / 4
    else:
        assert "rollout" not in stats.merged_calls and "prob" not in stats.merged_calls
    if cost == "H-CRITIC":
        assert stats.merged_calls["edge"] < sum(a.stats.critic_calls for a in alone) / 4
        assert "edge" not in stats.solo_calls


def test_variants_sharing_a_model_share_its_calls_and_keep_their_own_plans(parts):
    planners = [planner(parts, "STANDARD"), planner(parts, "H-CRITIC"),
                planner(parts, "STANDARD", nodes_per_iteration=4)]
    seeds = [7, 7, 8]
    stats = LockstepStats()
    together = plan_lockstep(planners, seeds, iterations=200, stats=stats)
    assert all(same_plan(t, p.solve(s, 200)) for t, p, s in zip(together, planners, seeds, strict=True))
    assert stats.searches == 3 and stats.merged_calls.get("rollout", 0) >= NETWORKS_MERGE


def test_small_network_calls_run_alone_and_other_critics_per_search(parts):
    """One candidate per node (a 1-row model call: MKL's matrix-vector path) and a critic not known to answer rows
    on their own: still exactly the lone plans, those calls made per search."""

    class OffsetCritic:  # a critic lockstep knows nothing about
        with_history = True

        def __init__(self, gp_critic):
            self.inner = gp_critic

        def predict(self, queries):
            return self.inner.predict(queries) + 0.1

    model, classifier, critic, problem = parts
    cost = make_cost("moving_average", OffsetCritic(critic), n_history=N_H)
    p = Planner(problem, model, cost, TreePlannerConfig(iterations=150, candidates=1, greedy=False), classifier)
    stats = LockstepStats()
    together = plan_lockstep(p, [0, 1, 2], stats=stats)
    assert all(same_plan(t, p.solve(s)) for t, s in zip(together, [0, 1, 2], strict=True))
    assert "rollout" not in stats.merged_calls and "edge" not in stats.merged_calls
    assert stats.solo_calls["rollout"] > 0 and stats.solo_calls["edge"] > 0


def test_a_model_whose_rows_depend_on_the_batch_is_refused_and_the_plans_stay_the_lone_ones(parts):
    """Another machine's kernels may round a row by what else is in its call: lockstep's check of its first merged
    calls finds it and answers that model per search from then on, so the plans are still exactly the lone ones."""

    class BatchDependent:  # the real model, its rows nudged by the batch size (as a blocked kernel might round them)
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def rollout(self, starts, actions):
            out = self.inner.rollout(starts, actions)
            out[:, 1:, :2] += 1e-9 * (len(starts) % 7)
            return out

    model, classifier, _, problem = parts
    cost = make_cost("path_length")
    p = Planner(problem, BatchDependent(model), cost, TreePlannerConfig(iterations=200), classifier)
    stats = LockstepStats()
    together = plan_lockstep(p, [0, 1, 2, 3], stats=stats)
    assert all(same_plan(t, p.solve(s)) for t, s in zip(together, [0, 1, 2, 3], strict=True))
    if NETWORKS_MERGE:  # merging was tried, found wrong and given up
        assert any(kind == "rollout" for kind, _ in stats.refused) and stats.checks > 0
        assert stats.solo_calls["rollout"] > stats.merged_calls["rollout"]


def test_one_planner_per_seed_is_required(parts):
    with pytest.raises(ValueError, match="one planner per seed"):
        plan_lockstep([planner(parts, "STANDARD")] * 2, [0, 1, 2])
    assert plan_lockstep(planner(parts, "STANDARD"), []) == []
