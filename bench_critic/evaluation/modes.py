"""Execution modes: how a planning run's plans meet the hand (``planning.execution``), one registry like the others.

A mode is a function ``(config, trial) -> list[Rollout]`` (``evaluation/execution.py``: a :class:`Trial` is one
plan, its problem, the hand and the seeds of its rollouts), registered here by reference with its settings model,
so that the scenario schema validates ``planning.execution`` without importing the hand::

    class Hold(ExecutionConfig):
        name: Literal["hold"] = "hold"
        steps: PositiveInt = 5

    EXECUTIONS.register("hold", Lazy("mylab.modes:hold"), config=Hold, summary="...")

- ``open_loop`` (the default): every rollout plays the plan's actions without feedback (the paper's execution;
  ``evaluation/rollouts.py``), bit for bit as before modes existed.
- ``replan``: every rollout executes the first ``k`` steps of its current plan, observes the hand's state, plans again
  from it to the same goal (``iterations`` node expansions; the variant's cost, critic, classifier and model;
  warm-started with the rest of the plan it replaces) and goes on from where the hand is, never resetting it, until the
  goal is reached, the hand fails, a replan finds no plan, or ``max_steps`` / ``max_replans`` run out (after the last
  replan its plan plays to its end).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field

from bench_critic.config_base import MAX_COUNT, PositiveInt, Strict
from bench_critic.registry import Lazy, Registry

DEFAULT_EXECUTION = "open_loop"
"""The mode of a scenario that names none (and of every run made before there was a choice)."""


class ExecutionConfig(Strict):
    """Settings of a registered execution mode (``planning.execution``); ``name`` selects it."""

    name: str
    # Whether its rollouts plan again on the way: the planning run then stores one row per replan (``replans``).
    replans: ClassVar[bool] = False


class OpenLoopConfig(ExecutionConfig):
    """Open loop: the plan's actions played without feedback (no settings)."""

    name: Literal["open_loop"] = "open_loop"


class ReplanConfig(ExecutionConfig):
    """Replanning from the observed state every ``k`` steps."""

    name: Literal["replan"] = "replan"
    replans: ClassVar[bool] = True
    # Steps of each plan executed before the next replan.
    k: PositiveInt = 10
    # Each replan's budget in node expansions (None: the variant's planner budget, as its first plan's).
    iterations: PositiveInt | None = None
    # Replans per rollout at most; after the last one its plan plays to its end (0: open loop, the same rollouts).
    max_replans: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 50
    # Steps a rollout may execute in all (a default-profile horseshoe plan has 190-520).
    max_steps: PositiveInt = 1000
    # Seed each replan's tree with the rest of the plan it replaces, propagated from the observed state as far as
    # it stays valid (the tree planner's warm start; a planner without one plans from scratch).
    warm_start: bool = True


EXECUTIONS: Registry = Registry("execution mode")
_MODES = "bench_critic.evaluation.execution"
EXECUTIONS.register("open_loop", Lazy(f"{_MODES}:open_loop"), config=OpenLoopConfig,
                    summary="the plan's actions played on the hand without feedback (the paper's)")
EXECUTIONS.register("replan", Lazy(f"{_MODES}:replan"), config=ReplanConfig,
                    summary="execute k steps, observe the hand, plan again from there; until the goal or a limit")
