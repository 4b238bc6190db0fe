"""Tidy result tables, stored twice: parquet (typed) and CSV (for people and diffs)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from bench_critic.tracking.atomic import atomic_write

if TYPE_CHECKING:
    from bench_critic.tracking.schemas import TableSchema


def write_table(table: pd.DataFrame, stem: str | Path, csv: bool = True) -> tuple[Path, Path | None]:
    """Write ``<stem>.parquet`` and (unless ``csv`` is false: large per-sample tables) ``<stem>.csv``."""
    stem = Path(stem)
    parquet = atomic_write(stem.with_suffix(".parquet"), lambda p: table.to_parquet(p, index=False))
    if not csv:
        return parquet, None
    out = atomic_write(stem.with_suffix(".csv"), lambda p: table.to_csv(p, index=False, float_format="%.6g"))
    return parquet, out


def read_table(stem: str | Path, schema: TableSchema | None = None) -> pd.DataFrame:
    """Read ``<stem>.parquet``; with a ``schema``, check it (:meth:`TableSchema.check`: a ``ValueError`` naming
    the file when it does not fit; an empty table stored without columns comes back with the declared ones)."""
    path = Path(stem).with_suffix(".parquet")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such table (a run directory stores its tables as parquet files; a copy "
                                "without them cannot be rebuilt from)")
    table = pd.read_parquet(path)
    return table if schema is None else schema.check(table, str(path))
