"""Speed of many searches in lockstep (``tox -e bench``; planning/lockstep.py) on the horseshoe problem of the quick
profile, beside the one-node mode in the same run.

Per cost (STANDARD, H-CRITIC): the one-node mode (``nodes_per_iteration`` = 1, one search after another: every
committed result's mode, the baseline) and N = 8, 32 searches in lockstep at B = 1 (the same plans as the
baseline's, seed for seed: the first seeds are checked against it), and lone searches and N = 8, 32 in lockstep at
B = 8 (batched expansion; checked against the lone B = 8 plans). Each row: nodes added per second over the same
budget of node expansions per search, one torch thread, its ratio to the one-node row, and
the model transitions propagated per second (those the plans asked for, and those computed: a merged rollout runs
to its longest request's horizon) against the bare forward pass's states per second at batch 1,024, measured in
the same module.
"""

import time

import numpy as np
import pytest
import torch

from bench_critic.experiments.planning import built_critic, planning_setup
from bench_critic.planning.interfaces import make_cost, make_planner
from bench_critic.planning.lockstep import LockstepStats, plan_lockstep

ITERATIONS = 3000
BASELINE_SEEDS = 3
# mode -> (searches in lockstep, nodes per round); 0 searches: BASELINE_SEEDS lone searches, one after another
# "one-node-again": the baseline measured again last, bracketing the rows between (a shared machine's load drifts).
MODES = {"one-node": (0, 1), "N8": (8, 1), "N32": (32, 1), "lone-B8": (0, 8), "N8-B8": (8, 8), "N32-B8": (32, 8),
         "one-node-again": (0, 1)}

pytestmark = [pytest.mark.benchmark, pytest.mark.usefixtures("one_torch_thread")]
_RESULTS: dict = {}


@pytest.fixture(scope="module")
def setup(quick_scenario, quick_cache, quick_data):
    return planning_setup(quick_scenario, quick_cache)


def bare_forward_states_per_s(net: torch.nn.Module, batch: int = 1024, repeats: int = 300) -> float:
    x = torch.randn(batch, net[0].in_features)
    with torch.inference_mode():
        for _ in range(20):
            net(x)
        t = time.perf_counter()
        for _ in range(repeats):
            net(x)
    return batch * repeats / (time.perf_counter() - t)


def same_plan(a, b) -> bool:
    return (np.array_equal(a.actions, b.actions) and np.array_equal(a.segment_durations, b.segment_durations)
            and a.stats.nodes == b.stats.nodes and (a.cost == b.cost or (np.isnan(a.cost) and np.isnan(b.cost))))


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("variant", ["STANDARD", "H-CRITIC"])
def test_lockstep_nodes_per_second(benchmark, setup, quick_scenario, quick_cache, variant, mode):
    sc = quick_scenario
    spec = next(v for v in sc.planning.variants if v.name == variant)
    critic = None if spec.critic is None else built_critic(setup, sc, quick_cache, spec.critic)
    cost = make_cost(spec.cost, critic, sc.critics.n_history)
    searches, per_round = MODES[mode]
    config = sc.planning.planner.model_copy(update={"iterations": ITERATIONS, "nodes_per_iteration": per_round})
    planner = make_planner(config, setup.problems[0], setup.critics.model, cost, setup.classifier)
    plans, stats = [], LockstepStats()

    def run():
        plans.clear()
        if searches:
            plans.extend(plan_lockstep(planner, list(range(searches)), stats=stats))
        else:
            plans.extend(planner.solve(s) for s in range(BASELINE_SEEDS))

    t = time.perf_counter()
    benchmark.pedantic(run, rounds=1, iterations=1)
    wall = time.perf_counter() - t
    asked = sum(p.stats.model_transitions for p in plans)
    bare = _RESULTS.setdefault("bare", bare_forward_states_per_s(setup.critics.model.nets[0]))
    info = {"searches": searches or BASELINE_SEEDS, "nodes_per_round": per_round,
            "nodes_per_s": sum(p.stats.nodes for p in plans) / wall,
            "model_transitions_per_s": asked / wall, "bare_forward_states_per_s": bare,
            "share_of_bare_forward": asked / wall / bare, "solved": sum(p.solved for p in plans),
            "cost_median": float(np.nanmedian([p.cost for p in plans]))}
    if searches:
        merged = stats.merged_calls.get("rollout", 0)
        info.update(computed_transitions_per_s=stats.model_transitions / wall, merged_rollouts=merged,
                    solo_rollouts=stats.solo_calls.get("rollout", 0), rounds=stats.rounds,
                    rows_per_rollout=stats.rows.get("rollout", 0) / max(1, merged + stats.solo_calls.get("rollout", 0)))
    _RESULTS[variant, mode] = (info, plans)
    baseline, lone = _RESULTS.get((variant, "one-node")), _RESULTS.get((variant, "lone-B8" if per_round == 8 else ""))
    if mode != "one-node" and baseline is not None:
        info["nodes_per_s_ratio"] = info["nodes_per_s"] / baseline[0]["nodes_per_s"]
    if mode == "one-node-again":  # every row's ratio to the baseline measured last, too
        for key, (row, _) in [(k, v) for k, v in _RESULTS.items() if isinstance(k, tuple) and k[0] == variant]:
            if key[1] not in ("one-node", "one-node-again"):
                info[f"ratio_of_{key[1]}_to_this"] = row["nodes_per_s"] / info["nodes_per_s"]
    if searches and (baseline if per_round == 1 else lone) is not None:
        same = (baseline if per_round == 1 else lone)
        if per_round == 8:
            info["ratio_to_lone_B8"] = info["nodes_per_s"] / same[0]["nodes_per_s"]
        # the same plans as the lone searches of the same seeds and B
        info["identical_to_lone"] = all(same_plan(a, b) for a, b in zip(plans, same[1], strict=False))
        assert info["identical_to_lone"]
    benchmark.extra_info.update(info)
    print(f"\n{variant} {mode}: " + ", ".join(f"{k} {v:.4g}" for k, v in info.items()))
    assert sum(p.solved for p in plans) >= len(plans) // 2, [p.stats.summary() for p in plans]
