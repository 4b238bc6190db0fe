"""The planner's extension points: costs and planners, each a registry with the contract it states.

A **cost** gives each new edge a value (``edge``), folds it into the child's cost (``accumulate``) and bounds
the cost-to-go from below (``heuristic``). ``monotone`` says whether a node's cost can only grow along a
branch: then branch and bound may retire tree nodes and, with an admissible heuristic, keeps optimality.
A cost class registers itself with its settings model (``name`` selects it in a scenario)::

    class LengthPenalty(CostConfig):
        weight: float = 1.0

    @COSTS.register("length_penalty", config=LengthPenalty)
    class LengthPenaltyCost: ...   # __init__(config, critic, n_history); needs_critic: ClassVar[bool]

A **planner** is built from a problem, the learned dynamics, a cost, its settings and the failure classifier,
and ``solve(seed)`` returns a :class:`~bench_critic.planning.planner.Plan` (its ``stats`` the search's counts
and anytime trace). It registers itself the same way, with its settings model.

Nothing here imports the hand: planners see only learned models and the data's workspace.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
from pydantic import Field

from bench_critic.config_base import Strict
from bench_critic.plan_names import DEFAULT_PLANNER
from bench_critic.registry import Registry


@dataclass(frozen=True)
class Branch:
    """What a cost may know of a branch (a parent node's path from the root) or of a new edge: its edges, control
    steps and planar length (mm). Fields may be arrays (one value per candidate)."""

    depth: Any
    steps: Any
    length_mm: Any


@runtime_checkable
class Cost(Protocol):
    name: str
    n_history: int  # past actions the edge cost needs (0: none)
    monotone: bool  # a node's cost never falls along a branch: branch and bound may retire nodes
    needs_critic: bool  # built on a critic
    queries_per_edge: int  # critic queries each new edge costs (``edge``)

    def edge(self, states: np.ndarray, actions: np.ndarray, durations: np.ndarray, histories: np.ndarray | None,
             trajectories: list[np.ndarray] | None) -> np.ndarray:
        """(B,) values of B edges: each from ``states[b]`` holding ``actions[b]`` for ``durations[b]`` steps,
        after the ``histories[b]`` (n_history, 2) actions; ``trajectories[b]`` the model's predicted states."""

    def accumulate(self, parent_cost: Any, edge_cost: Any, parent: Branch, edge: Branch) -> np.ndarray:
        """The child's cost from its parent's cost and branch, and the new edge's value and shape."""

    def heuristic(self, goal_distance: Any) -> np.ndarray:
        """A lower bound on the cost-to-go from a node ``goal_distance`` mm from the goal disc's edge."""

    def inflation(self, states: np.ndarray, actions: np.ndarray, durations: np.ndarray,
                  histories: np.ndarray | None) -> np.ndarray | None:
        """Extra obstacle clearance (mm) each candidate edge must keep (one critic query for all), or None."""


class CostConfig(Strict):
    """Settings of a registered cost (``cost:`` of a planning variant); ``name`` selects it."""

    name: str


class CostClass(Protocol):
    needs_critic: ClassVar[bool]  # built with a critic (and refused without one)

    def __call__(self, config: CostConfig, critic: Any = None, n_history: int = 0) -> Cost: ...


class PlannerConfig(Strict):
    """Settings of a registered planner (``planning.planner``); ``name`` selects it."""

    name: str


class ParticleConfig(Strict):
    """The tree planner over particles (``planner.particles``, planning/particles.py): ``count`` particles per node,
    propagated through the learned model's own spread (``spread``: dropout passes, or an ensemble's members); an
    edge is kept while the share of particles that stayed valid (no collision, no predicted failure) is at least
    ``min_no_collision``, and a node in the goal disc is a solution once the share of particles inside the disc is
    at least ``min_success``. The defaults are the authors' robust belief-space planner's (their launch script:
    100 particles, 0.94, 0.45)."""

    count: Annotated[int, Field(ge=1, le=10_000)] = 100
    min_no_collision: Annotated[float, Field(ge=0, le=1)] = 0.94
    min_success: Annotated[float, Field(ge=0, le=1)] = 0.45
    spread: Literal["dropout", "ensemble"] = "dropout"


@runtime_checkable
class Planner(Protocol):
    def solve(self, seed: int, iterations: int | None = None, time_limit_s: float | None = None) -> Any: ...


class PlannerClass(Protocol):
    def __call__(self, problem: Any, dynamics: Any, cost: Cost, config: PlannerConfig,
                 classifier: Any = None) -> Planner: ...


COSTS: Registry[CostClass] = Registry("cost", builtins=("bench_critic.planning.costs",))
PLANNERS: Registry[PlannerClass] = Registry("planner", builtins=("bench_critic.planning.particles",
                                                               "bench_critic.planning.ompl_planner"))


def critic_mismatch(cost: str, has_critic: bool) -> str | None:
    """Why the registered cost ``cost`` cannot be built with (or without) a critic; None when it can."""
    needs = COSTS.get(cost).needs_critic
    if needs and not has_critic:
        return f"the {cost!r} cost needs a critic"
    if not needs and has_critic:
        return f"the {cost!r} cost takes no critic"
    return None


def make_cost(config: CostConfig | str | dict, critic: Any = None, n_history: int = 0) -> Cost:
    """The registered cost ``config`` names (a name, a mapping or a validated config), on ``critic``."""
    config = COSTS.validate_config(config)
    if (why := critic_mismatch(config.name, critic is not None)) is not None:
        raise ValueError(why)
    return COSTS.get(config.name)(config, critic, n_history)


def make_planner(config: PlannerConfig | str | dict, problem: Any, dynamics: Any, cost: Cost,
                 classifier: Any = None) -> Planner:
    """The registered planner ``config`` names, on ``problem`` with ``dynamics`` and ``cost``."""
    config = PLANNERS.validate_config(config, default=DEFAULT_PLANNER)
    return PLANNERS.get(config.name)(problem, dynamics, cost, config, classifier)
