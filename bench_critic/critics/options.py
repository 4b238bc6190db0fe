"""The settings of the critics (``critics.options.<NAME>`` in a scenario): the base every critic's settings model
builds on, and the built-in local-GP critics' own.

pydantic only: the schema validates a scenario's critic settings, and ``bench-critic list`` names them, without
importing the critics' code (torch, gpytorch).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from bench_critic.config_base import MAX_COUNT, Strict


class CriticOptions(Strict):
    """Settings of one registered critic (``critics.options.<NAME>`` in a scenario)."""

    name: str


class LocalGPOptions(CriticOptions):
    """The local-GP critics' repairs, each an option (issue #11; the defaults are the paper's choices):

    * ``neighbours``: ``standardized`` (the paper's Euclidean distance on z-scored inputs) or ``kernel`` (the
      distance the fitted ARD kernel uses: in 87-D the history block otherwise decides who the neighbours are);
    * ``init``: the lengthscales' start, ``uniform`` sqrt(D) or ``blockwise`` ((x, u, n) and history weighing
      the same; :func:`~bench_critic.critics.gp_model.blockwise_lengthscales`);
    * ``target``: H-CRITIC's, ``paper`` (future + history error, Algorithm 1) or ``future`` (the error a
      planner's edge is about; CRITIC's target always).
    """

    neighbours: Literal["standardized", "kernel"] = "standardized"
    init: Literal["uniform", "blockwise"] = "uniform"
    target: Literal["paper", "future"] = "paper"


class RepairedOptions(LocalGPOptions):
    """H-CRITIC-R: the H-CRITIC with every repair on."""

    neighbours: Literal["standardized", "kernel"] = "kernel"
    init: Literal["uniform", "blockwise"] = "blockwise"
    target: Literal["paper", "future"] = "future"


# Each repair alone, for the ablation that tells which of them matters (scenarios/critic_repairs.yaml).
class KernelNeighboursOptions(LocalGPOptions):
    """H-CRITIC with only its neighbours found in the kernel's metric."""

    neighbours: Literal["standardized", "kernel"] = "kernel"


class BlockwiseInitOptions(LocalGPOptions):
    """H-CRITIC with only its lengthscales started block-wise."""

    init: Literal["uniform", "blockwise"] = "blockwise"


class FutureTargetOptions(LocalGPOptions):
    """H-CRITIC with only its target the future error."""

    target: Literal["paper", "future"] = "future"


class AuthorsOptions(CriticOptions):
    """H-CRITIC-A, the history critic as the authors' public code runs it (critics/authors_gp.py): its neighbours
    per query (their K = 3) and its target (``paper``: Algorithm 1's future + history error, as H-CRITIC's)."""

    k: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 3
    target: Literal["paper", "future"] = "paper"
