"""What each run cost, from what its directory holds: the machine that made it, the wall time of its stages (as run:
with the caches it found), the worker-seconds of its cells (a planning run's plans table, ``cell_s``), the peak
memory its manifest recorded (runs made before the manifest recorded ``resources`` and ``driver`` give none) and
the bytes of its data files (tables and recording: ``DATA_SUFFIXES``; their CSV twins, reports and figures left
out, so a reworded report does not change the table). The leaderboard (reports/compare.py) prints it for every run
it is given.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.reports.common import fmt_number, md_cell

DATA_SUFFIXES = (".parquet", ".rrd")
COLUMNS = ["run", "kind", "machine", "wall_s", "stages", "cells", "adopted_cells", "cell_worker_s",
           "worker_peak_rss_mb", "driver_peak_rss_mb", "bytes", "files"]


def run_cost(run_dir: str | Path) -> dict | None:
    """One run's costs (``COLUMNS``); None where the directory holds no manifest."""
    run_dir = Path(run_dir)
    path = run_dir / "manifest.json"
    if not path.is_file():
        return None
    m = json.loads(path.read_text())
    stages = {k: float(v) for k, v in (m.get("stages") or {}).items() if isinstance(v, int | float)}
    host = m.get("host") or {}
    machine = f"{host.get('cpu', '?')}, {host.get('cores', '?')} cores" if isinstance(host, dict) else str(host)
    worker_s = float("nan")
    if (run_dir / "plans.parquet").is_file():
        plans = pd.read_parquet(run_dir / "plans.parquet")
        if "cell_s" in plans:
            worker_s = float(plans["cell_s"].sum())
    resources = m.get("resources") or {}
    peaks = [float(r["worker_peak_rss_mb"]) for r in resources.values()
             if isinstance(r, dict) and r.get("worker_peak_rss_mb") is not None]
    driver = (m.get("driver") or {}).get("peak_rss_mb")
    files = [p for p in run_dir.rglob("*") if p.is_file() and p.suffix in DATA_SUFFIXES]
    adopted = m.get("adopted") or {}  # cells taken from earlier runs (run --reuse-cells): their wall time is theirs
    return {"run": str(run_dir), "kind": str(m.get("kind", "?")), "machine": machine, "wall_s": sum(stages.values()),
            "stages": len(stages), "cells": sum(int(c.get("total", 0)) for c in (m.get("cells") or {}).values()),
            "adopted_cells": sum(int(n) for n in (adopted.get("cells") or {}).values()), "cell_worker_s": worker_s,
            "worker_peak_rss_mb": max(peaks) if peaks else np.nan,
            "driver_peak_rss_mb": float(driver) if driver is not None else np.nan,
            "bytes": sum(p.stat().st_size for p in files), "files": len(files)}


def run_costs(run_dirs) -> pd.DataFrame:
    """``run_cost`` of each directory that holds a manifest, in the order given."""
    rows = [r for r in (run_cost(d) for d in run_dirs) if r is not None]
    return pd.DataFrame(rows, columns=COLUMNS)


def _minutes(seconds: float) -> str:
    return fmt_number(seconds / 60, 1) if np.isfinite(seconds) else "--"


def _mb(value: float) -> str:
    return f"{value:,.0f}" if np.isfinite(value) else "not recorded"


def costs_markdown(costs: pd.DataFrame) -> list[str]:
    """The table of ``run_costs``, one row per run."""
    lines = ["## What each run cost", "",
             "On the machine that made it, as it ran (with the data, models and critics it found in the cache): the "
             "wall time of its stages, the worker-seconds of its planning cells, the peak resident memory of a "
             "worker and of the driver where the manifest records them (runs from before it did say so), and the "
             "bytes of its tables and recording committed here. A run grown from an earlier one (`run "
             "--reuse-cells`) took some cells from it: its wall time is its own, its cells' worker time all of "
             "theirs.", "",
             "| run | kind | machine | wall (min) | cells, worker (min) | worker peak (MB) | driver peak (MB) | "
             "tables and recording (MB, files) |", "|---|---|---|---|---|---|---|---|"]
    for r in costs.itertuples(index=False):
        grown = f" ({r.adopted_cells} of its {r.cells} cells adopted)" if r.adopted_cells else ""
        lines.append(f"| {md_cell(r.run)} | {r.kind} | {md_cell(r.machine)} | {_minutes(r.wall_s)}{grown} | "
                     f"{_minutes(r.cell_worker_s)} | {_mb(r.worker_peak_rss_mb)} | {_mb(r.driver_peak_rss_mb)} | "
                     f"{r.bytes / 1e6:.1f} ({r.files}) |")
    return [*lines, ""]
