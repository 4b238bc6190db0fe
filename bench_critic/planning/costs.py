"""Planning costs, registered by variant name: path length (STANDARD) or a critic's predicted error.

A cost gives each new edge a value (``edge``), folds it into the node's cost (``accumulate``) and bounds
the cost-to-go from below (``heuristic``).

* STANDARD: the edge's path length in the plane (mm), summed; heuristic = straight-line distance to the
  goal disc (admissible).
* CRITIC, H-CRITIC, EXACT-GP, ENSEMBLE, MC-DROPOUT: the edge's cost is the critic's predicted error of
  the model's prediction over the edge (paper eq. 1), queried with (x, u, n) and, for critics that take
  it, the n_h actions that led to x along the tree branch; the node's cost is the cumulative moving
  average of the edge costs along its branch (eq. 2); heuristic = 0, as in the paper.

The moving average is not monotone along a branch (a cheap edge lowers it), so the planner's branch and
bound over it is the paper's practice, not a guarantee of optimality; path length is monotone.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bench_critic.critics.algorithm1 import make_queries


def path_length_mm(states: np.ndarray) -> float:
    """Length (mm) of the polyline through the positions of ``states`` (T + 1, D)."""
    return float(np.linalg.norm(np.diff(np.asarray(states)[:, :2], axis=0), axis=1).sum())


class PathLength:
    """STANDARD: minimize the planned path's length (mm)."""

    name = "STANDARD"
    n_history = 0
    monotone = True

    def edge(self, states, actions, durations, histories, trajectories: list[np.ndarray]) -> np.ndarray:
        return np.array([path_length_mm(t) for t in trajectories])

    def accumulate(self, parent_cost, edge_cost, parent_depth) -> np.ndarray:
        return np.asarray(parent_cost) + np.asarray(edge_cost)

    def heuristic(self, goal_distance) -> np.ndarray:
        """Straight-line distance to the goal disc: ``goal_distance`` is to its centre, minus its radius."""
        return np.maximum(np.asarray(goal_distance), 0.0)


class CriticCost:
    """Minimize the cumulative moving average of ``critic``'s predicted edge errors (mm)."""

    monotone = False

    def __init__(self, name: str, critic, n_history: int):
        self.name = name
        self.critic = critic
        self.n_history = n_history if getattr(critic, "with_history", False) else 0

    def edge(self, states, actions, durations, histories, trajectories) -> np.ndarray:
        q = make_queries(states, actions, durations, histories if self.n_history else None)
        return np.maximum(np.asarray(self.critic.predict(q), dtype=float), 0.0)

    def accumulate(self, parent_cost, edge_cost, parent_depth) -> np.ndarray:
        c = np.asarray(parent_cost, dtype=float)
        return c + (np.asarray(edge_cost) - c) / (np.asarray(parent_depth) + 1.0)

    def heuristic(self, goal_distance) -> np.ndarray:
        return np.zeros_like(np.asarray(goal_distance, dtype=float))


COSTS: dict[str, Callable[..., object]] = {
    "STANDARD": lambda critic=None, n_history=0: PathLength(),
    **{name: (lambda critic, n_history, _n=name: CriticCost(_n, critic, n_history))
       for name in ("CRITIC", "H-CRITIC", "EXACT-GP", "ENSEMBLE", "MC-DROPOUT")},
}


def make_cost(variant: str, critic=None, n_history: int = 0):
    """The cost of planning ``variant``; every variant but STANDARD needs its critic."""
    try:
        builder = COSTS[variant]
    except KeyError:
        raise ValueError(f"unknown planning variant {variant!r}; expected one of {', '.join(COSTS)}") from None
    if variant != "STANDARD" and critic is None:
        raise ValueError(f"the {variant} cost needs its critic")
    return builder(critic=critic, n_history=n_history)
