"""The result tables' schemas, declared once: what the experiments write and the reports and the recording read.

A :class:`TableSchema` names a table and lists its columns in order, each with a pandas dtype and, for a
categorical string column, the values it may hold (rollout outcomes, path kinds, ...). Writers build their
tables with :meth:`TableSchema.frame` (the declared column order and dtypes, also when there are no rows);
readers pass the schema to :func:`bench_critic.tracking.tables.read_table`, which checks the stored table
with :meth:`TableSchema.check` and names the file in the error when it does not fit.

The dtypes are those of the committed tables (``results/*/default/*.parquet``). A column's dtype is checked
by kind: any integer width for an integer column, an integer or float for a float column, bool only for a
bool column, text only for a string column. Columns beyond the declared ones are allowed when reading.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd
from pandas.api import types as ptypes

from bench_critic.hand.spec import GEOMETRY_NAMES, POSE_NAMES
from bench_critic.plan_names import PLAN_STATUSES  # a plan's status, as the planners spell it

# How a rollout ends (evaluation/rollouts.py decides): reached the goal, or the first failure.
OUTCOMES = ("success", "collision", "drop", "overload", "limit", "missed_goal")

FAILURES: tuple[str, ...] = tuple(o for o in OUTCOMES if o != "success")
"""The rollout outcomes that are failures, in the order of ``OUTCOMES``."""
PATH_KINDS = ("plan", "rollout")
"""A path row's ``kind``: a step of the planned path or of one of its rollouts."""
MAP_DIRECTIONS = ("up", "down", "left", "right")
"""The action directions of the critic map (the keys of ``experiments.critic_map.DIRECTIONS``), in figure order."""
SPLITS = ("train", "test")
"""The Algorithm 1 sample sets of the action-changes table: the critics' training and test episodes."""


@dataclass(frozen=True)
class Column:
    """One column: its name, pandas dtype, the values allowed (categorical strings; ``None``: any) and whether
    a stored table may lack it (a column older runs did not write yet)."""

    name: str
    dtype: str
    allowed: tuple[str, ...] | None = None
    optional: bool = False

    @property
    def kind(self) -> str:
        dtype = ptypes.pandas_dtype(self.dtype)
        if ptypes.is_bool_dtype(dtype):
            return "bool"
        if ptypes.is_integer_dtype(dtype):
            return "integer"
        if ptypes.is_float_dtype(dtype):
            return "float"
        if ptypes.is_string_dtype(dtype):
            return "string"
        raise ValueError(f"column {self.name!r}: unsupported dtype {self.dtype!r}")

    def fits(self, values: pd.Series) -> bool:
        """Whether ``values`` have this column's dtype kind."""
        dtype, kind = values.dtype, self.kind
        is_int = ptypes.is_integer_dtype(dtype) and not ptypes.is_bool_dtype(dtype)
        if kind == "bool":
            return ptypes.is_bool_dtype(dtype)
        if kind == "integer":
            return is_int
        if kind == "float":
            return is_int or ptypes.is_float_dtype(dtype)
        return ptypes.is_string_dtype(dtype) and ptypes.infer_dtype(values, skipna=True) in ("string", "empty")

    def expected(self) -> str:
        """What this column holds, for error messages."""
        return self.dtype + (f" with values in {self.allowed}" if self.allowed is not None else "")


@dataclass(frozen=True)
class TableSchema:
    """A result table: its name and its columns, in order."""

    name: str
    columns: tuple[Column, ...]

    def __post_init__(self):
        names = [c.name for c in self.columns]
        if len(set(names)) != len(names):
            raise ValueError(f"table {self.name!r}: duplicate column names in {names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    @property
    def dtypes(self) -> dict[str, str]:
        return {c.name: c.dtype for c in self.columns}

    def column(self, name: str) -> Column:
        return next(c for c in self.columns if c.name == name)

    def empty(self) -> pd.DataFrame:
        """The table without rows: the declared columns and dtypes."""
        return pd.DataFrame({c.name: pd.Series(dtype=c.dtype) for c in self.columns})

    def frame(self, rows: Sequence[Mapping[str, Any] | Sequence[Any]]) -> pd.DataFrame:
        """The table of ``rows``: dicts with the declared columns as keys (an optional column may be left out: it
        is then missing, NaN in a float column), or tuples of values in the declared column order. Columns come in
        the declared order; no rows give :meth:`empty`. Integer values in a float column become floats; anything
        else that does not fit raises ``ValueError``."""
        if not len(rows):
            return self.empty()
        names = self.names
        required = {c.name for c in self.columns if not c.optional}
        absent = {c.name: float("nan") if c.kind == "float" else None for c in self.columns if c.optional}
        for i, row in enumerate(rows):
            if isinstance(row, Mapping):
                if not required <= row.keys() <= set(names):
                    missing = [n for n in names if n not in row and n in required]
                    extra = [k for k in row if k not in names]
                    raise ValueError(f"table {self.name!r}, row {i}: missing columns {missing}, unexpected {extra}")
            elif len(row) != len(names):
                raise ValueError(f"table {self.name!r}, row {i}: {len(row)} values for {len(names)} columns {names}")
        table = pd.DataFrame([tuple(r[n] if n in r else absent[n] for n in names) if isinstance(r, Mapping)
                              else tuple(r) for r in rows], columns=list(names))
        self.check(table, "frame(rows)")
        widen = {c.name: c.dtype for c in self.columns
                 if c.kind == "float" and not ptypes.is_float_dtype(table[c.name].dtype)}
        return table.astype(widen) if widen else table

    def check(self, table: pd.DataFrame, where: str) -> pd.DataFrame:
        """``table`` (read from ``where``: a file or a description) if it fits the schema, else ``ValueError``
        naming ``where``, the table, each offending column and what it should hold.

        An empty table fits whatever its columns (older runs stored an empty table without any when no plan
        was solved): it is returned as :meth:`empty`, with any further columns it has after the declared ones.
        A table with rows must have every column that is not optional, each of the declared dtype kind and,
        for categorical columns, only allowed values; it is returned unchanged.
        """
        if not len(table):
            out = self.empty()
            for name in table.columns:
                if name not in out.columns:
                    out[name] = table[name]
            return out
        problems = []
        missing = [c for c in self.columns if c.name not in table.columns and not c.optional]
        if missing:
            problems.append("lacks " + ", ".join(f"column {c.name!r} ({c.expected()})" for c in missing))
        for c in self.columns:
            if c.name not in table.columns:
                continue
            values = table[c.name]
            if not c.fits(values):
                problems.append(f"column {c.name!r} has dtype {values.dtype}, expected {c.dtype}")
            elif c.allowed is not None:
                bad = values[~values.isin(c.allowed)].unique()
                if len(bad):
                    shown = ", ".join(sorted(map(repr, bad))[:5])
                    problems.append(f"column {c.name!r} holds {shown}, expected one of {c.allowed}")
        if problems:
            raise ValueError(f"{where} (table {self.name!r}): " + "; ".join(problems))
        return table


def _columns(*spec: tuple) -> tuple[Column, ...]:
    return tuple(Column(*s) for s in spec)


_PLAN_IDS = (("plan_id", "str"), ("variant", "str"), ("goal", "int64"), ("plan_seed", "int64"))

PLANS = TableSchema("plans", _columns(
    *_PLAN_IDS, ("status", "str", PLAN_STATUSES), ("cost", "float64"), ("path_length_mm", "float64"),
    ("planned_steps", "int64"), ("segments", "int64"), ("hcritic_mean_mm", "float64"), ("iterations", "int64"),
    ("nodes", "int64"), ("time_to_first_s", "float64"), ("iteration_to_first", "int64"), ("plan_time_s", "float64"),
    ("nodes_per_s", "float64"), ("model_calls", "int64"), ("critic_calls", "int64"), ("solutions", "int64"),
    ("pruned", "int64"), ("invalid_candidates", "int64"),
    ("last_improvement_iteration", "int64", None, True), ("best_cost_trace", "str", None, True),
    ("setup_s", "float64", None, True), ("planning_s", "float64", None, True), ("execution_s", "float64", None, True),
    ("cell_s", "float64", None, True)))
"""One row per plan (``experiments/planning.py``). ``best_cost_trace``: json
``[[iteration, time_s, cost, path_length_mm], ...]`` at each improvement of the best solution (runs before the
length was traced hold the first three). ``setup_s``, ``planning_s``, ``execution_s`` (the rollouts, with their
replans and the executed edges' scoring) and ``cell_s`` (all of it, tables included): the plan's cell's wall time
by part, in its worker (runs before these were recorded have none)."""

ROLLOUTS = TableSchema("rollouts", _columns(
    *_PLAN_IDS, ("rollout", "int64"), ("success", "bool"), ("outcome", "str", OUTCOMES), ("rmse_mm", "float64"),
    ("final_distance_mm", "float64"), ("steps_executed", "int64")))
"""One row per rollout of a solved plan (open loop, or with its replans: ``planning.execution``)."""

REPLANS = TableSchema("replans", _columns(
    *_PLAN_IDS, ("rollout", "int64"), ("replan", "int64"), ("step", "int64"), ("start_x_mm", "float64"),
    ("start_y_mm", "float64"), ("start_load_left_n", "float64"), ("start_load_right_n", "float64"),
    ("status", "str", PLAN_STATUSES), ("planned_steps", "int64"), ("executed_steps", "int64"),
    ("plan_time_s", "float64"), ("iterations", "int64"), ("cost", "float64"), ("path_length_mm", "float64")))
"""One row per replan of a rollout (a planning run whose ``planning.execution`` replans; open-loop runs have no such
table): its index in the rollout (1, 2, ...; 0 is the plan in the plans table), the steps executed before it, the
(observed) state it planned from, its plan's status, steps and the steps of it executed, its planning time,
iterations, cost and planned length (NaN without a plan)."""

REPLAN_PATHS = TableSchema("replan_paths", _columns(
    *_PLAN_IDS, ("rollout", "int64"), ("replan", "int64"), ("step", "int64"), ("x_mm", "float64"),
    ("y_mm", "float64")))
"""One row per step of the plan a replan made, for the rollouts with detail (``planning.detail_rollouts`` of the
first ``planning.detail_plans`` plans): ``step`` counts from the replan's start (the rollout had executed the
replans table's ``step`` steps then); what the recording draws appearing at the step it was made."""

PARTICLES = TableSchema("particles", _columns(
    *_PLAN_IDS, ("segment", "int64"), ("step", "int64"), ("particle", "int64"), ("x_mm", "float64"),
    ("y_mm", "float64"), ("alive", "bool")))
"""One row per particle at each segment's end of a plan from the particle planner (``planner.particles``):
``segment`` 0 is the start, ``step`` the plan's step there; a dead particle (its first invalid step already taken)
keeps NaN positions. At the last segment the share alive inside the goal disc is the plan's success estimate."""

PATHS = TableSchema("paths", _columns(
    *_PLAN_IDS, ("kind", "str", PATH_KINDS), ("rollout", "int64"), ("step", "int64"), ("x_mm", "float64"),
    ("y_mm", "float64"), ("critic", "float64"), ("outcome", "str", ("", *OUTCOMES)),
    ("load_left_n", "float64", None, True), ("load_right_n", "float64", None, True),
    ("u_left", "float64", None, True), ("u_right", "float64", None, True), ("actual_mm", "float64", None, True)))
"""One row per step of a planned (``kind`` plan, ``rollout`` -1, ``outcome`` "") or rolled-out path. ``critic``:
the yardstick critic's predicted error of the plan's segment the step belongs to (plan rows); ``load_*``: the
tendon loads, planned (the model's) or measured; ``u_*``: the plan's action at that step (plan rows; NaN at the
last); ``actual_mm``: on rollout rows, the model's actual error over the plan's segment the step belongs to, from
the rollout's own state at the segment's start (the yardstick critic's target, Algorithm 1's conventions; NaN
where the rollout did not run the segment in full, no variant uses the yardstick, or the rollout replanned)."""

HAND_POSES = TableSchema("hand_poses", _columns(
    *_PLAN_IDS, ("rollout", "int64"), ("step", "int64"),
    *((name, "float64") for name in (*POSE_NAMES, *GEOMETRY_NAMES))))
"""One row per step of a rollout that recorded the hand's pose (``planning.detail_rollouts`` of the first
``planning.detail_plans`` plans of each goal and variant): the pose (``hand.spec.POSE_NAMES``) and, repeated on
every row, that rollout's geometry (``hand.spec.GEOMETRY_NAMES``), read from the hand while the rollout ran."""

TREE = TableSchema("tree", _columns(
    *_PLAN_IDS, ("node", "int64"), ("parent", "int64"), ("x_mm", "float64"), ("y_mm", "float64"),
    ("cost", "float64")))
"""One row per node of the search tree of a plan with detail (``planning.detail_plans``) from the tree planner:
its position, its parent (-1 for the root) and its cost-to-come under the variant's cost."""

MODEL_SWEEP = TableSchema("sweep", _columns(
    ("predictor", "str"), ("fraction", "float64"), ("seed", "int64"), ("episodes", "int64"),
    ("transitions", "int64"), ("metric", "str"), ("value", "float64")))
"""The model data-size study, one row per (predictor, fraction, seed, metric)."""

CRITIC_SWEEP = TableSchema("critic_sweep", _columns(
    ("critic", "str"), ("fraction", "float64"), ("seed", "int64"), ("train_samples", "int64"), ("metric", "str"),
    ("value", "float64")))
"""The critic data-size study and calibration, one row per (critic, fraction, seed, metric)."""

CRITIC_MAP = TableSchema("critic_map", _columns(
    ("direction", "str", MAP_DIRECTIONS), ("x_mm", "float64"), ("y_mm", "float64"), ("steps", "int64"),
    ("actual_error_mm", "float64"), ("predicted_error_mm", "float64")))
"""One row per held-out Algorithm 1 sample: its action's direction, position, actual and predicted error."""

ACTION_CHANGES = TableSchema("samples", _columns(
    ("split", "str", SPLITS), ("episode", "int32"), ("start", "int64"), ("steps", "int64"),
    ("changes_future", "int64"), ("changes_history", "int64"), ("error_future_mm", "float64"),
    ("error_history_mm", "float64"), ("error_total_mm", "float64")))
"""One row per Algorithm 1 sample with its action-change counts and errors (paper Fig. 2b)."""

SCORES = TableSchema("scores", _columns(
    *_PLAN_IDS, ("critic", "str"), ("sum_mm", "float64"), ("mean_mm", "float64"), ("weighted_mm", "float64")))
"""One row per (solved plan, critic) of a plan-ranking run: the critic's edge values along the plan's segments,
summed, averaged and averaged weighted by the segments' steps."""

EDGES = TableSchema("edges", _columns(
    *_PLAN_IDS, ("rollout", "int64"), ("segment", "int64"), ("steps", "int64"), ("critic", "str"), ("target", "str"),
    ("actual_mm", "float64"), ("predicted_real_mm", "float64"), ("predicted_planned_mm", "float64"),
    ("error_future_mm", "float64"), ("error_history_mm", "float64")))
"""One row per (segment a rollout executed in full, critic) of a plan-ranking run: the model's actual error over
that tree edge from the rollout's own state (the critic's target: future, or future + history), the critic's
prediction from that state and from the planned one, and the two error parts (mm)."""
