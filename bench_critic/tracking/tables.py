"""Tidy result tables, stored twice: parquet (typed) and CSV (for people and diffs)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench_critic.tracking.atomic import atomic_write


def write_table(table: pd.DataFrame, stem: str | Path) -> tuple[Path, Path]:
    """Write ``<stem>.parquet`` and ``<stem>.csv`` atomically."""
    stem = Path(stem)
    parquet = atomic_write(stem.with_suffix(".parquet"), lambda p: table.to_parquet(p, index=False))
    csv = atomic_write(stem.with_suffix(".csv"), lambda p: table.to_csv(p, index=False, float_format="%.6g"))
    return parquet, csv


def read_table(stem: str | Path) -> pd.DataFrame:
    """Read ``<stem>.parquet``."""
    return pd.read_parquet(Path(stem).with_suffix(".parquet"))
