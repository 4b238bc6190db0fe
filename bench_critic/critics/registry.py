"""The critic registry and the contract every critic meets.

A critic predicts the transition model's rollout error for a batch of queries. Query layout
(critics/algorithm1.py ``make_queries``): ``(x (4), u (2), n)`` -- 7 columns -- for a critic without history;
``with_history`` critics get the n_h past actions appended, oldest first (87 columns for n_h = 40).

A critic registers itself in its own module with a builder and, if it takes settings, their model::

    class ToyOptions(CriticOptions):
        scale: float = 1.0

    @CRITICS.register("TOY", config=ToyOptions)
    def build_toy(ctx: CriticContext, options: ToyOptions) -> Critic: ...

Its name then names a critic study column, a planning variant (the paper's moving-average cost on it) and
a ``critics.options.TOY`` section of a scenario, validated by ``ToyOptions``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from bench_critic.config_base import Strict
from bench_critic.registry import Registry

if TYPE_CHECKING:  # the config validates options by this registry: no import back at run time
    from bench_critic.critics.algorithm1 import CriticSamples
    from bench_critic.critics.config import CriticsConfig


@runtime_checkable
class Critic(Protocol):
    """Predicts the model's rollout error (mm) for each query row."""

    with_history: bool  # whether its queries carry the n_h past actions
    target: str  # what it predicts and is scored against: "future" or "future+history" (algorithm1.TARGETS)

    def predict(self, queries: np.ndarray) -> np.ndarray: ...


class CriticOptions(Strict):
    """Settings of one registered critic (``critics.options.<NAME>`` in a scenario)."""

    name: str


@dataclass
class CriticContext:
    """What a builder may use: the critic's training samples, settings, seed and the models."""

    samples: CriticSamples
    config: CriticsConfig
    seed: int
    model: object  # the TransitionModel the critic judges
    ensemble: Callable[[], object]  # builds (or loads) the bootstrap ensemble, only if a critic asks
    mc_passes: int


class CriticBuilder(Protocol):
    def __call__(self, ctx: CriticContext, options: CriticOptions | None) -> Critic: ...


CRITICS: Registry[CriticBuilder] = Registry(
    "critic", builtins=("bench_critic.critics.local_gp", "bench_critic.critics.exact_gp",
                        "bench_critic.critics.baselines"))


def make_critic(name: str, ctx: CriticContext) -> Critic:
    """The critic registered as ``name``, built from ``ctx`` with its ``critics.options`` (or its defaults)."""
    entry = CRITICS.entry(name)
    options = ctx.config.options.get(name)
    if options is None and entry.config is not None:
        options = entry.config(name=name)
    critic = entry.obj(ctx, options)
    if not isinstance(critic, Critic):
        raise TypeError(f"critic {name!r} ({entry.module}): its builder returned {type(critic).__name__}, which has "
                        f"not predict(queries), with_history and target")
    return critic
