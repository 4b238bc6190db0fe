"""Planning variants: what a planning scenario compares. A variant is a name (its label in every table), a
registered cost and, where the cost needs one, a registered critic.

Two shorthands cover the paper's variants: ``STANDARD`` is the path-length cost, and the name of any
registered critic is the paper's moving-average cost on that critic. Anything else is spelled out::

    variants:
      - STANDARD
      - H-CRITIC
      - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
      - {name: AUTHORS, cost: {name: length_plus_critic}, critic: H-CRITIC-A, planner: {duration: [10, 30]}}
      - {name: STANDARD-R40, cost: {name: path_length}, execution: {name: replan, k: 40}}

A variant's ``planner`` overrides some of the scenario's planner settings for its plans alone (the authors' arm
plans with their 10-30-step edges); the planner itself (``name``) stays the scenario's, and its plans stay paired
with the other variants' by seed. A shorthand variant is stored as its name and a variant without overrides
without them (so a scenario's resolved form and hash read as written).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field, SerializeAsAny, model_serializer, model_validator

from bench_critic.config_base import Strict
from bench_critic.critics.registry import CRITICS
from bench_critic.plan_names import STANDARD, shorthand
from bench_critic.planning.interfaces import COSTS, CostConfig, critic_mismatch


def expand(name: str) -> dict:
    """The variant a shorthand name stands for (:func:`bench_critic.plan_names.shorthand`), if it is one."""
    if name == STANDARD or name in CRITICS:
        return shorthand(name)
    raise ValueError(f"unknown variant {name!r}: expected {STANDARD}, a registered critic "
                     f"({', '.join(CRITICS.names())}) or a mapping with name, cost and critic")


class VariantSpec(Strict):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.+-]+$")]
    cost: SerializeAsAny[CostConfig]
    critic: str | None = None
    # Planner settings for this variant's plans only, over the scenario's (validated by planning.PlanningConfig).
    planner: dict[str, Any] = {}
    # How this variant's plans are executed, over the scenario's ``execution`` (the same mode: its settings changed;
    # another ``name``: that mode with its own settings), e.g. {name: replan, k: 40}: open loop and replanning arms
    # of one run, paired by plan seed (their first plans are the same plan).
    execution: dict[str, Any] = {}

    @model_validator(mode="before")
    @classmethod
    def _expand(cls, v: Any) -> Any:
        if isinstance(v, str):
            v = expand(v)
        if isinstance(v, dict) and "cost" in v:
            v = {**v, "cost": COSTS.validate_config(v["cost"])}
        return v

    @model_validator(mode="after")
    def _critic_fits_cost(self) -> VariantSpec:
        if (why := critic_mismatch(self.cost.name, self.critic is not None)) is not None:
            raise ValueError(f"variant {self.name!r}: {why}")
        if self.critic is not None:
            CRITICS.check(self.critic)
        return self

    @model_serializer(mode="wrap")
    def _shorthand(self, handler) -> Any:
        full = handler(self)
        for key in ("planner", "execution"):
            if isinstance(full, dict) and not full.get(key):
                full.pop(key, None)
        try:
            short = expand(self.name)
        except ValueError:
            return full
        same = (full.get("critic") == short["critic"] and full.get("cost") == short["cost"] and not self.planner
                and not self.execution)
        return self.name if same else full
