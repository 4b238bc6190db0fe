"""Many tree searches in lockstep: the seeds (and variants sharing a model) of a study planned round by round
together, each round's model rollouts, classifier calls and critic calls of all the trees made as one call each.

Every search is a ``Planner.search`` generator: it draws from its own seeded stream and yields the batched calls a
lone ``solve`` would make (tree_batch.Call), then waits for their results. :func:`plan_lockstep` advances all of
them, always answering the calls of the earliest kind in a round (rollout, position checks, classifier, obstacle
inflation, edge cost, end of round) first, so that the searches reach each kind together; the calls of one kind
to the same object (the same dynamics, classifier or cost, or the same problem) are concatenated row-wise into one
call and its answer is split back. A search whose tree needs no new candidates in a round simply waits at its
next call.

**Each plan is exactly the lone search's plan** (same seed, same settings: actions, durations, node count, cost
bit for bit; tests/test_lockstep.py), because every call it merges answers each row as it would alone:

- the learned model and the classifier are float32 MLPs on MKL's sgemm, which with AVX-512 kernels gives a row
  the same bits whatever the number of rows from 6 rows on (measured, and checked by the tests); with fewer rows
  it takes a matrix-vector path whose sums round differently. So a search's model or classifier call of fewer
  than :data:`MIN_ROWS` rows is made alone, as the lone search makes it. MKL's AVX2 kernels (``tox -e test-avx2``,
  e.g. an AMD EPYC) are not row-independent (another kernel below ~64 rows, the last ``rows % 4`` rounded apart
  above): there (:data:`NETWORKS_MERGE` false) every network call is made per search. A merged rollout runs to the
  longest of its requests' horizons (the held action just goes on) and each search gets its own steps back: a
  step never depends on later ones.
- the classifier is not row-independent at the end of a call: torch computes its sigmoid in SIMD blocks of
  :data:`SIMD_ROWS` elements and the last ``rows % SIMD_ROWS`` with the scalar ``std::exp`` (the two differ in the
  last bit for some logits), and its one-output last layer (a matrix-vector product) rounds the last partial
  block of rows differently too. A merged classifier call therefore takes the whole blocks of every search (each
  lands on a block boundary of the merged call) and answers each search's tail in a call of its own that ends as
  the lone call ends: its last whole block and the tail, so the tail sits where it sat.
- the position checks (workspace cells, obstacle clearance) are numpy per position, merged across searches on
  one problem.
- the local GP critics (CRITIC, H-CRITIC and their repairs) answer each query on its own: a certified exact
  neighbour search and a float64 GP solve batched per query. Costs without a critic (path length) are numpy per
  row. Calls of costs on any other critic (e.g. MC-DROPOUT, whose masks depend on the batch) are made per search.

These facts are about this machine's kernels, so they are also checked where the searches run: the first
:data:`VERIFIED_CALLS` merged calls of each kind and target are made per search as well and compared bit for bit,
and a target whose merged answers differ (say, MKL dispatching other kernels on another vendor's CPU whose torch
still reports AVX-512) is answered per search from then on (``LockstepStats.refused``): slower, never another plan.

What a merged round cannot share: each tree's selection, candidate checks and edge bookkeeping stay Python per
tree and per node. A wall-clock limit (``time_limit_s``) makes a search's plan depend on the others' speed.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from bench_critic.planning.planner import Plan, Planner
from bench_critic.planning.tree_batch import EDGE, INFLATION, POSITIONS, PROB, ROLLOUT, SYNC, Call

# A model or classifier call of fewer rows than this is made alone (see the module's docstring).
MIN_ROWS = 8
_AVX512 = (torch.backends.cpu.get_cpu_capability().startswith("AVX512")
           and os.environ.get("MKL_ENABLE_INSTRUCTIONS", "AVX512").upper().startswith("AVX512"))
# Whether model and classifier calls of many searches may be merged: with AVX-512 kernels only (see above).
NETWORKS_MERGE = _AVX512
# Elements per step of torch's vectorized elementwise loop on float32 (two SIMD registers): the rest is scalar.
SIMD_ROWS = 32 if _AVX512 else 16
_ORDER = {ROLLOUT: 0, POSITIONS: 1, PROB: 2, INFLATION: 3, EDGE: 4, SYNC: 5}


@dataclass
class LockstepStats:
    """What the lockstep actually called: merged calls, calls made for one search alone, and the model
    transitions computed (the merged rollouts' padding to their longest horizon included)."""

    searches: int = 0
    rounds: int = 0  # barrier rounds: every live search ended one of its rounds
    merged_calls: dict[str, int] = field(default_factory=dict)
    solo_calls: dict[str, int] = field(default_factory=dict)
    rows: dict[str, int] = field(default_factory=dict)  # rows answered per kind (merged and solo)
    model_transitions: int = 0  # rows x steps of every rollout made
    model_steps: int = 0  # batched network steps made
    wall_s: float = 0.0
    # The first VERIFIED_CALLS merged calls of each (kind, target) are also made per search and compared: a target
    # whose merged answers differ in any bit (another machine's kernels) is answered per search from then on.
    verified: dict[tuple, int] = field(default_factory=dict)
    refused: set[tuple] = field(default_factory=set)
    checks: int = 0  # calls made per search to check a merged one (not in solo_calls or model_transitions)

    def count(self, kind: str, merged: bool, rows: int) -> None:
        book = self.merged_calls if merged else self.solo_calls
        book[kind] = book.get(kind, 0) + 1
        self.rows[kind] = self.rows.get(kind, 0) + rows


def merges_rows(call: Call) -> bool:
    """Whether ``call`` may be answered as rows of a larger call of its kind, each row as it would be alone."""
    if call.kind in (ROLLOUT, PROB):
        return NETWORKS_MERGE and len(call.args[0]) >= MIN_ROWS
    if call.kind in (INFLATION, EDGE):
        return _rows_independent_cost(call.target)
    return call.kind == POSITIONS  # numpy, one position at a time (reductions over 2 coordinates or min over edges)


def _rows_independent_cost(cost) -> bool:
    critic = getattr(cost, "critic", None)
    if not getattr(cost, "needs_critic", False) or critic is None:
        return True  # path length and the like: numpy, one row at a time
    # Only the local GP is known to answer each query on its own; it is imported already when a critic is one.
    local_gp = sys.modules.get("bench_critic.critics.local_gp")
    return local_gp is not None and isinstance(getattr(critic, "gp", None), local_gp.LocalGP)


def _split(values: np.ndarray, sizes: list[int]) -> list[np.ndarray]:
    return np.split(values, np.cumsum(sizes)[:-1])


def _prob(calls: list[Call], stats: LockstepStats) -> list:
    """The classifier's answers to ``calls`` (each of at least MIN_ROWS rows): every search's whole SIMD blocks in
    one call, its tail (where the lone call took the scalar path) in one of its own, after its last whole block."""
    classifier = calls[0].target
    sizes = [len(c.args[0]) for c in calls]
    heads = [n - n % SIMD_ROWS for n in sizes]
    merged = np.zeros(0)
    if sum(heads):
        stats.count(PROB, True, sum(heads))
        merged = classifier.prob(np.concatenate([c.args[0][:h] for c, h in zip(calls, heads, strict=True)]),
                                 np.concatenate([c.args[1][:h] for c, h in zip(calls, heads, strict=True)]))
    out = []
    for call, head, part in zip(calls, heads, _split(merged, heads), strict=True):
        tail = len(call.args[0]) - head
        if tail == 0:
            out.append(part)
            continue
        rows = slice(max(head - SIMD_ROWS, 0), None)  # the whole call where it is shorter than a block
        stats.count(PROB, False, len(call.args[0][rows]))
        out.append(np.concatenate([part, classifier.prob(call.args[0][rows], call.args[1][rows])[-tail:]]))
    return out


def _merged(calls: list[Call], stats: LockstepStats) -> list:
    """The answers of ``calls`` (one kind, one target, all mergeable), from one call."""
    kind, target = calls[0].kind, calls[0].target
    if kind == PROB:
        return _prob(calls, stats)
    sizes = [len(c.args[0]) for c in calls]
    stats.count(kind, True, sum(sizes))
    if kind == ROLLOUT:
        steps = [c.args[2] for c in calls]
        horizon = max(steps)
        stats.model_transitions += sum(sizes) * horizon
        stats.model_steps += horizon
        out = Call(ROLLOUT, target, (np.concatenate([c.args[0] for c in calls]),
                                     np.concatenate([c.args[1] for c in calls]), horizon)).run()
        # Contiguous copies: each search gets the very array its lone call would have returned.
        return [np.ascontiguousarray(part[:, :s + 1]) for part, s in zip(_split(out, sizes), steps, strict=True)]
    columns = list(zip(*(c.args for c in calls), strict=True))
    args = []
    for col in columns:
        if all(v is None for v in col):
            args.append(None)
        elif isinstance(col[0], list):  # an edge's trajectories, one array per row
            args.append([t for part in col for t in part])
        else:
            args.append(np.concatenate(col))
    out = Call(kind, target, tuple(args)).run()
    if out is None:
        return [None] * len(calls)
    return _split(np.asarray(out), sizes)


VERIFIED_CALLS = 3


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)


def _verified(key: tuple, calls: list[Call], stats: LockstepStats) -> list:
    """The answers of mergeable ``calls`` of one ``key``: merged, unless the target's first merged answers were not
    the per-search ones bit for bit (checked for its first VERIFIED_CALLS merges), then per search."""
    if key in stats.refused:
        return [_solo(c, stats) for c in calls]
    merged = _merged(calls, stats)
    if stats.verified.get(key, 0) >= VERIFIED_CALLS:
        return merged
    stats.checks += len(calls)
    alone = [c.run() for c in calls]
    if all(_same(a, b) for a, b in zip(merged, alone, strict=True)):
        stats.verified[key] = stats.verified.get(key, 0) + 1
    else:
        stats.refused.add(key)
    return alone


def _solo(call: Call, stats: LockstepStats):
    stats.count(call.kind, False, len(call.args[0]))
    if call.kind == ROLLOUT:
        stats.model_transitions += len(call.args[0]) * call.args[2]
        stats.model_steps += call.args[2]
    return call.run()


def answer_calls(calls: list[Call], stats: LockstepStats) -> list:
    """The answers of ``calls`` (all of one kind), in order: merged per target where their rows allow it."""
    out: list = [None] * len(calls)
    groups: dict[tuple, list[int]] = {}
    for i, call in enumerate(calls):
        if call.kind == SYNC:
            continue
        if merges_rows(call):
            groups.setdefault(call.key, []).append(i)
        else:
            out[i] = _solo(call, stats)
    for key, members in groups.items():
        for i, value in zip(members, _verified(key, [calls[i] for i in members], stats), strict=True):
            out[i] = value
    return out


def run_lockstep(searches: Sequence[Generator[Call, object, Plan]],
                 stats: LockstepStats | None = None) -> list[Plan]:
    """Drive ``searches`` (``Planner.search`` generators) to their plans, answering their calls together."""
    stats = stats if stats is not None else LockstepStats()
    stats.searches += len(searches)
    t0 = time.perf_counter()
    plans: list[Plan | None] = [None] * len(searches)
    pending: dict[int, Call] = {}

    def advance(i: int, value) -> None:
        try:
            pending[i] = searches[i].send(value)
        except StopIteration as stop:
            plans[i] = stop.value
            pending.pop(i, None)

    for i in range(len(searches)):
        advance(i, None)
    while pending:
        first = min(_ORDER[c.kind] for c in pending.values())
        ready = [i for i, c in pending.items() if _ORDER[c.kind] == first]
        if first == _ORDER[SYNC]:
            stats.rounds += 1
        for i, value in zip(ready, answer_calls([pending[i] for i in ready], stats), strict=True):
            advance(i, value)
    stats.wall_s += time.perf_counter() - t0
    return plans  # type: ignore[return-value]


def plan_lockstep(planners: Planner | Sequence[Planner], seeds: Sequence[int | np.random.SeedSequence],
                  iterations: int | None = None, stats: LockstepStats | None = None) -> list[Plan]:
    """Plans of many searches made in lockstep: ``planners[i].solve(seeds[i], iterations)`` for every i, each
    exactly as ``solve`` alone gives it, their model, classifier and critic calls shared.

    Args:
        planners: One planner per seed, or one planner for all of them. Planners that share their dynamics
            (classifier, cost) object share its calls: variants on one model share the rollouts.
        seeds: Each search's seed.
        iterations: The budget in node expansions (each planner's config when None).
        stats: Filled with what was actually called (merged and solo calls, rows, model transitions).

    Returns:
        The plans, in the order of ``seeds``; their ``stats`` count what each search asked for (as alone), their
        times (``plan_time_s``, ``time_to_first_s``) are wall-clock times of the whole lockstep.
    """
    if isinstance(planners, Planner):
        planners = [planners] * len(seeds)
    if len(planners) != len(seeds):
        raise ValueError(f"one planner per seed: got {len(planners)} planners for {len(seeds)} seeds")
    return run_lockstep([p.search(s, iterations) for p, s in zip(planners, seeds, strict=True)], stats)
