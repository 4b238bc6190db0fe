"""The ``data`` section of a scenario: how many random-action episodes, how long, and how they split."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from bench_critic.config_base import MAX_COUNT, PositiveInt, Strict
from bench_critic.data.policy import PolicyConfig


class SplitConfig(Strict):
    """Episodes are split, never transitions, into H_model (the transition model's) and H_critic.

    0.4 is the paper's real-hand split (the model's accuracy stopped improving past 40 % of the data).
    """

    model_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.4


class DataConfig(Strict):
    """Random-action data collection."""

    episodes: PositiveInt = 200
    max_steps: PositiveInt = 1000
    policy: PolicyConfig = PolicyConfig()
    # The failing transition and this many before it are labelled failures for the classifier
    # (the original labelled the final two as well).
    failure_label_before: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 2
    split: SplitConfig = SplitConfig()

    def collection_key(self) -> dict:
        """What determines one episode's stored content (the episode count and split do not)."""
        return {"max_steps": self.max_steps, "policy": self.policy.model_dump(mode="json"),
                "failure_label_before": self.failure_label_before}
