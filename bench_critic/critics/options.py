"""The settings of the critics (``critics.options.<NAME>`` in a scenario): the base every critic's settings model
builds on, and the built-in local-GP critics' own.

pydantic only: the schema validates a scenario's critic settings, and ``bench-critic list`` names them, without
importing the critics' code (torch, gpytorch).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_serializer, model_validator

from bench_critic.config_base import MAX_COUNT, FieldError, Strict


class CriticOptions(Strict):
    """Settings of one registered critic (``critics.options.<NAME>`` in a scenario)."""

    name: str


class HNSWOptions(Strict):
    """The approximate neighbour index's settings (faiss ``IndexHNSWFlat``; critics/neighbours.py).

    * ``m``: links per node and layer (faiss's ``M``; the bottom layer keeps 2 M): more is higher recall, more
      memory (8 M bytes per point) and a slower build;
    * ``ef_construction``: the candidate list while the graph is built: more is a better graph, a slower build;
    * ``ef_search``: the candidate list per query: more is higher recall and slower queries; at least
      ``critics.k`` (faiss would widen it to K anyway).

    The defaults (faiss's M and efConstruction, a wider search) reach recall@20 >= 0.95 on history-like 87-D queries
    at 400k and 1M points (tests/bench/test_bench_neighbours.py).
    """

    m: Annotated[int, Field(ge=4, le=256)] = 32
    ef_construction: Annotated[int, Field(ge=8, le=4096)] = 40
    ef_search: Annotated[int, Field(ge=2, le=4096)] = 48


NeighbourIndexName = Literal["auto", "kdtree", "brute", "hnsw"]
"""The local GP's neighbour search: ``auto`` (exact: the k-d tree up to 16-D, brute force above), ``kdtree``,
``brute`` (both exact) or ``hnsw`` (approximate, faiss; the ``ann`` extra)."""

DEFAULT_NEIGHBOUR_INDEX = "auto"


class LocalGPOptions(CriticOptions):
    """The local-GP critics' repairs, each an option (issue #11; the defaults are the paper's choices):

    * ``neighbours``: ``standardized`` (the paper's Euclidean distance on z-scored inputs) or ``kernel`` (the
      distance the fitted ARD kernel uses: in 87-D the history block otherwise decides who the neighbours are);
    * ``init``: the lengthscales' start, ``uniform`` sqrt(D) or ``blockwise`` ((x, u, n) and history weighing
      the same; :func:`~bench_critic.critics.gp_model.blockwise_lengthscales`);
    * ``target``: H-CRITIC's, ``paper`` (future + history error, Algorithm 1) or ``future`` (the error a
      planner's edge is about; CRITIC's target always).

    And how the neighbours are searched (issue 22), not a repair: ``neighbour_index`` (:data:`NeighbourIndexName`;
    exact ``auto`` by default) with ``hnsw``, the approximate index's settings (given only with ``hnsw``). Both are
    left out of the resolved form at their defaults, so every scenario's hash stays what it was before they existed.
    """

    neighbours: Literal["standardized", "kernel"] = "standardized"
    init: Literal["uniform", "blockwise"] = "uniform"
    target: Literal["paper", "future"] = "paper"
    neighbour_index: NeighbourIndexName = DEFAULT_NEIGHBOUR_INDEX
    hnsw: HNSWOptions = HNSWOptions()

    @model_validator(mode="after")
    def _hnsw_settings_need_hnsw(self) -> LocalGPOptions:
        if "hnsw" in self.model_fields_set and self.neighbour_index != "hnsw":
            raise FieldError("hnsw", f"settings of the 'hnsw' neighbour index, but neighbour_index is "
                                     f"{self.neighbour_index!r}: set neighbour_index: hnsw or remove them")
        return self

    @model_serializer(mode="wrap")
    def _search_defaults_left_out(self, handler):
        out = handler(self)
        if isinstance(out, dict):
            if out.get("neighbour_index") == DEFAULT_NEIGHBOUR_INDEX:
                out.pop("neighbour_index")
            if self.hnsw == HNSWOptions():
                out.pop("hnsw", None)
        return out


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
