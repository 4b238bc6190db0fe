"""What a critic's builder is given (:class:`CriticContext`) and a registered critic built by name (``make_critic``).

Apart from the registry (critics/registry.py) because the context holds the scenario's critics config, and that
config validates its options by the registry: the registry imports neither.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from bench_critic.critics.config import CriticsConfig
from bench_critic.critics.options import CriticOptions
from bench_critic.critics.registry import CRITICS, Critic
from bench_critic.critics.samples import CriticSamples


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
