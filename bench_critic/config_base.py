"""The neutral base of every config model, the constrained number types the config sections share, the error a
validator raises about one field, and the merge of nested config mappings.

Every section of a scenario (hand, data, models, critics, planning, studies) builds on these, so no config
module has to import another stage's package for them.
"""

from __future__ import annotations

import copy
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

# Every count a scenario gives is bounded, so a typo of a few digits is an error at validation instead of a run
# that never ends: ten million of anything (episodes, steps, samples, iterations, seeds, rollouts) is far
# beyond what a study on one machine or a small Ray cluster finishes (the paper profile collects 5,200 episodes).
MAX_COUNT = 10_000_000
# Root seeds are 32-bit: what every consumer (numpy, torch, PyBullet's own draws) takes without folding.
MAX_SEED = 2**32 - 1
PositiveInt = Annotated[int, Field(gt=0, le=MAX_COUNT)]
NonNegativeInt = Annotated[int, Field(ge=0, le=MAX_COUNT)]
PositiveFloat = Annotated[float, Field(gt=0)]
Fraction = Annotated[float, Field(ge=0, lt=1)]


class Strict(BaseModel):
    """Base of every config model: unknown keys are rejected, every float is finite (NaN and infinity are
    errors), instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class FieldError(ValueError):
    """A model validator's error about one of the model's fields (``field``, a dotted path below the model): the
    scenario's messages show it under that field instead of under the whole model (``(top level)``)."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = tuple(field.split("."))


def deep_merge(base: dict, override: dict) -> dict:
    """``override`` merged into a copy of ``base``: mappings merge key by key, anything else replaces."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
