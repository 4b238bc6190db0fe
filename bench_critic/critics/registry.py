"""The critic registry and the contract every critic meets.

A critic predicts the transition model's rollout error for a batch of queries. Query layout
(critics/samples.py ``make_queries``): ``(x (4), u (2), n)`` -- 7 columns -- for a critic without history;
``with_history`` critics get the n_h past actions appended, oldest first (87 columns for n_h = 40).

A critic registers itself in its own module with a builder and, if it takes settings, their model::

    class ToyOptions(CriticOptions):
        scale: float = 1.0

    @CRITICS.register("TOY", config=ToyOptions)
    def build_toy(ctx: CriticContext, options: ToyOptions) -> Critic: ...   # ctx: critics/context.py

Its name then names a critic study column, a planning variant (the paper's moving-average cost on it) and
a ``critics.options.TOY`` section of a scenario, validated by ``ToyOptions``.

The built-in critics are registered here, by reference (:class:`~bench_critic.registry.Lazy`), with their settings
(critics/options.py): listing them or validating a scenario imports none of their code (torch, gpytorch); a
critic's module is imported when it is first built. This module imports neither the scenario's critics config
(which validates its options by this registry) nor what a builder is given (critics/context.py, which holds that
config).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from bench_critic.critics.options import (
    AuthorsOptions,
    BlockwiseInitOptions,
    CriticOptions,  # noqa: F401  (critics subclass it: ``from bench_critic.critics.registry import CriticOptions``)
    FutureTargetOptions,
    KernelNeighboursOptions,
    LocalGPOptions,
    RepairedOptions,
)
from bench_critic.registry import Lazy, Registry


@runtime_checkable
class Critic(Protocol):
    """Predicts the model's rollout error (mm) for each query row."""

    with_history: bool  # whether its queries carry the n_h past actions
    target: str  # what it predicts and is scored against: "future" or "future+history" (samples.TARGETS)

    def predict(self, queries: np.ndarray) -> np.ndarray: ...


# A builder: ``(ctx: CriticContext, options: CriticOptions | None) -> Critic`` (critics/context.py).
CRITICS: Registry[Callable[..., Critic]] = Registry("critic")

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
CRITICS.register("H-CRITIC-A", Lazy("bench_critic.critics.authors_gp:build_authors"), config=AuthorsOptions,
                 summary="the history critic as the authors' code runs it: K = 3 raw neighbours, a GP fitted per query")
CRITICS.register("EXACT-GP", Lazy("bench_critic.critics.exact_gp:build_exact"),
                 summary="one exact GP on a subsample, (x, u, n) and history")
CRITICS.register("ENSEMBLE", Lazy("bench_critic.critics.baselines:build_ensemble"),
                 summary="spread of the bootstrap ensemble's rollouts (self-uncertainty)")
CRITICS.register("MC-DROPOUT", Lazy("bench_critic.critics.baselines:build_mc_dropout"),
                 summary="spread of MC-dropout rollouts of the model (self-uncertainty)")

