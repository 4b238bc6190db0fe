"""Scenario sections read by particular experiment kinds."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, field_validator

from bench_critic.config_base import MAX_COUNT, PositiveFloat, Strict
from bench_critic.critics.registry import CRITICS


def every_critic() -> list[str]:
    """Every registered critic, in registration order (the default of the studies' critic lists)."""
    return list(CRITICS.names())


class ModelSweepConfig(Strict):
    """The data-size study (paper Fig. 2a): train on fractions of H_model, evaluate on H_critic."""

    fractions: list[Annotated[float, Field(gt=0, le=1)]] = [0.01, 0.02, 0.05, 0.1, 0.25, 0.4, 0.6, 0.8, 1.0]
    seeds: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 3
    horizons: list[Annotated[int, Field(ge=1, le=MAX_COUNT)]] = [1, 5, 10, 20, 40]
    windows: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 500

    @field_validator("fractions", "horizons")
    @classmethod
    def _sorted_unique(cls, v: list) -> list:
        if not v or sorted(set(v)) != list(v):
            raise ValueError("must be a non-empty, strictly increasing list")
        return v


class CriticSweepConfig(Strict):
    """The critic data-size study (paper Fig. 3): fit critics on fractions of their training episodes."""

    fractions: list[Annotated[float, Field(gt=0, le=1)]] = [0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
    seeds: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 3
    # Registered critics (bench-critic list); both default to every one.
    critics: list[str] = Field(default_factory=every_critic)
    # The calibration table covers these (at the full fraction, first seed).
    calibration: list[str] = Field(default_factory=every_critic)
    # Neighbour counts K tried for the local-GP critics in that cell (the authors tried 100, 5, 2, 3).
    k_values: list[Annotated[int, Field(ge=2, le=MAX_COUNT)]] = [3, 5, 10, 20, 50, 100]

    @field_validator("fractions")
    @classmethod
    def _sorted(cls, v: list) -> list:
        return ModelSweepConfig._sorted_unique(v)

    @field_validator("critics", "calibration")
    @classmethod
    def _known(cls, v: list[str]) -> list[str]:
        return [CRITICS.check(c) for c in v]


class CriticMapConfig(Strict):
    """Heatmaps of a critic's predicted error over the x-y workspace (paper Fig. 5)."""

    critic: str  # a registered critic
    cell_mm: PositiveFloat = 2.0
    min_visits: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 3

    @field_validator("critic")
    @classmethod
    def _known(cls, v: str) -> str:
        return CRITICS.check(v)


class RankingConfig(Strict):
    """The plan-ranking study: the planning section's plans (usually STANDARD's), each scored by these critics
    along its segments before its rollouts say how good it was."""

    critics: list[str] = Field(default_factory=every_critic)

    @field_validator("critics")
    @classmethod
    def _known(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("name at least one registered critic")
        return CriticSweepConfig._known(v)
