"""Speed of the planner (``tox -e bench``) on the horseshoe problem of the quick profile.

Per cost (STANDARD, H-CRITIC) and mode: one node per iteration with all candidates of a node in one batched
model call ("batched", the default) or one call per candidate ("one-at-a-time"), and batched expansion of
B = 8 and 32 nodes per round ("B8", "B32": one model rollout, one classifier call and one critic call for
all the round's candidates and edges). Each row: nodes added per second and the time to the first solution,
over the same budget of node expansions from the same seeds, one torch thread, and its ratios to the
one-node row of its cost. The figures go to the README and the issue note.

The budget is 3,000 expansions: a round of batched expansion adds at most one level to the tree, and the
horseshoe's plans are some 40 edges long, so B = 32 needs about 1,500 expansions before it can reach the goal.
"""

import time

import numpy as np
import pytest

from bench_critic.experiments.planning import built_critic, planning_setup
from bench_critic.planning.interfaces import make_cost, make_planner

ITERATIONS = 3000
SEEDS = 3
# mode -> (propagate a node's candidates in one model call, nodes expanded per round)
MODES = {"batched": (True, 1), "one-at-a-time": (False, 1), "B8": (True, 8), "B32": (True, 32)}

pytestmark = [pytest.mark.benchmark, pytest.mark.usefixtures("one_torch_thread")]
_RESULTS: dict = {}


@pytest.fixture(scope="module")
def setup(quick_scenario, quick_cache, quick_data):
    return planning_setup(quick_scenario, quick_cache)


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("variant", ["STANDARD", "H-CRITIC"])
def test_planner_nodes_per_second(benchmark, setup, quick_scenario, quick_cache, variant, mode):
    sc = quick_scenario
    spec = next(v for v in sc.planning.variants if v.name == variant)
    critic = None if spec.critic is None else built_critic(setup, sc, quick_cache, spec.critic)
    cost = make_cost(spec.cost, critic, sc.critics.n_history)
    batch, per_round = MODES[mode]
    config = sc.planning.planner.model_copy(update={"iterations": ITERATIONS, "batch": batch,
                                                    "nodes_per_iteration": per_round})
    planner = make_planner(config, setup.problems[0], setup.critics.model, cost, setup.classifier)
    plans = []

    def solve_all():
        plans.clear()
        for s in range(SEEDS):
            plans.append(planner.solve(s))

    t = time.perf_counter()
    benchmark.pedantic(solve_all, rounds=1, iterations=1)
    wall = time.perf_counter() - t
    nodes = sum(p.stats.nodes for p in plans)
    first = float(np.nanmedian([p.stats.time_to_first_s for p in plans]))
    info = {"nodes_per_round": per_round, "nodes_per_s": nodes / wall, "iterations_per_s": SEEDS * ITERATIONS / wall,
            "time_to_first_s_median": first, "solved": sum(p.solved for p in plans),
            "cost_median": float(np.nanmedian([p.cost for p in plans])),
            "model_transitions_per_iteration": sum(p.stats.model_transitions for p in plans) / (SEEDS * ITERATIONS),
            "model_calls_per_iteration": sum(p.stats.model_calls for p in plans) / (SEEDS * ITERATIONS)}
    _RESULTS[variant, mode] = info
    one = _RESULTS.get((variant, "batched"))
    if mode == "one-at-a-time" and one is not None:
        info["batched_speedup"] = one["nodes_per_s"] / info["nodes_per_s"]
    elif per_round > 1 and one is not None:  # batched expansion against one node per iteration
        info["nodes_per_s_ratio"] = info["nodes_per_s"] / one["nodes_per_s"]
        info["time_to_first_ratio"] = info["time_to_first_s_median"] / one["time_to_first_s_median"]
    benchmark.extra_info.update(info)
    print(f"\n{variant} {mode}: " + ", ".join(f"{k} {v:.3g}" for k, v in info.items()))
    assert all(p.solved for p in plans), [p.stats.summary() for p in plans]


@pytest.mark.parametrize("name", ["ompl-sst", "ompl-rrt", "tree"])
def test_propagations_per_second_ompl_vs_tree(benchmark, setup, name):
    """Model transitions propagated per second by OMPL's planners (our model as their propagator) and by the
    tree planner, STANDARD, 5 s of search from seed 0 on the same problem, one torch thread."""
    pytest.importorskip("ompl")
    problem = setup.problems[0]
    config = {"name": name, "iterations": 100_000, "time_limit_s": 5.0}
    stats = []

    def solve():
        planner = make_planner(config, problem, setup.critics.model, make_cost("path_length"), setup.classifier)
        stats.append(planner.solve(0).stats)

    benchmark.pedantic(solve, rounds=1, iterations=1)
    s = stats[-1]
    rate = s.model_transitions / s.plan_time_s
    benchmark.extra_info.update(planner=name, propagations_per_s=round(rate), nodes=s.nodes,
                                iterations=s.iterations, solved=s.solutions > 0)
    print(f"\n{name}: {rate:.0f} model transitions/s over {s.plan_time_s:.1f} s, {s.nodes} nodes")
