"""Random-action schedules for data collection: piecewise-constant actions held for random durations."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from bench_critic.config_base import Fraction, PositiveInt, Strict

StepCount = PositiveInt


class PolicyConfig(Strict):
    """How random actions are drawn (the original collection's shape, HAND_NOTES.md).

    Each segment holds one action: for ``hold_steps`` steps mostly, for ``long_hold_steps`` with
    probability ``long_hold_prob``. With probability ``bias_prob`` the action closes or opens both
    fingers (each component of one sign, magnitude in [``bias_min``, 1]); otherwise it is uniform in
    [-1, 1]^2.
    """

    hold_steps: tuple[StepCount, StepCount] = (5, 30)
    long_hold_prob: Fraction = 0.05
    long_hold_steps: tuple[StepCount, StepCount] = (30, 150)
    bias_prob: Fraction = 0.2
    bias_min: Annotated[float, Field(ge=0, le=1)] = 0.2

    @model_validator(mode="after")
    def _ordered(self) -> PolicyConfig:
        for name in ("hold_steps", "long_hold_steps"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name} must be (low, high) with low <= high, got ({lo}, {hi})")
        return self


def random_actions(config: PolicyConfig, n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """Draw an (n_steps, 2) piecewise-constant action sequence."""
    out = np.empty((n_steps, 2))
    t = 0
    while t < n_steps:
        lo, hi = config.long_hold_steps if rng.random() < config.long_hold_prob else config.hold_steps
        hold = int(rng.integers(lo, hi + 1))
        if rng.random() < config.bias_prob:
            sign = 1.0 if rng.random() < 0.5 else -1.0
            action = sign * rng.uniform(config.bias_min, 1.0, size=2)
        else:
            action = rng.uniform(-1.0, 1.0, size=2)
        out[t : t + hold] = action
        t += hold
    return out
