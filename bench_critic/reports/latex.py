"""LaTeX for reports: escaping, a plain tabular of any summary table, and writing a report table three ways."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.tracking.atomic import atomic_write_text
from bench_critic.tracking.tables import write_table

_TEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def tex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped (for a tabular cell)."""
    return "".join(_TEX_ESCAPES.get(ch, ch) for ch in str(text))


def _cell(value) -> str:
    if isinstance(value, (float, np.floating)):
        return "NA" if not np.isfinite(value) else f"{value:.4g}"
    return tex_escape(value)


def latex_tabular(table: pd.DataFrame) -> str:
    """``table`` as a plain LaTeX tabular (one header row of its columns; NaN as NA; floats to 4 digits)."""
    spec = "l" * len(table.columns)
    lines = [rf"\begin{{tabular}}{{{spec}}}", r"\hline", " & ".join(tex_escape(c) for c in table.columns) + r" \\",
             r"\hline"]
    lines += [" & ".join(_cell(v) for v in row) + r" \\" for row in table.itertuples(index=False)]
    lines += [r"\hline", r"\end{tabular}", ""]
    return "\n".join(lines)


def write_report_table(table: pd.DataFrame, stem: str | Path) -> None:
    """``<stem>.parquet``, ``<stem>.csv`` and ``<stem>.tex``, each written atomically."""
    write_table(table, stem)
    atomic_write_text(Path(stem).with_suffix(".tex"), latex_tabular(table))
