"""The critic registry and the contract every critic meets.

A critic predicts the transition model's rollout error for a batch of queries. Query layout
(critics/samples.py ``make_queries``): ``(x (4), u (2), n)`` -- 7 columns -- for a critic without history;
``with_history`` critics get the n_h past actions appended, oldest first (87 columns for n_h = 40).

A critic registers itself in its own module with a builder and, if it takes settings, their model::

    class ToyOptions(CriticOptions):
        scale: float = 1.0

    @CRITICS.register("TOY", config=ToyOptions)
    def build_toy(ctx: CriticContext, options: ToyOptions) -> Critic: ...

Its name then names a critic study column, a planning variant (the paper's moving-average cost on it) and
a ``critics.options.TOY`` section of a scenario, validated by ``ToyOptions``.

The built-in critics are registered here, by reference (:class:`~bench_critic.registry.Lazy`), with their settings
(critics/options.py): listing them or validating a scenario imports none of their code (torch, gpytorch); a
critic's module is imported when it is first built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from bench_critic.critics.options import (
    BlockwiseInitOptions,
    CriticOptions,
    FutureTargetOptions,
    KernelNeighboursOptions,
    LocalGPOptions,
    RepairedOptions,
)
from bench_critic.registry import Lazy, Registry

if TYPE_CHECKING:  # the config validates options by this registry: no import back at run time
    from bench_critic.critics.config import CriticsConfig
    from bench_critic.critics.samples import CriticSamples


@runtime_checkable
class Critic(Protocol):
    """Predicts the model's rollout error (mm) for each query row."""

    with_history: bool  # whether its queries carry the n_h past actions
    target: str  # what it predicts and is scored against: "future" or "future+history" (samples.TARGETS)

    def predict(self, queries: np.ndarray) -> np.ndarray: ...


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


CRITICS: Registry[CriticBuilder] = Registry("critic")

_LOCAL_GP = "bench_critic.critics.local_gp"
CRITICS.register("CRITIC", Lazy(f"{_LOCAL_GP}:build_critic"), config=LocalGPOptions,
                 summary="local GP on (x, u, n) (the paper's CRITIC)")
CRITICS.register("H-CRITIC", Lazy(f"{_LOCAL_GP}:build_h_critic"), config=LocalGPOptions,
                 summary="local GP on (x, u, n) and the n_h past actions (the paper's H-CRITIC)")
CRITICS.register("H-CRITIC-R", Lazy(f"{_LOCAL_GP}:build_h_critic_repaired"), config=RepairedOptions,
                 summary="the H-CRITIC repaired: neighbours in the kernel's metric, block-wise start, future target")
# Each repair alone, for the ablation that tells which of them matters (scenarios/critic_repairs.yaml).
for _name, _options, _what in (("H-CRITIC+KNN", KernelNeighboursOptions, "neighbours in the kernel's metric"),
                               ("H-CRITIC+INIT", BlockwiseInitOptions, "block-wise lengthscale start"),
                               ("H-CRITIC+FUT", FutureTargetOptions, "future-only target")):
    CRITICS.register(_name, Lazy(f"{_LOCAL_GP}:build_h_critic_repaired"), config=_options,
                     summary=f"the H-CRITIC with one repair: {_what}")
CRITICS.register("EXACT-GP", Lazy("bench_critic.critics.exact_gp:build_exact"),
                 summary="one exact GP on a subsample, (x, u, n) and history")
CRITICS.register("ENSEMBLE", Lazy("bench_critic.critics.baselines:build_ensemble"),
                 summary="spread of the bootstrap ensemble's rollouts (self-uncertainty)")
CRITICS.register("MC-DROPOUT", Lazy("bench_critic.critics.baselines:build_mc_dropout"),
                 summary="spread of MC-dropout rollouts of the model (self-uncertainty)")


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
