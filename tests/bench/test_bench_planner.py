"""Speed of the planner (``tox -e bench``) on the horseshoe problem of the quick profile.

Per cost (STANDARD, H-CRITIC) and propagation mode (all candidates of a node in one batched model call,
or one call per candidate): nodes added per second and the time to the first solution, over a fixed
iteration budget from the same seed, one torch thread. The figures go to the README and the issue note.
"""

import time

import numpy as np
import pytest

from bench_critic.experiments.planning import built_critic, planning_setup
from bench_critic.planning.interfaces import make_cost, make_planner

ITERATIONS = 1500
SEEDS = 3

pytestmark = [pytest.mark.benchmark, pytest.mark.usefixtures("one_torch_thread")]
_RESULTS: dict = {}


@pytest.fixture(scope="module")
def setup(quick_scenario, quick_cache, quick_data):
    return planning_setup(quick_scenario, quick_cache)


@pytest.mark.parametrize("batch", [True, False], ids=["batched", "one-at-a-time"])
@pytest.mark.parametrize("variant", ["STANDARD", "H-CRITIC"])
def test_planner_nodes_per_second(benchmark, setup, quick_scenario, quick_cache, variant, batch):
    sc = quick_scenario
    spec = next(v for v in sc.planning.variants if v.name == variant)
    critic = None if spec.critic is None else built_critic(setup, sc, quick_cache, spec.critic)
    cost = make_cost(spec.cost, critic, sc.critics.n_history)
    config = sc.planning.planner.model_copy(update={"iterations": ITERATIONS, "batch": batch})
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
    first = [p.stats.time_to_first_s for p in plans]
    _RESULTS[variant, batch] = wall / (SEEDS * ITERATIONS)
    info = {"nodes_per_s": nodes / wall, "iterations_per_s": SEEDS * ITERATIONS / wall,
            "time_to_first_s_median": float(np.nanmedian(first)), "solved": sum(p.solved for p in plans),
            "model_transitions_per_iteration": sum(p.stats.model_transitions for p in plans) / (SEEDS * ITERATIONS)}
    if (variant, True) in _RESULTS and not batch:
        info["batched_speedup"] = _RESULTS[variant, False] / _RESULTS[variant, True]
    benchmark.extra_info.update(info)
    mode = "batched" if batch else "one-at-a-time"
    print(f"\n{variant} {mode}: " + ", ".join(f"{k} {v:.3g}" for k, v in info.items()))
    assert all(p.solved for p in plans), [p.stats.summary() for p in plans]
