"""A plugin module outside the package: one toy critic and one toy cost, each registered with its settings.

This is all it takes to add either (tests/test_registry.py imports it through BENCH_CRITIC_PLUGINS, as a user
would with ``bench-critic --plugin toy_components``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from bench_critic.config_base import PositiveFloat
from bench_critic.critics.context import CriticContext
from bench_critic.critics.registry import CRITICS, CriticOptions
from bench_critic.planning.interfaces import COSTS, Branch, CostConfig


class ToyOptions(CriticOptions):
    mm_per_step: PositiveFloat = 0.05


class StepCountCritic:
    """Predicts an error proportional to the number of steps an action is held (and nothing else)."""

    with_history = False
    target = "future"

    def __init__(self, mm_per_step: float):
        self.mm_per_step = mm_per_step

    def predict(self, queries: np.ndarray) -> np.ndarray:
        return self.mm_per_step * np.asarray(queries, float)[:, 6]


@CRITICS.register("TOY", config=ToyOptions, summary="toy: error proportional to the steps held")
def build_toy(ctx: CriticContext, options: ToyOptions) -> StepCountCritic:
    return StepCountCritic(options.mm_per_step)


class StepsConfig(CostConfig):
    name: Literal["toy_steps"] = "toy_steps"
    weight: PositiveFloat = 1.0


@COSTS.register("toy_steps", config=StepsConfig)
class StepsCost:
    """toy: minimize the number of control steps (monotone; heuristic 0)."""

    needs_critic = False
    monotone = True
    queries_per_edge = 0

    def __init__(self, config: StepsConfig, critic=None, n_history: int = 0):
        self.name, self.n_history, self.weight = "toy_steps", 0, config.weight

    def edge(self, states, actions, durations, histories, trajectories) -> np.ndarray:
        return self.weight * np.asarray(durations, float)

    def accumulate(self, parent_cost, edge_cost, parent: Branch, edge: Branch) -> np.ndarray:
        return np.asarray(parent_cost) + np.asarray(edge_cost)

    def heuristic(self, goal_distance) -> np.ndarray:
        return np.zeros_like(np.asarray(goal_distance, dtype=float))

    def inflation(self, states, actions, durations, histories) -> None:
        return None
