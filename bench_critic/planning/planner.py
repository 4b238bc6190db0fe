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

Same problem, dynamics, cost, settings and seed -> the same plan (without a wall-clock limit).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator
from scipy.spatial import cKDTree

from bench_critic.config_base import PositiveFloat, PositiveInt
from bench_critic.planning.costs import path_length_mm
from bench_critic.planning.geometry import obstacle_clearance
from bench_critic.planning.interfaces import PLANNERS, Branch, Cost, PlannerConfig
from bench_critic.planning.problem import Problem


class TreePlannerConfig(PlannerConfig):
    """The tree planner's settings."""

    name: Literal["tree"] = "tree"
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

    @model_validator(mode="after")
    def _ordered(self) -> TreePlannerConfig:
        if self.duration[0] > self.duration[1]:
            raise ValueError(f"duration must be (low, high) with low <= high, got {self.duration}")
        return self


@dataclass
class PlanStats:
    iterations: int = 0
    nodes: int = 0
    model_calls: int = 0
    model_transitions: int = 0
    classifier_calls: int = 0
    critic_calls: int = 0
    candidates: int = 0
    invalid_candidates: int = 0
    pruned: int = 0
    solutions: int = 0
    time_to_first_s: float = float("nan")
    iteration_to_first: int = -1
    plan_time_s: float = 0.0
    # (iteration, s, cost, path length in mm) at each improvement of the best solution
    best_cost_trace: list[tuple[int, float, float, float]] = field(default_factory=list)

    def summary(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "best_cost_trace"}
        out["nodes_per_s"] = self.nodes / self.plan_time_s if self.plan_time_s > 0 else float("nan")
        return out


@dataclass
class Plan:
    """The best solution found: predicted states per step, actions per step, and its segments."""

    status: str  # "solved" | "no_solution"
    states: np.ndarray  # (T + 1, D) the model's prediction along the plan
    actions: np.ndarray  # (T, 2) one row per control step
    segment_actions: np.ndarray  # (S, 2)
    segment_durations: np.ndarray  # (S,)
    segment_costs: np.ndarray  # (S,) edge costs (path length or the critic's predicted error)
    cost: float
    path_length_mm: float
    stats: PlanStats

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    def step_edge_costs(self) -> np.ndarray:
        """Each step's edge cost (T,): a segment's cost repeated over its steps."""
        return np.repeat(self.segment_costs, self.segment_durations)


class _Tree:
    """Growable node arrays (capacity = iterations + 1: an iteration adds at most one node)."""

    def __init__(self, capacity: int, dim: int, n_history: int):
        self.n = 0
        self.state = np.zeros((capacity, dim))
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.action = np.zeros((capacity, 2))
        self.duration = np.zeros(capacity, dtype=np.int64)
        self.edge_cost = np.zeros(capacity)
        self.cost = np.zeros(capacity)
        self.length = np.zeros(capacity)
        self.depth = np.zeros(capacity, dtype=np.int64)
        self.steps = np.zeros(capacity, dtype=np.int64)
        self.f = np.zeros(capacity)
        self.goal_gap = np.zeros(capacity)  # distance from the goal disc (mm, 0 inside)
        self.active = np.zeros(capacity, dtype=bool)
        self.history = np.zeros((capacity, n_history, 2)) if n_history else None
        self.edge_states: list[np.ndarray] = []

    def add(self, **values) -> int:
        i = self.n
        for k, v in values.items():
            if k == "edge_states":
                self.edge_states.append(v)
            else:
                getattr(self, k)[i] = v
        self.active[i] = True
        self.n += 1
        return i


class _NearIndex:
    """Nearest-node queries: a kd-tree over the nodes, rebuilt as the tree grows, plus a brute-force tail."""

    def __init__(self, points: np.ndarray):
        self.points = points
        self.tree: cKDTree | None = None
        self.built = 0

    def _refresh(self, n: int) -> None:
        if n - self.built > max(128, self.built // 4):
            self.tree = cKDTree(self.points[:n])
            self.built = n

    def within(self, p: np.ndarray, radius: float, n: int) -> np.ndarray:
        self._refresh(n)
        parts = []
        if self.tree is not None:
            parts.append(np.asarray(self.tree.query_ball_point(p, radius), dtype=np.int64))
        tail = np.arange(self.built, n)
        if len(tail):
            d = np.linalg.norm(self.points[tail] - p, axis=1)
            parts.append(tail[d <= radius])
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


@dataclass
class _Candidates:
    order: list[int]
    states: np.ndarray  # (K, d_max + 1, D)
    actions: np.ndarray  # (K, 2)
    durations: np.ndarray  # (K,)


@PLANNERS.register("tree", config=TreePlannerConfig,
                   summary="anytime best-near tree search in the spirit of DIRT (this package)")
class Planner:
    """The tree planner over ``dynamics`` (``rollout(states (B, D), actions (B, T, 2)) -> (B, T + 1, D)``).

    ``classifier`` (optional) answers ``prob(states, actions)``; ``cost`` is a registered cost (planning/interfaces.py).
    """

    def __init__(self, problem: Problem, dynamics, cost: Cost, config: TreePlannerConfig, classifier=None):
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

    # ------------------------------------------------------------------ helpers
    def _goal_gap(self, xy) -> np.ndarray:
        return np.maximum(self.problem.goal_distance(xy) - self.problem.goal_radius, 0.0)

    def _propagate(self, state: np.ndarray, actions: np.ndarray, steps: int, stats: PlanStats) -> np.ndarray:
        """Every action held for ``steps`` steps from ``state``, in one batched rollout: (K, steps + 1, D)."""
        held = np.repeat(actions[:, None, :], steps, axis=1)
        starts = np.repeat(state[None], len(actions), axis=0)
        stats.model_calls += steps
        stats.model_transitions += len(actions) * steps
        return self.dynamics.rollout(starts, held)

    def _candidates(self, tree: _Tree, node: int, rng: np.random.Generator, stats: PlanStats) -> _Candidates:
        cfg = self.config
        k = cfg.candidates
        actions = rng.uniform(-1.0, 1.0, size=(k, 2))
        durations = rng.integers(cfg.duration[0], cfg.duration[1] + 1, size=k)
        if cfg.batch:
            traj = self._propagate(tree.state[node], actions, int(durations.max()), stats)
        else:  # one candidate at a time, each for its own duration, padded to the longest
            traj = np.zeros((k, int(durations.max()) + 1, self.dim))
            for i in range(k):
                one = self._propagate(tree.state[node], actions[i:i + 1], int(durations[i]), stats)[0]
                traj[i, :len(one)] = one
                traj[i, len(one):] = one[-1]
        stats.candidates += k
        steps = np.arange(1, traj.shape[1])
        within = steps[None, :] <= durations[:, None]  # (K, d_max): the steps each candidate takes
        ok = self.problem.valid_positions(traj[:, 1:, :2]) | ~within
        if self.classifier is not None:
            d = traj.shape[1] - 1
            prob = self.classifier.prob(traj[:, :-1].reshape(k * d, -1), np.repeat(actions, d, axis=0))
            stats.classifier_calls += 1
            ok &= (prob.reshape(k, d) < self.problem.failure_threshold) | ~within
        valid = ok.all(axis=1)
        # Cut a candidate at its first step inside the goal disc.
        inside = self.problem.in_goal(traj[:, 1:, :2]) & within
        first = np.where(inside.any(axis=1), inside.argmax(axis=1) + 1, durations)
        durations = np.minimum(durations, first)
        if self.problem.obstacles and valid.any():  # a risk-aware cost widens the obstacles by its critic's error
            hist = np.repeat(tree.history[node][None], k, axis=0) if tree.history is not None else None
            margin = self.cost.inflation(np.repeat(tree.state[node][None], k, axis=0), actions, durations, hist)
            if margin is not None:
                stats.critic_calls += 1
                clear = obstacle_clearance(self.problem.obstacles, traj[:, 1:, :2])
                within = steps[None, :] <= durations[:, None]
                valid &= ((clear >= self.problem.clearance_mm + np.asarray(margin)[:, None]) | ~within).all(axis=1)
        stats.invalid_candidates += int((~valid).sum())
        end_gap = self._goal_gap(traj[np.arange(k), durations, :2])
        order = [int(i) for i in np.flatnonzero(valid)[np.argsort(end_gap[valid], kind="stable")]]
        return _Candidates(order[::-1], traj, actions, durations)  # pop() from the end takes the best

    def _select(self, tree: _Tree, index: _NearIndex, rng: np.random.Generator) -> int | None:
        active = np.flatnonzero(tree.active[:tree.n])
        if len(active) == 0:
            return None
        p = self.problem
        if rng.random() < self.config.goal_bias:
            r = p.goal_radius * np.sqrt(rng.random())
            a = rng.uniform(0.0, 2 * np.pi)
            xy = p.goal_center + r * np.array([np.cos(a), np.sin(a)])
        else:
            xy = p.workspace.sample(rng, 1)[0]
        sample = np.empty(self.dim)
        sample[:2] = xy
        if self.dim > 2:
            lo, hi = p.load_range
            sample[2:] = rng.uniform(lo, hi)
        point = sample * self._metric_weight
        near = index.within(point, self.config.selection_radius, tree.n)
        near = near[tree.active[near]]
        if len(near):
            return int(near[np.lexsort((near, tree.f[near]))[0]])
        d = np.linalg.norm(index.points[active] - point, axis=1)
        return int(active[np.argmin(d)])

    # ------------------------------------------------------------------ the loop
    def solve(self, seed: int | np.random.SeedSequence, iterations: int | None = None,
              time_limit_s: float | None = None) -> Plan:
        cfg = self.config
        iterations = iterations or cfg.iterations
        time_limit_s = time_limit_s if time_limit_s is not None else cfg.time_limit_s
        rng = np.random.default_rng(seed)
        stats = PlanStats()
        n_h = self.cost.n_history
        tree = _Tree(iterations + 1, self.dim, n_h)
        index = _NearIndex(np.zeros((iterations + 1, self.dim)))
        p = self.problem
        gap0 = float(self._goal_gap(p.start[:2]))
        root = tree.add(state=p.start, f=float(self.cost.heuristic(gap0)), goal_gap=gap0,
                        edge_states=p.start[None])
        index.points[root] = p.start * self._metric_weight
        cands: dict[int, _Candidates] = {}
        best, best_node = np.inf, -1
        greedy_next: int | None = None
        t0 = time.perf_counter()
        for it in range(iterations):
            if time_limit_s is not None and time.perf_counter() - t0 > time_limit_s:
                break
            stats.iterations = it + 1
            node = greedy_next if greedy_next is not None else self._select(tree, index, rng)
            greedy_next = None
            if node is None:
                break  # every node retired: the search space is exhausted under the bound
            c = cands.get(node)
            if c is None or not c.order:
                c = cands[node] = self._candidates(tree, node, rng, stats)
            if not c.order:
                continue
            k = c.order.pop()
            dur = int(c.durations[k])
            edge_states = c.states[k, :dur + 1]
            hist = tree.history[node][None] if n_h else None
            edge = float(self.cost.edge(tree.state[node][None], c.actions[k][None], np.array([dur]), hist,
                                        [edge_states])[0])
            stats.critic_calls += self._queries_critic
            edge_length = path_length_mm(edge_states)
            cost = float(self.cost.accumulate(tree.cost[node], edge,
                                              Branch(tree.depth[node], tree.steps[node], tree.length[node]),
                                              Branch(1, dur, edge_length)))
            end = edge_states[-1]
            gap = float(self._goal_gap(end[:2]))
            f = cost + float(self.cost.heuristic(gap))
            if f >= best:
                stats.pruned += 1
                continue
            values = dict(state=end, parent=node, action=c.actions[k], duration=dur, edge_cost=edge, cost=cost,
                          length=tree.length[node] + edge_length, depth=tree.depth[node] + 1,
                          steps=tree.steps[node] + dur, f=f, goal_gap=gap, edge_states=edge_states)
            if n_h:
                values["history"] = np.concatenate([tree.history[node], np.repeat(c.actions[k][None], dur, 0)])[-n_h:]
            child = tree.add(**values)
            index.points[child] = end * self._metric_weight
            if gap <= 0.0:  # inside the goal disc: a solution, never extended
                tree.active[child] = False
                stats.solutions += 1
                if cost < best:
                    best, best_node = cost, child
                    elapsed = time.perf_counter() - t0
                    if stats.iteration_to_first < 0:
                        stats.iteration_to_first, stats.time_to_first_s = it + 1, elapsed
                    stats.best_cost_trace.append((it + 1, elapsed, best, float(tree.length[child])))
                    if self.cost.monotone:
                        n = tree.n
                        tree.active[:n] &= tree.f[:n] < best
            elif cfg.greedy and gap < tree.goal_gap[node]:
                greedy_next = child
        stats.nodes = tree.n
        stats.plan_time_s = time.perf_counter() - t0
        return self._extract(tree, best_node, stats)

    def _extract(self, tree: _Tree, node: int, stats: PlanStats) -> Plan:
        if node < 0:
            empty = np.zeros((0, 2))
            return Plan("no_solution", self.problem.start[None].copy(), empty, empty, np.zeros(0, dtype=np.int64),
                        np.zeros(0), float("nan"), float("nan"), stats)
        chain = []
        while node > 0:
            chain.append(node)
            node = int(tree.parent[node])
        chain.reverse()
        states = [self.problem.start[None]] + [tree.edge_states[i][1:] for i in chain]
        seg_a = tree.action[chain].copy()
        seg_d = tree.duration[chain].copy()
        return Plan("solved", np.concatenate(states), np.repeat(seg_a, seg_d, axis=0), seg_a, seg_d,
                    tree.edge_cost[chain].copy(), float(tree.cost[chain[-1]]), float(tree.length[chain[-1]]), stats)
