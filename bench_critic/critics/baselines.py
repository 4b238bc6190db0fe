"""Self-uncertainty baselines: the transition model's own spread as its error estimate.

A query (x, u, n) is answered by rolling the model out from x with u held for n steps (as a planner's
edge does) several times -- the ensemble's members, or MC-dropout passes -- and returning the RMS over
the steps of the spread of the predicted positions (mm). No data beyond the model's own: this is the
confidence the paper argues cannot be trusted as well as an independent critic.
"""

from __future__ import annotations

import numpy as np

from bench_critic.critics.context import CriticContext
from bench_critic.models.transition import TransitionModel


def _spread(rollouts: np.ndarray) -> np.ndarray:
    """(R, B, T+1, 4) rollouts -> (B,) RMS over steps of the positions' spread across the R rollouts."""
    pos = rollouts[..., :2]
    var = pos.var(axis=0).sum(axis=-1)  # (B, T+1): total positional variance at each step
    return np.sqrt(var[:, 1:].mean(axis=1)) if var.shape[1] > 1 else np.zeros(var.shape[0])


def _group_by_steps(queries: np.ndarray, fn) -> np.ndarray:
    """Run ``fn(states, actions_held (b, n, 2))`` per distinct step count n and reassemble."""
    q = np.asarray(queries, float)
    steps = np.rint(q[:, 6]).astype(int)
    out = np.empty(len(q))
    for n in np.unique(steps):
        idx = np.flatnonzero(steps == n)
        held = np.repeat(q[idx, None, 4:6], max(int(n), 1), axis=1)
        out[idx] = fn(q[idx, :4], held)
    return out


class EnsembleSpread:
    """ENSEMBLE: disagreement of the bootstrapped members over the n-step rollout."""

    with_history = False
    target = "future"

    def __init__(self, ensemble: TransitionModel):
        if ensemble.members < 2:
            raise ValueError("the ENSEMBLE baseline needs an ensemble of at least 2 members")
        self.model = ensemble

    def predict(self, queries) -> np.ndarray:
        return _group_by_steps(queries, lambda s, a: _spread(self.model.rollout_members(s, a)))


class MCDropoutSpread:
    """MC-DROPOUT: spread of ``passes`` rollouts with dropout on (seeded)."""

    with_history = False
    target = "future"

    def __init__(self, model: TransitionModel, passes: int, seed: int):
        self.model, self.passes, self.seed = model, passes, seed

    def predict(self, queries) -> np.ndarray:
        return _group_by_steps(queries, lambda s, a: _spread(self.model.mc_rollout(s, a, self.passes, self.seed)))


def build_ensemble(ctx: CriticContext, options=None) -> EnsembleSpread:
    return EnsembleSpread(ctx.ensemble())


def build_mc_dropout(ctx: CriticContext, options=None) -> MCDropoutSpread:
    return MCDropoutSpread(ctx.model, ctx.mc_passes, ctx.seed)
