"""The critic registry: variant names as scenarios and tables spell them, each with its builder.

Every critic answers ``predict(queries) -> errors`` for a batch of queries; ``with_history`` says
whether its queries carry the n_h past actions (87-D for n_h = 40) or not (7-D).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bench_critic.critics.algorithm1 import CriticSamples
from bench_critic.critics.baselines import EnsembleSpread, MCDropoutSpread
from bench_critic.critics.config import CRITIC_NAMES, CriticsConfig
from bench_critic.critics.gp import ExactGPCritic, InputScaler, LocalGP, fit_hyperparameters
from bench_critic.models.transition import TransitionModel


@dataclass
class CriticContext:
    """What a builder may use: the critic's training samples, settings, seed and the models."""

    samples: CriticSamples
    config: CriticsConfig
    seed: int
    model: TransitionModel
    ensemble: Callable[[], TransitionModel]
    mc_passes: int


class GPCritic:
    """A GP critic (local or exact) on CRITIC or H-CRITIC queries."""

    def __init__(self, gp, with_history: bool):
        self.gp = gp
        self.with_history = with_history

    def predict(self, queries) -> np.ndarray:
        return self.gp.predict(queries)[0]

    def predict_with_variance(self, queries) -> tuple[np.ndarray, np.ndarray]:
        return self.gp.predict(queries)


def _local(ctx: CriticContext, with_history: bool) -> GPCritic:
    x = ctx.samples.queries(with_history)
    e = ctx.samples.targets(with_history)
    scaler = InputScaler.fit(x)
    hyper = fit_hyperparameters(x, e, ctx.config.hyper_subsample, ctx.seed, scaler=scaler)
    return GPCritic(LocalGP(x, e, ctx.config.k, hyper, scaler), with_history)


def _exact(ctx: CriticContext) -> GPCritic:
    x, e = ctx.samples.queries(True), ctx.samples.targets(True)
    return GPCritic(ExactGPCritic(x, e, ctx.config.exact_gp_points, ctx.seed), True)


CRITICS: dict[str, Callable[[CriticContext], object]] = {
    "CRITIC": lambda ctx: _local(ctx, with_history=False),
    "H-CRITIC": lambda ctx: _local(ctx, with_history=True),
    "EXACT-GP": _exact,
    "ENSEMBLE": lambda ctx: EnsembleSpread(ctx.ensemble()),
    "MC-DROPOUT": lambda ctx: MCDropoutSpread(ctx.model, ctx.mc_passes, ctx.seed),
}


assert tuple(CRITICS) == CRITIC_NAMES, "the registry and the schema's list of critics must agree"


def make_critic(name: str, ctx: CriticContext):
    """The critic registered as ``name``, built from ``ctx``."""
    try:
        builder = CRITICS[name]
    except KeyError:
        raise ValueError(f"unknown critic {name!r}; expected one of {', '.join(CRITICS)}") from None
    return builder(ctx)
