"""The tree planner's storage and checks: growable node arrays, the nearness index over them, the candidates
drawn per node, a screened obstacle-clearance test and the batched calls a search makes -- each laid out so a
round of batched expansion (planning/planner.py) reads and writes them for many nodes at once."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from bench_critic.planning.geometry import Circle, Obstacle, Polygon, obstacle_clearance

if TYPE_CHECKING:  # imported by the first search: describing the planners (the registry) needs no scipy
    from scipy.spatial import cKDTree

# What the screen's bound gives away to rounding (mm): far above the error of distances of a few hundred mm.
_SCREEN_SLACK_MM = 1e-6


# The kinds of call a search asks for (in the order a round asks for them).
ROLLOUT, POSITIONS, PROB, INFLATION, EDGE, SYNC = "rollout", "positions", "prob", "inflation", "edge", "sync"


@dataclass
class Call:
    """A batched call a search (``Planner.search``) asks for: ``kind``, the object that answers it and its
    arguments, one row per candidate or edge. ``run`` makes it as a lone search does:

    - ``ROLLOUT``: ``dynamics.rollout(starts, actions held for steps)`` of (starts (K, D), actions (K, 2), steps);
    - ``POSITIONS``: ``check(xy)``, whether each position is valid (the target: the planner's check, ``group``
      its problem: the checks of searches on one problem give the same answers);
    - ``PROB``: ``classifier.prob(states, actions)``;
    - ``INFLATION``, ``EDGE``: the cost's ``inflation`` / ``edge`` of (states, actions, durations, histories[,
      trajectories]);
    - ``SYNC``: nothing (the end of a round: where searches in lockstep wait for each other).
    """

    kind: str
    target: Any
    args: tuple
    group: Any = None  # calls of a kind with equal groups may be answered together (None: the same target)

    @property
    def key(self) -> tuple:
        return self.kind, id(self.target) if self.group is None else self.group

    def run(self) -> Any:
        return _RUN[self.kind](self.target, *self.args)


def _rollout(dynamics, starts: np.ndarray, actions: np.ndarray, steps: int) -> np.ndarray:
    return dynamics.rollout(starts, np.repeat(actions[:, None, :], steps, axis=1))


_RUN = {ROLLOUT: _rollout, POSITIONS: lambda check, xy: check(xy), PROB: lambda classifier, *a: classifier.prob(*a),
        INFLATION: lambda cost, *a: cost.inflation(*a), EDGE: lambda cost, *a: cost.edge(*a),
        SYNC: lambda _, *a: None}


@dataclass
class PlanStats:
    iterations: int = 0  # node expansions
    rounds: int = 0  # rounds of batched expansion (= iterations with nodes_per_iteration = 1)
    nodes: int = 0
    model_calls: int = 0  # batched network steps
    model_transitions: int = 0
    classifier_calls: int = 0
    critic_calls: int = 0  # batched critic calls (edge costs and obstacle inflation)
    critic_queries: int = 0  # the (x, u, n) queries they asked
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


@dataclass(frozen=True)
class TreeNodes:
    """The search tree a plan came from: each node's position, its parent (-1 for the root) and its cost-to-come."""

    xy: np.ndarray  # (N, 2) mm
    parent: np.ndarray  # (N,) int64
    cost: np.ndarray  # (N,)



class Tree:
    """Growable node arrays (capacity = iterations + 1: a node expansion adds at most one node)."""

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


class NearIndex:
    """Nearest-node queries: a kd-tree over the nodes, rebuilt as the tree grows, plus a brute-force tail."""

    def __init__(self, points: np.ndarray):
        self.points = points
        self.tree: cKDTree | None = None
        self.built = 0

    def _refresh(self, n: int) -> None:
        if n - self.built > max(128, self.built // 4):
            from scipy.spatial import cKDTree

            self.tree = cKDTree(self.points[:n])
            self.built = n

    def within(self, points: np.ndarray, radius: float, n: int) -> list[np.ndarray]:
        """The nodes (among the first ``n``) within ``radius`` of each of ``points`` (m, D), one array each."""
        self._refresh(n)
        balls = self.tree.query_ball_point(points, radius) if self.tree is not None else None
        tail = np.arange(self.built, n)
        near_tail = None
        if len(tail):
            near_tail = np.linalg.norm(self.points[tail][None] - points[:, None], axis=-1) <= radius  # (m, T)
        out = []
        for i in range(len(points)):
            parts = []
            if balls is not None:
                parts.append(np.asarray(balls[i], dtype=np.int64))
            if near_tail is not None:
                parts.append(tail[near_tail[i]])
            out.append(np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64))
        return out


@dataclass
class Candidates:
    """A node's candidate edges, best last in ``order`` (pop() takes the best valid one left)."""

    order: list[int]
    states: np.ndarray  # (K, d_max + 1, D)
    actions: np.ndarray  # (K, 2)
    durations: np.ndarray  # (K,)


def rank_candidates(nodes: list[int], k: int, valid: np.ndarray, end_gap: np.ndarray, traj: np.ndarray,
                    actions: np.ndarray, durations: np.ndarray) -> dict[int, Candidates]:
    """Each node's block of ``k`` consecutive candidates: its valid ones ordered by how close their end comes to
    the goal (ties in drawing order)."""
    out = {}
    for j, node in enumerate(nodes):
        sl = slice(j * k, (j + 1) * k)
        ok = valid[sl]
        order = [int(i) for i in np.flatnonzero(ok)[np.argsort(end_gap[sl][ok], kind="stable")]]
        out[node] = Candidates(order[::-1], traj[sl], actions[sl], durations[sl])
    return out


class ClearanceScreen:
    """``obstacle_clearance(obstacles, xy) >= threshold``, the same answer computed cheaply: a point whose distance
    from each obstacle's bounding circle already reaches the threshold is clear (the signed distance to a shape
    inside a circle is never below the signed distance to the circle), and only the others get the exact
    distance (a polygon's costs a distance to each of its edges)."""

    def __init__(self, obstacles: list[Obstacle]):
        self.obstacles = list(obstacles)
        bounds = [self._bounding_circle(ob) for ob in self.obstacles]
        self.screened = all(b is not None for b in bounds)
        self.centres = np.array([b[0] for b in bounds]) if self.screened and bounds else np.zeros((0, 2))
        self.radii = np.array([b[1] for b in bounds]) if self.screened and bounds else np.zeros(0)

    @staticmethod
    def _bounding_circle(ob: Obstacle) -> tuple[np.ndarray, float] | None:
        if isinstance(ob, Circle):
            return np.asarray(ob.center, dtype=float), float(ob.radius)
        if isinstance(ob, Polygon):  # near the smallest enclosing circle: Badoiu & Clarkson's iteration
            v = ob.vertices
            c = v.mean(axis=0)
            for i in range(1, 300):
                c = c + (v[np.argmax(np.linalg.norm(v - c, axis=1))] - c) / (i + 1)
            return c, float(np.linalg.norm(v - c, axis=1).max())  # encloses every vertex, whatever the centre
        return None  # an obstacle of another shape: always the exact distance

    def at_least(self, xy: np.ndarray, threshold) -> np.ndarray:
        """(N,) whether each of the positions ``xy`` (N, 2) keeps ``threshold`` (scalar or (N,)) from every obstacle."""
        thr = np.broadcast_to(np.asarray(threshold, dtype=float), (len(xy),))
        if not self.obstacles:
            return np.inf >= thr
        hard = np.ones(len(xy), dtype=bool)
        if self.screened and len(xy):
            gap = np.linalg.norm(xy[:, None, :] - self.centres[None], axis=-1) - self.radii
            hard = ~(gap.min(axis=1) - _SCREEN_SLACK_MM >= thr)  # NaN positions or thresholds: the exact test
        out = ~hard
        if hard.any():
            out[hard] = obstacle_clearance(self.obstacles, xy[hard]) >= thr[hard]
        return out
