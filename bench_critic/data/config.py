"""The ``data`` section of a scenario: how many random-action episodes, how long, and how they split."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_serializer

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
    # A recorded system instead of the simulated hand: the name of a recording imported with
    # `bench-critic import t42 FILES... --name NAME` (its store: <cache>/recorded/NAME). The episodes, steps and
    # policy settings above then do not apply; kinds that roll plans out on the hand refuse it.
    recorded: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.+-]+$")] | None = None

    @model_serializer(mode="wrap")
    def _without_recorded(self, handler):
        out = handler(self)
        if isinstance(out, dict) and out.get("recorded") is None:
            out.pop("recorded", None)  # a simulated scenario's resolved form and hash as before
        return out

    def collection_key(self) -> dict:
        """What determines one episode's stored content (the episode count and split do not)."""
        return {"max_steps": self.max_steps, "policy": self.policy.model_dump(mode="json"),
                "failure_label_before": self.failure_label_before}
