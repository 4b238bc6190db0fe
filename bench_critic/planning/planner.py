"""An anytime, asymptotically optimal kinodynamic tree planner in the spirit of DIRT, with pluggable costs.

Each iteration (paper Sec. IV-D; Littlefield & Bekris 2018):

1. *Select* a node: sample a position (the goal disc with probability ``goal_bias``, else the workspace)
   and loads, and take, among the nodes within ``selection_radius`` of it in the nearness metric, the one
   with the lowest f = cost + heuristic (best-near selection: nearness accounts for distance and cost);
   with none that near, the nearest node. After an extension that got closer to the goal, the new node
   is extended next without sampling (DIRT's greedy continuation).
2. *Propagate* one of the node's candidate actions. A node's candidates are drawn when it is first
   selected: ``candidates`` actions uniform in [-1, 1]^2, each held for a duration drawn from
   ``duration`` steps; all of them are propagated through the model in one batched call, checked for
   validity (every position in the workspace and clear of obstacles, the failure classifier below its
   threshold at every step) and ordered by how close their predicted end comes to the goal (the
   straight-line estimate). A candidate that enters the goal disc is cut at its first step inside. When a
   node's candidates run out it draws new ones.
3. *Cost* the edge (the cost's ``edge``, e.g. the critic queried with the branch's past actions) and fold it
   into the node's cost. After the first solution, branch and bound discards every new node whose
   f reaches the best solution's cost (and, for monotone costs, retires every tree node that does).
4. A node inside the goal disc is a solution; the best one is kept (anytime) until the iteration budget
   (or the optional wall-clock limit) is spent.

*Batched expansion* (``nodes_per_iteration`` = B > 1) runs these steps for B nodes per round: B independent
samples select B nodes (each of B slots keeps its own greedy continuation), the candidates of every selected
node that needs new ones are drawn together and propagated in ONE model rollout, checked with ONE classifier
call (and ONE critic call for a cost's obstacle inflation), the B chosen edges are costed in ONE critic call,
and the edges are then added slot by slot with the one-node rule (so branch and bound sees each new best at
once). Selection reads the tree as it was at the round's start. The per-call overheads of the model, the
classifier and the critic are shared by B nodes: that is where the time of small calls went. The iteration
budget counts node expansions (B per round), so budgets stay comparable across B; B = 1 is the one-node
planner, draw for draw.

Same problem, dynamics, cost, settings and seed -> the same plan (without a wall-clock limit). ``solve`` drives
``search``, a generator of the batched calls a search makes (model rollouts, position checks, classifier, critic
and cost calls); planning/lockstep.py drives many searches at once and merges their calls, plans unchanged.
"""

from __future__ import annotations

import time
from collections.abc import Generator
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_serializer, model_validator

from bench_critic.config_base import PositiveFloat, PositiveInt
from bench_critic.plan_names import NO_SOLUTION, SOLVED
from bench_critic.planning.costs import path_length_mm
from bench_critic.planning.geometry import obstacle_clearance
from bench_critic.planning.interfaces import Branch, Cost, ParticleConfig, PlannerConfig
from bench_critic.planning.problem import Problem
from bench_critic.planning.tree_batch import (
    EDGE,
    INFLATION,
    POSITIONS,
    PROB,
    ROLLOUT,
    SYNC,
    Call,
    Candidates,
    ClearanceScreen,
    NearIndex,
    PlanStats,
    Tree,
    TreeNodes,
    rank_candidates,
)


class TreePlannerConfig(PlannerConfig):
    """The tree planner's settings."""

    name: Literal["tree"] = "tree"
    # The budget in node expansions (with nodes_per_iteration = B: iterations / B rounds of B).
    iterations: PositiveInt = 4000
    # Wall-clock limit; None plans to the iteration budget only (then same seed -> same plan).
    time_limit_s: PositiveFloat | None = None
    goal_bias: Annotated[float, Field(ge=0, le=1)] = 0.1
    # Candidate actions per node, sampled from [-1, 1]^2, each held for a duration drawn from this range.
    candidates: PositiveInt = 8
    duration: tuple[PositiveInt, PositiveInt] = (1, 10)
    # Best-near selection: among nodes within this radius of the sample, the lowest f = cost + heuristic.
    selection_radius: PositiveFloat = 2.0
    # The nearness metric: mm of position per N of tendon load.
    load_weight_mm_per_n: Annotated[float, Field(ge=0)] = 0.5
    # Propagate all candidates of a node in one batched model call (False: one call per candidate).
    batch: bool = True
    # Keep extending a new node while it gets closer to the goal (DIRT's greedy continuation).
    greedy: bool = True
    # Batched expansion: nodes selected and expanded per round, their candidates propagated in one model
    # rollout, checked in one classifier call and their edges costed in one critic call. The budget still
    # counts node expansions. 1: one node per iteration, exactly the unbatched planner's draws and plans.
    nodes_per_iteration: PositiveInt = 1
    # Plan over particles (planning/particles.py): None plans the model's mean prediction alone, as ever.
    particles: ParticleConfig | None = None

    @model_validator(mode="after")
    def _ordered(self) -> TreePlannerConfig:
        if self.duration[0] > self.duration[1]:
            raise ValueError(f"duration must be (low, high) with low <= high, got {self.duration}")
        return self

    @model_serializer(mode="wrap")
    def _unbatched_as_before(self, handler):
        # One node per iteration is the planner as it was before batching: left out, it keeps every existing
        # scenario's hash (and so its runs and results) as it was.
        out = handler(self)
        for key, off in (("nodes_per_iteration", self.nodes_per_iteration == 1), ("particles", self.particles is None)):
            if isinstance(out, dict) and off:
                out.pop(key, None)
        return out


@dataclass
class Plan:
    """The best solution found: predicted states per step, actions per step, and its segments (and, from the tree
    planner, the tree it searched)."""

    status: str  # one of PLAN_STATUSES: SOLVED or NO_SOLUTION
    states: np.ndarray  # (T + 1, D) the model's prediction along the plan
    actions: np.ndarray  # (T, 2) one row per control step
    segment_actions: np.ndarray  # (S, 2)
    segment_durations: np.ndarray  # (S,)
    segment_costs: np.ndarray  # (S,) edge costs (path length or the critic's predicted error)
    cost: float
    path_length_mm: float
    stats: PlanStats
    tree: TreeNodes | None = None
    particles: np.ndarray | None = None  # (S + 1, N, D) a particle planner's particles at each segment's end

    @property
    def solved(self) -> bool:
        return self.status == SOLVED

    def step_edge_costs(self) -> np.ndarray:
        """Each step's edge cost (T,): a segment's cost repeated over its steps."""
        return np.repeat(self.segment_costs, self.segment_durations)


@dataclass
class _Search:
    """The anytime search's running state: the best solution and the slots' greedy continuations."""

    greedy: list[int | None]
    best: float = np.inf
    best_node: int = -1


class Planner:
    """The tree planner over ``dynamics`` (``rollout(states (B, D), actions (B, T, 2)) -> (B, T + 1, D)``), registered
    as ``tree`` by planning/particles.py (which builds the particle planner when ``config.particles`` is set).

    ``classifier`` (optional) answers ``prob(states, actions)``; ``cost`` is a registered cost (planning/interfaces.py).
    """

    def __init__(self, problem: Problem, dynamics, cost: Cost, config: TreePlannerConfig, classifier=None):
        if config.particles is not None and not hasattr(self, "particle_config"):
            raise ValueError("planner.particles: plan over particles with ParticlePlanner (or make_planner)")
        self.problem = problem
        self.dynamics = dynamics
        self.cost = cost
        self.config = config
        self.classifier = classifier
        self.dim = len(problem.start)
        if self.dim > 2 and problem.load_range is None:
            raise ValueError("a problem whose states carry loads needs its load_range for sampling")
        w = np.ones(self.dim)
        w[2:] = config.load_weight_mm_per_n
        self._metric_weight = w
        self._queries_critic = int(cost.queries_per_edge)
        self._screen = ClearanceScreen(problem.obstacles)
        # A replan may start inside an obstacle's clearance band (Problem.from_state): an edge from a node inside the
        # band then needs only the clearance its node has (never nearer an obstacle than it already is), so that
        # the tree can leave the band; edges from nodes outside it keep the band's clearance, as always.
        gap = float(obstacle_clearance(problem.obstacles, problem.start[None, :2])[0]) if problem.obstacles else np.inf
        self._band_start = not problem.strict_start and gap < problem.clearance_mm

    # ------------------------------------------------------------------ helpers
    def _goal_gap(self, xy) -> np.ndarray:
        return np.maximum(self.problem.goal_distance(xy) - self.problem.goal_radius, 0.0)

    def _valid_positions(self, xy: np.ndarray) -> np.ndarray:
        """``problem.valid_positions(xy)`` for (N, 2) positions: in the workspace and keeping the clearance from
        every obstacle (screened; tests/test_planner.py checks it answers as the problem does)."""
        ok = self.problem.workspace.contains(xy)
        ok[ok] = self._screen.at_least(xy[ok], self.problem.clearance_mm)
        return ok

    def _propagate(self, starts: np.ndarray, actions: np.ndarray, steps: int, stats: PlanStats):
        """Each action held for ``steps`` steps from its start state, in one batched rollout: (K, steps + 1, D)."""
        stats.model_calls += steps
        stats.model_transitions += len(actions) * steps
        return (yield Call(ROLLOUT, self.dynamics, (starts, actions, steps)))

    def _candidates(self, tree: Tree, nodes: list[int], rng: np.random.Generator, stats: PlanStats):
        """New candidates for each of ``nodes`` (a dict node -> Candidates): all drawn, propagated and checked
        together (a generator of the search's calls, see ``search``)."""
        cfg = self.config
        n = cfg.candidates * len(nodes)
        actions = rng.uniform(-1.0, 1.0, size=(n, 2))
        durations = rng.integers(cfg.duration[0], cfg.duration[1] + 1, size=n)
        return (yield from self._check(tree, nodes, actions, durations, stats))

    def _check(self, tree: Tree, nodes: list[int], actions: np.ndarray, durations: np.ndarray, stats: PlanStats):
        """The candidates ``actions`` (n, 2) held for ``durations`` (n,) steps, the same number from each of ``nodes``,
        propagated, checked and ranked together (a dict node -> Candidates)."""
        cfg, n = self.config, len(actions)
        k = n // len(nodes)
        owner = np.repeat(np.asarray(nodes, dtype=np.int64), k)  # each candidate's node
        starts = tree.state[owner]
        if cfg.batch:
            traj = yield from self._propagate(starts, actions, int(durations.max()), stats)
        else:  # one candidate at a time, each for its own duration, padded to the longest
            traj = np.zeros((n, int(durations.max()) + 1, self.dim))
            for i in range(n):
                one = (yield from self._propagate(starts[i:i + 1], actions[i:i + 1], int(durations[i]), stats))[0]
                traj[i, :len(one)] = one
                traj[i, len(one):] = one[-1]
        stats.candidates += n
        steps = np.arange(1, traj.shape[1])
        within = steps[None, :] <= durations[:, None]  # (K, d_max): the steps each candidate takes
        ok = ~within  # only the steps a candidate takes are checked
        ok[within] = yield Call(POSITIONS, self._valid_positions, (traj[:, 1:, :2][within],), id(self.problem))
        if self._band_start:  # edges of nodes inside the band need the node's own clearance
            gap = obstacle_clearance(self.problem.obstacles, starts[:, :2])
            again = within & ~ok & (gap < self.problem.clearance_mm)[:, None]
            need = np.broadcast_to(np.maximum(gap, 0.0)[:, None], again.shape)[again]
            xy = traj[:, 1:, :2][again]
            ok[again] = self.problem.workspace.contains(xy) & self._screen.at_least(xy, need)
        if self.classifier is not None:
            d = traj.shape[1] - 1
            prob = yield Call(PROB, self.classifier, (traj[:, :-1].reshape(n * d, -1), np.repeat(actions, d, axis=0)))
            stats.classifier_calls += 1
            ok &= (prob.reshape(n, d) < self.problem.failure_threshold) | ~within
        valid = ok.all(axis=1)
        # Cut a candidate at its first step inside the goal disc.
        inside = self.problem.in_goal(traj[:, 1:, :2]) & within
        first = np.where(inside.any(axis=1), inside.argmax(axis=1) + 1, durations)
        durations = np.minimum(durations, first)
        if self.problem.obstacles and valid.any():  # a risk-aware cost widens the obstacles by its critic's error
            ask = np.repeat(valid.reshape(-1, k).any(axis=1), k)  # the candidates of nodes with a valid one
            hist = tree.history[owner[ask]] if tree.history is not None else None
            margin = yield Call(INFLATION, self.cost, (starts[ask], actions[ask], durations[ask], hist))
            if margin is not None:
                stats.critic_calls += 1
                stats.critic_queries += int(ask.sum())
                within = steps[None, :] <= durations[ask, None]
                need = np.broadcast_to(self.problem.clearance_mm + np.asarray(margin)[:, None], within.shape)
                clear = ~within
                clear[within] = self._screen.at_least(traj[ask, 1:, :2][within], need[within])
                valid[ask] &= clear.all(axis=1)
        stats.invalid_candidates += int((~valid).sum())
        end_gap = self._goal_gap(traj[np.arange(n), durations, :2])
        return rank_candidates(nodes, k, valid, end_gap, traj, actions, durations)

    def _samples(self, rng: np.random.Generator, m: int) -> np.ndarray:
        """``m`` sampled states (m, D): each in the goal disc with probability ``goal_bias``, else the workspace."""
        p = self.problem
        goal = rng.random(m) < self.config.goal_bias
        ng = int(goal.sum())
        out = np.empty((m, self.dim))
        if ng:
            r = p.goal_radius * np.sqrt(rng.random(ng))
            a = rng.uniform(0.0, 2 * np.pi, ng)
            out[goal, :2] = p.goal_center + r[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
        if ng < m:
            out[~goal, :2] = p.workspace.sample(rng, m - ng)
        if self.dim > 2:
            lo, hi = p.load_range
            out[:, 2:] = rng.uniform(lo, hi, size=(m, self.dim - 2))
        return out

    def _select(self, tree: Tree, index: NearIndex, rng: np.random.Generator,
                greedy: list[int | None]) -> list[int] | None:
        """A node per slot: its greedy continuation, else best-near to a new sample; None when all are retired."""
        free = [j for j, g in enumerate(greedy) if g is None]
        if not free:
            return list(greedy)
        active = np.flatnonzero(tree.active[:tree.n])
        if len(active) == 0:
            return None
        nodes = list(greedy)
        points = self._samples(rng, len(free)) * self._metric_weight
        for j, point, near in zip(free, points, index.within(points, self.config.selection_radius, tree.n),
                                  strict=True):
            near = near[tree.active[near]]
            if len(near):
                nodes[j] = int(near[np.lexsort((near, tree.f[near]))[0]])
            else:
                d = np.linalg.norm(index.points[active] - point, axis=1)
                nodes[j] = int(active[np.argmin(d)])
        return nodes

    # ------------------------------------------------------------------ the loop
    def solve(self, seed: int | np.random.SeedSequence, iterations: int | None = None,
              time_limit_s: float | None = None, warm: tuple[np.ndarray, np.ndarray] | None = None) -> Plan:
        """The best plan within ``iterations`` node expansions (``nodes_per_iteration`` per round); ``warm``
        (segment actions (S, 2), durations (S,)) seeds the tree with that branch from the root first."""
        calls = self.search(seed, iterations, time_limit_s, warm)
        try:
            call = next(calls)
            while True:  # a lone search makes each call as it asks for it
                call = calls.send(call.run())
        except StopIteration as stop:
            return stop.value

    def search(self, seed: int | np.random.SeedSequence, iterations: int | None = None,
               time_limit_s: float | None = None,
               warm: tuple[np.ndarray, np.ndarray] | None = None) -> Generator[Call, object, Plan]:
        """``solve`` as a generator: it yields each batched call it needs (tree_batch.Call: a model rollout, a
        classifier, critic or cost call, and a ``SYNC`` at the end of every round), is sent back the call's
        result and returns the plan. ``solve`` makes each call at once; planning/lockstep.py gathers the calls of
        many searches into one."""
        cfg = self.config
        iterations = iterations or cfg.iterations
        time_limit_s = time_limit_s if time_limit_s is not None else cfg.time_limit_s
        rng = np.random.default_rng(seed)
        stats = PlanStats()
        capacity = iterations + 1 + (len(warm[0]) if warm is not None else 0)
        tree = Tree(capacity, self.dim, self.cost.n_history)
        index = NearIndex(np.zeros((capacity, self.dim)))
        p = self.problem
        gap0 = float(self._goal_gap(p.start[:2]))
        # The root's past actions (a replan's: those executed before it; at the grasp: none, zeros as ever).
        past = {"history": p.history(self.cost.n_history)} if self.cost.n_history else {}
        root = tree.add(state=p.start, f=float(self.cost.heuristic(gap0)), goal_gap=gap0,
                        edge_states=p.start[None], **past)
        index.points[root] = p.start * self._metric_weight
        cands: dict[int, Candidates] = {}
        search = _Search([None] * cfg.nodes_per_iteration)
        t0 = time.perf_counter()
        if warm is not None:  # a replan's warm start: the previous plan's rest, from here, as far as it stays valid
            node = root
            for action, duration in zip(*warm, strict=True):
                edge = yield from self._check(tree, [node], np.asarray([action]), np.asarray([duration]), stats)
                if not edge[node].order:
                    break
                n = tree.n
                yield from self._extend(tree, index, edge, [(0, node, edge[node].order.pop())], 0, search, stats, t0)
                if tree.n == n or not tree.active[n]:
                    break  # in the goal disc: a solution (greedy continues from the branch's tip)
                node = n
        done = 0
        while done < iterations:
            if time_limit_s is not None and time.perf_counter() - t0 > time_limit_s:
                break
            b = min(cfg.nodes_per_iteration, iterations - done)
            stats.iterations, stats.rounds = done + b, stats.rounds + 1
            nodes = self._select(tree, index, rng, search.greedy[:b])
            search.greedy = [None] * cfg.nodes_per_iteration
            if nodes is None:
                break  # every node retired: the search space is exhausted under the bound
            need = list(dict.fromkeys(n for n in nodes if n not in cands or not cands[n].order))
            if need:
                cands.update((yield from self._candidates(tree, need, rng, stats)))
            picks = [(slot, node, cands[node].order.pop()) for slot, node in enumerate(nodes) if cands[node].order]
            if picks:
                yield from self._extend(tree, index, cands, picks, done, search, stats, t0)
            done += b
            yield Call(SYNC, None, ())
        stats.nodes = tree.n
        stats.plan_time_s = time.perf_counter() - t0
        return self._extract(tree, search.best_node, stats)

    def _extend(self, tree: Tree, index: NearIndex, cands: dict[int, Candidates], picks: list[tuple[int, int, int]],
                done: int, search: _Search, stats: PlanStats, t0: float):
        """Cost the picked (slot, node, candidate) edges in one call and add them slot by slot (a generator of
        that call)."""
        n_h = self.cost.n_history
        parents = np.array([node for _, node, _ in picks], dtype=np.int64)
        actions = np.stack([cands[node].actions[k] for _, node, k in picks])
        durations = np.array([int(cands[node].durations[k]) for _, node, k in picks])
        edge_states = [cands[node].states[k, :dur + 1] for (_, node, k), dur in zip(picks, durations, strict=True)]
        edges = np.asarray((yield Call(EDGE, self.cost, (tree.state[parents], actions, durations,
                                                          tree.history[parents] if n_h else None, edge_states))),
                           dtype=float)
        stats.critic_calls += self._queries_critic
        stats.critic_queries += self._queries_critic * len(picks)
        lengths = np.array([path_length_mm(states) for states in edge_states])
        costs = np.asarray(self.cost.accumulate(tree.cost[parents], edges,
                                                Branch(tree.depth[parents], tree.steps[parents], tree.length[parents]),
                                                Branch(np.ones(len(picks), dtype=np.int64), durations, lengths)),
                           dtype=float)
        ends = np.stack([states[-1] for states in edge_states])
        gaps = self._goal_gap(ends[:, :2])
        fs = costs + np.asarray(self.cost.heuristic(gaps), dtype=float)
        for j, (slot, node, k) in enumerate(picks):  # in slot order: each sees the best solution of those before
            dur, states, end, edge, edge_length = int(durations[j]), edge_states[j], ends[j], edges[j], lengths[j]
            cost, gap, f = float(costs[j]), float(gaps[j]), float(fs[j])
            if f >= search.best:
                stats.pruned += 1
                continue
            values = dict(state=end, parent=node, action=actions[j], duration=dur, edge_cost=edge, cost=cost,
                          length=tree.length[node] + edge_length, depth=tree.depth[node] + 1,
                          steps=tree.steps[node] + dur, f=f, goal_gap=gap, edge_states=states)
            if n_h:
                values["history"] = np.concatenate([tree.history[node], np.repeat(actions[j][None], dur, 0)])[-n_h:]
            child = tree.add(**values)
            index.points[child] = end * self._metric_weight
            if self._reached(child, node, k, gap):  # inside the goal disc: a solution, never extended
                tree.active[child] = False
                stats.solutions += 1
                if cost < search.best:
                    search.best, search.best_node = cost, child
                    elapsed = time.perf_counter() - t0
                    if stats.iteration_to_first < 0:
                        stats.iteration_to_first, stats.time_to_first_s = done + slot + 1, elapsed
                    stats.best_cost_trace.append((done + slot + 1, elapsed, cost, float(tree.length[child])))
                    if self.cost.monotone:
                        n = tree.n
                        tree.active[:n] &= tree.f[:n] < search.best
            elif self.config.greedy and gap < tree.goal_gap[node]:
                search.greedy[slot] = child
        # A continuation retired by a later slot's solution in the same round is not extended.
        search.greedy = [g if g is not None and tree.active[g] else None for g in search.greedy]

    def _reached(self, child: int, node: int, k: int, gap: float) -> bool:
        """Whether the new ``child`` (candidate ``k`` of ``node``) is a solution: its end inside the goal disc."""
        return gap <= 0.0

    def _extract(self, tree: Tree, node: int, stats: PlanStats) -> Plan:
        nodes = TreeNodes(tree.state[:tree.n, :2].copy(), tree.parent[:tree.n].copy(), tree.cost[:tree.n].copy())
        if node < 0:
            empty = np.zeros((0, 2))
            return Plan(NO_SOLUTION, self.problem.start[None].copy(), empty, empty, np.zeros(0, dtype=np.int64),
                        np.zeros(0), float("nan"), float("nan"), stats, nodes)
        chain = []
        while node > 0:
            chain.append(node)
            node = int(tree.parent[node])
        chain.reverse()
        states = [self.problem.start[None]] + [tree.edge_states[i][1:] for i in chain]
        seg_a = tree.action[chain].copy()
        seg_d = tree.duration[chain].copy()
        return Plan(SOLVED, np.concatenate(states), np.repeat(seg_a, seg_d, axis=0), seg_a, seg_d,
                    tree.edge_cost[chain].copy(), float(tree.cost[chain[-1]]), float(tree.length[chain[-1]]), stats,
                    nodes)
