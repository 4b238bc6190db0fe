"""Scenario sections read by particular experiment kinds."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from bench_critic.hand.params import Strict

# Every kind `bench-critic run` knows; each has one module in this package (see REGISTRY there).
KINDS = Literal["collect", "model_data_sweep"]


class ModelSweepConfig(Strict):
    """The data-size study (paper Fig. 2a): train on fractions of H_model, evaluate on H_critic."""

    fractions: list[Annotated[float, Field(gt=0, le=1)]] = [0.01, 0.02, 0.05, 0.1, 0.25, 0.4, 0.6, 0.8, 1.0]
    seeds: Annotated[int, Field(ge=1)] = 3
    horizons: list[Annotated[int, Field(ge=1)]] = [1, 5, 10, 20, 40]
    windows: Annotated[int, Field(ge=1)] = 500

    @field_validator("fractions", "horizons")
    @classmethod
    def _sorted_unique(cls, v: list) -> list:
        if not v or sorted(set(v)) != list(v):
            raise ValueError("must be a non-empty, strictly increasing list")
        return v
