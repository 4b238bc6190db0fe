"""The result-table schemas: the committed tables fit them, tables that do not are named, empty tables keep columns."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from bench_critic.tracking import schemas
from bench_critic.tracking.schemas import OUTCOMES, PATHS, PLANS, ROLLOUTS, Column, TableSchema
from bench_critic.tracking.tables import read_table, write_table

from conftest import ROOT

COMMITTED = {  # every committed table an experiment wrote, with its schema
    "five_goals/default/plans": PLANS, "five_goals/default/rollouts": ROLLOUTS, "five_goals/default/paths": PATHS,
    "horseshoe/default/plans": PLANS, "horseshoe/default/rollouts": ROLLOUTS, "horseshoe/default/paths": PATHS,
    "model_data_sweep/default/sweep": schemas.MODEL_SWEEP,
    "critic_data_sweep/default/critic_sweep": schemas.CRITIC_SWEEP,
    "critic_map/default/critic_map": schemas.CRITIC_MAP,
    "action_changes/default/samples": schemas.ACTION_CHANGES,
}


def _rollout(**changes) -> dict:
    row = {"plan_id": "H-CRITIC/g0/s1", "variant": "H-CRITIC", "goal": 0, "plan_seed": 1, "rollout": 0,
           "success": True, "outcome": "success", "rmse_mm": 1.5, "final_distance_mm": 0.5, "steps_executed": 30}
    return {**row, **changes}


@pytest.mark.parametrize("stem", sorted(COMMITTED))
def test_committed_tables_fit_exactly(stem):
    schema = COMMITTED[stem]
    stored = pd.read_parquet(ROOT / "results" / f"{stem}.parquet")
    table = read_table(ROOT / "results" / stem, schema)
    assert table is not stored and table.equals(stored)  # checked, not changed
    # every declared column in order; an optional one only where the run that wrote it already had it
    declared = tuple(n for n in schema.names if n in stored.columns or not schema.column(n).optional)
    assert tuple(stored.columns) == declared
    assert {c: str(t) for c, t in stored.dtypes.items()} == {n: schema.dtypes[n] for n in declared}
    if schema is not schemas.ACTION_CHANGES:  # built from columns (int32 episodes), not from rows
        rebuilt = schema.frame(stored.to_dict("records"))[list(declared)]
        pd.testing.assert_frame_equal(rebuilt, stored, check_exact=True)


def test_frame_builds_the_declared_table():
    rows = [_rollout(), _rollout(rollout=1, success=False, outcome="drop", rmse_mm=float("nan"))]
    table = ROLLOUTS.frame(rows)
    assert tuple(table.columns) == ROLLOUTS.names and len(table) == 2
    pd.testing.assert_frame_equal(table, pd.DataFrame(rows))  # what the writers built before
    as_tuples = ROLLOUTS.frame([tuple(r[n] for n in ROLLOUTS.names) for r in rows])
    pd.testing.assert_frame_equal(as_tuples, table)
    shuffled = ROLLOUTS.frame([dict(reversed(list(r.items()))) for r in rows])
    pd.testing.assert_frame_equal(shuffled, table)  # the declared order, whatever the dicts' order
    whole = ROLLOUTS.frame([_rollout(rmse_mm=2, final_distance_mm=1)])  # integers in a float column
    assert whole["rmse_mm"].dtype == np.float64 and whole["final_distance_mm"].dtype == np.float64


@pytest.mark.parametrize("schema", [PLANS, ROLLOUTS, PATHS, schemas.MODEL_SWEEP, schemas.CRITIC_SWEEP,
                                    schemas.CRITIC_MAP, schemas.ACTION_CHANGES], ids=lambda s: s.name)
def test_no_rows_give_the_declared_columns_and_dtypes(schema, tmp_path):
    empty = schema.frame([])
    assert len(empty) == 0 and tuple(empty.columns) == schema.names
    assert {c: str(t) for c, t in empty.dtypes.items()} == schema.dtypes
    write_table(empty, tmp_path / schema.name)
    back = read_table(tmp_path / schema.name, schema)
    assert tuple(back.columns) == schema.names and {c: str(t) for c, t in back.dtypes.items()} == schema.dtypes


def test_an_empty_table_stored_without_columns_is_reindexed(tmp_path):
    write_table(pd.DataFrame([]), tmp_path / "paths")  # older runs, every plan unsolved
    table = read_table(tmp_path / "paths", PATHS)
    assert len(table) == 0 and tuple(table.columns) == PATHS.names
    assert table["step"].dtype == np.int64 and table["x_mm"].dtype == np.float64
    assert read_table(tmp_path / "paths").columns.empty  # without a schema: as stored
    extra = ROLLOUTS.check(pd.DataFrame({"note": pd.Series([], dtype=object)}), "somewhere")
    assert tuple(extra.columns) == (*ROLLOUTS.names, "note")


def test_a_missing_column_is_named_with_the_file(tmp_path):
    write_table(ROLLOUTS.frame([_rollout()]).drop(columns=["outcome", "rmse_mm"]), tmp_path / "rollouts")
    with pytest.raises(ValueError) as err:
        read_table(tmp_path / "rollouts", ROLLOUTS)
    message = str(err.value)
    assert str(tmp_path / "rollouts.parquet") in message and "table 'rollouts'" in message
    assert "lacks column 'outcome' (str with values in ('success', " in message
    assert "column 'rmse_mm' (float64)" in message


def test_an_outcome_not_allowed_is_named():
    table = ROLLOUTS.frame([_rollout(), _rollout(rollout=1)]).assign(outcome=["success", "exploded"])
    with pytest.raises(ValueError, match=r"^run/rollouts\.parquet \(table 'rollouts'\): column 'outcome' holds "
                                         r"'exploded', expected one of \('success', 'collision', 'drop'"):
        ROLLOUTS.check(table, "run/rollouts.parquet")
    with pytest.raises(ValueError, match="column 'outcome' holds nan"):
        ROLLOUTS.check(table.assign(outcome=[None, "success"]), "run/rollouts.parquet")
    with pytest.raises(ValueError, match=r"table 'paths'.*column 'kind' holds 'replan', expected one of "
                                         r"\('plan', 'rollout'\)"):
        PATHS.frame([{"plan_id": "a", "variant": "v", "goal": 0, "plan_seed": 0, "kind": "replan", "rollout": -1,
                      "step": 0, "x_mm": 0.0, "y_mm": 0.0, "critic": math.nan, "outcome": ""}])
    assert set(PATHS.column("outcome").allowed) == {"", *OUTCOMES}
    assert ROLLOUTS.column("outcome").allowed == OUTCOMES


@pytest.mark.parametrize(("column", "values", "dtype"), [
    ("rmse_mm", ["1.5"], "str"),  # text in a float column
    ("steps_executed", [30.5], "float64"),  # a float (or an integer with a NaN) in an integer column
    ("success", [1], "int64"),  # an integer in a bool column
    ("plan_id", [3], "int64"),  # a number in a string column
])
def test_a_wrong_dtype_kind_is_named(column, values, dtype):
    table = ROLLOUTS.frame([_rollout()]).assign(**{column: values})
    expected = ROLLOUTS.column(column).dtype
    with pytest.raises(ValueError, match=rf"^sweep\.parquet \(table 'rollouts'\): column '{column}' has dtype "
                                         rf"{dtype}, expected {expected}"):
        ROLLOUTS.check(table, "sweep.parquet")


def test_what_still_fits():
    table = ROLLOUTS.frame([_rollout()])
    widened = table.assign(rollout=table["rollout"].astype(np.int32), rmse_mm=[2], note=["extra columns are kept"])
    assert ROLLOUTS.check(widened, "here") is widened
    old_plans = PLANS.frame([]).drop(columns=["last_improvement_iteration", "best_cost_trace"])
    row = {n: 0 for n in old_plans.columns} | {"plan_id": "a", "variant": "v", "status": "solved"}
    old = pd.DataFrame([row])  # a run from before the convergence columns
    assert PLANS.check(old, "old/plans.parquet") is old
    with pytest.raises(ValueError, match="column 'best_cost_trace' has dtype int64"):
        PLANS.check(old.assign(best_cost_trace=0), "old/plans.parquet")


def test_frame_rejects_rows_that_do_not_match():
    with pytest.raises(ValueError, match=r"table 'rollouts', row 1: missing columns \['outcome'\], unexpected "
                                         r"\['result'\]"):
        ROLLOUTS.frame([_rollout(), {**{k: v for k, v in _rollout().items() if k != "outcome"}, "result": "ok"}])
    with pytest.raises(ValueError, match=r"table 'sweep', row 0: 3 values for 7 columns"):
        schemas.MODEL_SWEEP.frame([("model", 1.0, 0)])
    with pytest.raises(ValueError, match=r"frame\(rows\) \(table 'rollouts'\): column 'steps_executed' has dtype"):
        ROLLOUTS.frame([_rollout(steps_executed=float("nan"))])


def test_schema_declarations():
    with pytest.raises(ValueError, match="duplicate"):
        TableSchema("t", (Column("a", "int64"), Column("a", "float64")))
    with pytest.raises(ValueError, match="unsupported dtype"):
        TableSchema("t", (Column("when", "datetime64[ns]"),)).frame([{"when": pd.Timestamp(0)}])
    assert schemas.FAILURES == ("collision", "drop", "overload", "limit", "missed_goal")
    assert schemas.PLANS.names[:4] == schemas.ROLLOUTS.names[:4] == schemas.PATHS.names[:4]
