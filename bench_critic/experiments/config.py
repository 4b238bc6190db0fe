"""Scenario sections read by particular experiment kinds."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from bench_critic.config_base import Strict

# Every kind `bench-critic run` knows; each has one module in this package (see REGISTRY there).
KINDS = Literal["collect", "model_data_sweep", "critic_data_sweep", "action_changes", "critic_map", "planning"]
# The scenario section each study kind reads (and only it may have).
STUDY_SECTIONS = {"model_data_sweep": "model_sweep", "critic_data_sweep": "critic_sweep", "critic_map": "critic_map",
                  "planning": "planning"}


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


class CriticSweepConfig(Strict):
    """The critic data-size study (paper Fig. 3): fit critics on fractions of their training episodes."""

    fractions: list[Annotated[float, Field(gt=0, le=1)]] = [0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
    seeds: Annotated[int, Field(ge=1)] = 3
    critics: list[str] = ["CRITIC", "H-CRITIC", "EXACT-GP"]
    # The calibration table covers these (at the full fraction, first seed).
    calibration: list[str] = ["CRITIC", "H-CRITIC", "EXACT-GP", "ENSEMBLE", "MC-DROPOUT"]
    # Neighbour counts K tried for the local-GP critics in that cell (the authors tried 100, 5, 2, 3).
    k_values: list[Annotated[int, Field(ge=2)]] = [3, 5, 10, 20, 50, 100]

    @field_validator("fractions")
    @classmethod
    def _sorted(cls, v: list) -> list:
        return ModelSweepConfig._sorted_unique(v)

    @field_validator("critics", "calibration")
    @classmethod
    def _known(cls, v: list[str]) -> list[str]:
        from bench_critic.critics.config import CRITIC_NAMES

        unknown = [c for c in v if c not in CRITIC_NAMES]
        if unknown:
            raise ValueError(f"unknown critic {unknown[0]!r}; expected one of {', '.join(CRITIC_NAMES)}")
        return v


class CriticMapConfig(Strict):
    """Heatmaps of a critic's predicted error over the x-y workspace (paper Fig. 5)."""

    critic: str = "H-CRITIC"
    cell_mm: Annotated[float, Field(gt=0)] = 2.0
    min_visits: Annotated[int, Field(ge=1)] = 3

    @field_validator("critic")
    @classmethod
    def _known(cls, v: str) -> str:
        return CriticSweepConfig._known([v])[0]
