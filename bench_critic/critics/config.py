"""The ``critics`` section of a scenario: Algorithm 1's sampling and the critics' settings."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, SerializeAsAny, ValidationError, field_validator, model_validator

from bench_critic.config_base import MAX_COUNT, FieldError, PositiveInt, Strict
from bench_critic.critics.options import LocalGPOptions
from bench_critic.critics.registry import CRITICS, CriticOptions

# The critics themselves are registered in bench_critic/critics/registry.py (CRITICS).


class CriticsConfig(Strict):
    """How critic data are drawn from H_critic and how each critic is fitted."""

    # Algorithm 1: n in [m_l, m_h] steps of future, n_h past actions (the paper's 40).
    n_range: tuple[PositiveInt, PositiveInt] = (1, 20)
    n_history: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 40
    # Algorithm 1's windows: all (the paper's: 40 % of them hold an action change their query does not carry) or
    # held (only windows whose action is held for all n steps, as every planner query is).
    windows: Literal["all", "held"] = "all"
    samples: PositiveInt = 20_000
    # Fraction of the H_critic episodes the critics may use (the rest is their held-out test set).
    data_fraction: Annotated[float, Field(gt=0, le=1)] = 1.0
    test_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.2
    # Local GP: neighbours per query, and the subsample its kernel hyperparameters are fitted on.
    k: Annotated[int, Field(ge=2, le=MAX_COUNT)] = 20
    hyper_subsample: Annotated[int, Field(ge=50, le=MAX_COUNT)] = 1000
    # Exact GP: the training subsample. Measured on 2 cores, 87-D, one thread (tests/bench/test_bench_gp.py):
    # one marginal-likelihood step costs 0.14 s at 500 points, 0.32 s at 1,000, 2.3 s at 2,000 and 16.5 s at
    # 4,000 -- a 100-step fit takes 32 s at 1,000 but 4 minutes at 2,000, in every cell of a sweep.
    exact_gp_points: Annotated[int, Field(ge=50, le=MAX_COUNT)] = 1000
    # Settings of individual registered critics, by name, each validated by the model its critic registered.
    options: dict[str, SerializeAsAny[CriticOptions]] = {}

    @field_validator("options", mode="before")
    @classmethod
    def _options(cls, v: object) -> object:
        if not isinstance(v, dict):
            return v

        def one(name: str, o: object) -> object:
            if isinstance(o, CriticOptions):
                return o
            if o is not None and not isinstance(o, dict):
                raise FieldError(name, f"expected a mapping of the critic's settings, got {o!r}")
            try:
                return CRITICS.validate_config({**(o or {}), "name": name})  # the key names the critic
            except ValidationError as err:  # named under the critic's key, not under options itself
                first = err.errors()[0]
                cause = (first.get("ctx") or {}).get("error")  # the options model's own FieldError, if any
                inner = cause.field if isinstance(cause, FieldError) else ()
                where = ".".join(str(p) for p in (*first["loc"], *inner))
                got = first.get("input")
                shown = ("" if inner or isinstance(got, (dict, list)) or first["type"] == "missing"
                         else f" (got {got!r})")
                more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
                msg = ("unknown field (check its spelling against the schema)" if first["type"] == "extra_forbidden"
                       else str(cause) if inner else first["msg"])
                raise FieldError(f"{name}.{where}" if where else name, f"{msg}{shown}{more}") from None

        return {name: one(name, o) for name, o in v.items()}

    @model_validator(mode="after")
    def _ordered(self) -> CriticsConfig:
        if self.n_range[0] > self.n_range[1]:
            raise ValueError(f"n_range must be (low, high) with low <= high, got {self.n_range}")
        for name, o in self.options.items():
            # An HNSW search keeps ef_search candidates and returns K of them (faiss would widen it silently).
            if isinstance(o, LocalGPOptions) and o.neighbour_index == "hnsw" and o.hnsw.ef_search < self.k:
                raise FieldError(f"options.{name}.hnsw.ef_search", f"must be at least k ({self.k}) (the neighbours "
                                                                   f"it returns), got {o.hnsw.ef_search}")
        return self
