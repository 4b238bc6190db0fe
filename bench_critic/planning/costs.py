"""The built-in costs (registered in planning/interfaces.py's ``COSTS``): path length, the paper's moving
average of a critic's predicted error, and the variants beyond the paper that issue #11 measures.

Every critic cost queries its critic per new edge with (x, u, n) and, for critics that take it, the n_h actions
that led to x along the tree branch; the edge's value is the predicted error of the model's prediction over the
edge (paper eq. 1), never below 0. They differ in how a branch's edge values fold into a node's cost:

========================  ===================================================  =========  ====================
cost                      node cost                                            monotone   heuristic
========================  ===================================================  =========  ====================
``path_length``           sum of edge lengths (mm) -- STANDARD                 yes        distance to the goal
``moving_average``        mean of edge errors (paper eq. 2)                    no         0 (the paper's)
``duration_weighted``     mean of edge errors weighted by their steps          no         0
``accumulated``           sum of edge errors (mm x edges)                      yes        0 (a lower bound)
``average_plus_length``   moving average + ``weight_per_mm`` x path length     no         weight x distance
``risk_aware_length``     path length, obstacles inflated by the critic        yes        distance to the goal
``length_plus_critic``    path length + ``multiplier`` x sum of edge errors    yes        distance to the goal
========================  ===================================================  =========  ====================

The moving average and its weighted form are not monotone along a branch (a cheap edge lowers them), so the
planner's branch and bound over them is the paper's practice, not a guarantee of optimality. A branch of many
short edges looks cheap to the moving average (each edge's predicted error grows with its step count); the
duration-weighted mean removes that bias, the accumulated error charges every edge, and the length term makes
detours pay. ``risk_aware_length`` is a chance-constraint use of competency: a candidate edge is invalid where
its positions come closer to an obstacle than the clearance plus ``kappa`` times the critic's predicted error of
that edge, and path length is minimized among the edges that stay clear. ``length_plus_critic`` is the authors'
own use of the critic as their public launch script sets it up (``andrewkimmel/beliefspaceplanning``,
``collect_data/src/run_comparisons_critic.py``: ``use_critic_cost`` with ``critic_cost_multiplier`` 10): the
critic's predicted error added to the path length with a multiplier. How their C++ planner added it is not
public; we assume once per edge, summed along the branch (so the cost stays monotone).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from bench_critic.critics.samples import make_queries
from bench_critic.planning.interfaces import COSTS, Branch, CostConfig


def path_length_mm(states: np.ndarray) -> float:
    """Length (mm) of the polyline through the positions of ``states`` (T + 1, D)."""
    return float(np.linalg.norm(np.diff(np.asarray(states)[:, :2], axis=0), axis=1).sum())


def _zero(goal_distance) -> np.ndarray:
    return np.zeros_like(np.asarray(goal_distance, dtype=float))


def _distance(goal_distance) -> np.ndarray:
    """Straight-line distance to the goal disc: ``goal_distance`` is already to its edge (0 inside)."""
    return np.maximum(np.asarray(goal_distance, dtype=float), 0.0)


class PathLengthConfig(CostConfig):
    name: Literal["path_length"] = "path_length"


class MovingAverageConfig(CostConfig):
    name: Literal["moving_average"] = "moving_average"


class DurationWeightedConfig(CostConfig):
    name: Literal["duration_weighted"] = "duration_weighted"


class AccumulatedConfig(CostConfig):
    name: Literal["accumulated"] = "accumulated"


class AveragePlusLengthConfig(CostConfig):
    name: Literal["average_plus_length"] = "average_plus_length"
    # mm of predicted error per mm of path: 0.02 makes a 50 mm path cost as much as 1 mm of average error.
    weight_per_mm: float = Field(0.02, ge=0)


class LengthPlusCriticConfig(CostConfig):
    name: Literal["length_plus_critic"] = "length_plus_critic"
    # mm of path per mm of predicted edge error (the authors' launch script: 10; they also tried 40).
    multiplier: float = Field(10.0, ge=0)


class RiskAwareLengthConfig(CostConfig):
    name: Literal["risk_aware_length"] = "risk_aware_length"
    # The obstacle inflation per mm of predicted error (2: about a 2-sigma margin if the error were Gaussian).
    kappa: float = Field(2.0, ge=0)


class _Base:
    needs_critic = False
    monotone = True
    n_history = 0
    queries_per_edge = 0

    def inflation(self, states, actions, durations, histories) -> np.ndarray | None:
        """Extra obstacle clearance (mm) per candidate edge; None: none."""
        return None


@COSTS.register("path_length", config=PathLengthConfig)
class PathLength(_Base):
    """Minimize the planned path's length (mm); monotone, admissible heuristic (the STANDARD variant)."""

    name = "path_length"

    def __init__(self, config: PathLengthConfig | None = None, critic=None, n_history: int = 0):
        pass

    def edge(self, states, actions, durations, histories, trajectories: list[np.ndarray]) -> np.ndarray:
        return np.array([path_length_mm(t) for t in trajectories])

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        return np.asarray(parent_cost) + np.asarray(edge_cost)

    def heuristic(self, goal_distance) -> np.ndarray:
        return _distance(goal_distance)


class CriticEdges(_Base):
    """Edge values from a critic: its predicted error over each edge (never below 0), history where it takes it."""

    needs_critic = True
    queries_per_edge = 1

    def __init__(self, config: CostConfig | None, critic, n_history: int):
        self.config = config
        self.critic = critic
        self.n_history = n_history if critic.with_history else 0

    def predict(self, states, actions, durations, histories) -> np.ndarray:
        q = make_queries(states, actions, durations, histories if self.n_history else None)
        return np.maximum(np.asarray(self.critic.predict(q), dtype=float), 0.0)

    def edge(self, states, actions, durations, histories, trajectories) -> np.ndarray:
        return self.predict(states, actions, durations, histories)

    def heuristic(self, goal_distance) -> np.ndarray:
        return _zero(goal_distance)


@COSTS.register("moving_average", config=MovingAverageConfig)
class MovingAverage(CriticEdges):
    """The paper's cost: the cumulative moving average of the critic's predicted edge errors (mm); heuristic 0."""

    name = "moving_average"
    monotone = False

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        c = np.asarray(parent_cost, dtype=float)
        return c + (np.asarray(edge_cost) - c) / (np.asarray(parent.depth) + 1.0)


@COSTS.register("duration_weighted", config=DurationWeightedConfig)
class DurationWeighted(CriticEdges):
    """The mean of the critic's predicted edge errors weighted by each edge's steps (mm); heuristic 0."""

    name = "duration_weighted"
    monotone = False

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        s0, s1 = np.asarray(parent.steps, dtype=float), np.asarray(edge.steps, dtype=float)
        return (np.asarray(parent_cost, dtype=float) * s0 + np.asarray(edge_cost) * s1) / (s0 + s1)


@COSTS.register("accumulated", config=AccumulatedConfig)
class Accumulated(CriticEdges):
    """The sum of the critic's predicted edge errors: monotone, so branch and bound keeps optimality (heuristic 0)."""

    name = "accumulated"
    monotone = True

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        return np.asarray(parent_cost, dtype=float) + np.asarray(edge_cost)


@COSTS.register("average_plus_length", config=AveragePlusLengthConfig)
class AveragePlusLength(CriticEdges):
    """The moving average of predicted edge errors plus ``weight_per_mm`` x the path length; heuristic: the
    length term's share of the straight-line distance to the goal."""

    name = "average_plus_length"
    monotone = False

    def __init__(self, config: AveragePlusLengthConfig, critic, n_history: int):
        super().__init__(config, critic, n_history)
        self.weight = config.weight_per_mm

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        length0 = np.asarray(parent.length_mm, dtype=float)
        mean0 = np.asarray(parent_cost, dtype=float) - self.weight * length0
        mean = mean0 + (np.asarray(edge_cost) - mean0) / (np.asarray(parent.depth) + 1.0)
        return mean + self.weight * (length0 + np.asarray(edge.length_mm, dtype=float))

    def heuristic(self, goal_distance) -> np.ndarray:
        return self.weight * _distance(goal_distance)


@COSTS.register("risk_aware_length", config=RiskAwareLengthConfig)
class RiskAwareLength(CriticEdges):
    """Path length among edges whose positions keep the clearance plus ``kappa`` x the critic's predicted error
    from every obstacle (a chance-constraint use of competency)."""

    name = "risk_aware_length"
    monotone = True
    queries_per_edge = 0  # the critic is asked once per candidate set (``inflation``), not per edge

    def __init__(self, config: RiskAwareLengthConfig, critic, n_history: int):
        super().__init__(config, critic, n_history)
        self.kappa = config.kappa

    def inflation(self, states, actions, durations, histories) -> np.ndarray:
        return self.kappa * self.predict(states, actions, durations, histories)

    def edge(self, states, actions, durations, histories, trajectories) -> np.ndarray:
        return np.array([path_length_mm(t) for t in trajectories])

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        return np.asarray(parent_cost) + np.asarray(edge_cost)

    def heuristic(self, goal_distance) -> np.ndarray:
        return _distance(goal_distance)


@COSTS.register("length_plus_critic", config=LengthPlusCriticConfig)
class LengthPlusCritic(CriticEdges):
    """Path length plus ``multiplier`` x the sum of the critic's predicted edge errors (mm): the authors' critic
    cost. Monotone; the distance to the goal is an admissible heuristic (the critic term is never negative)."""

    name = "length_plus_critic"
    monotone = True

    def __init__(self, config: LengthPlusCriticConfig, critic, n_history: int):
        super().__init__(config, critic, n_history)
        self.multiplier = config.multiplier

    def edge(self, states, actions, durations, histories, trajectories) -> np.ndarray:
        errors = self.predict(states, actions, durations, histories)
        return np.array([path_length_mm(t) for t in trajectories]) + self.multiplier * errors

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        return np.asarray(parent_cost, dtype=float) + np.asarray(edge_cost)

    def heuristic(self, goal_distance) -> np.ndarray:
        return _distance(goal_distance)

