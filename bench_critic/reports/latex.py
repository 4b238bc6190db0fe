r"""LaTeX for reports: every ``.tex`` a report writes is rendered by :func:`latex_table` (pandas' Styler) and
written by :func:`write_latex`.

The tables are booktabs tables (``\usepackage{booktabs}`` in the paper's preamble): ``\toprule``,
``\midrule`` and ``\bottomrule``, no vertical rules. Where columns form groups (a value and its 95 % interval;
success, RMSE, path length) the header has two rows: each group's label centred over its columns with a
``\cmidrule`` under it, then the columns' own labels. Cell text, column labels and group labels are escaped;
missing values print as ``--``. The output depends on the table only (byte-identical on rebuild).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from bench_critic.tracking.atomic import atomic_write_text
from bench_critic.tracking.tables import write_table

Header = str | tuple[str, str]  # a column's label, or (its group's label, its label)
Format = str | Callable[[Any], str]  # a format string ("{:.3f}") or a function of the cell's value
NA_REP = "--"
DEFAULT_FLOAT = "{:.4g}"  # floats a caller gave no format for


def _column_format(frame: pd.DataFrame) -> str:
    """Numbers right-aligned, everything else left-aligned."""
    return "".join("r" if pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_bool_dtype(dtype) else "l"
                   for dtype in frame.dtypes)


def _group_rules(pairs: list[tuple[str, str]]) -> str:
    r"""``\cmidrule``\ s under the labelled groups of consecutive columns (the runs Styler merges)."""
    rules, start = [], 0
    for i in range(1, len(pairs) + 1):
        if i == len(pairs) or pairs[i][0] != pairs[start][0]:
            if pairs[start][0]:
                rules.append(rf"\cmidrule(lr){{{start + 1}-{i}}}")
            start = i
    return " ".join(rules)


def latex_table(table: pd.DataFrame, headers: Mapping[str, Header] | None = None,
                formats: Mapping[str, Format] | None = None, column_format: str | None = None) -> str:
    """``table`` (its index is not printed) as a booktabs tabular.

    ``headers``: column -> its label, or (group label, label); the columns it names come first, in its order,
    the others follow under their own names. Consecutive columns with one group label share a header cell.
    ``formats``: column -> format of its cells (floats without one: 4 significant digits). ``column_format``:
    the tabular's column spec (default: ``r`` for numeric columns, ``l`` for the others).
    """
    headers, formats = dict(headers or {}), dict(formats or {})
    order = [c for c in headers if c in table.columns] + [c for c in table.columns if c not in headers]
    frame = table[order]
    pairs = [h if isinstance(h, tuple) else ("", str(h)) for h in (headers.get(c, str(c)) for c in order)]
    if len(set(pairs)) != len(pairs):
        raise ValueError(f"latex_table: two columns under one header in {pairs}")
    grouped = any(group for group, _ in pairs)
    labels = pd.MultiIndex.from_tuples(pairs) if grouped else pd.Index([label for _, label in pairs])
    formatter = {}
    for column, label in zip(order, labels, strict=True):
        if column in formats:
            formatter[label] = formats[column]
        elif pd.api.types.is_float_dtype(frame[column].dtype):
            formatter[label] = DEFAULT_FLOAT
    styler = (frame.set_axis(labels, axis=1).style.hide(axis="index")
              .format(formatter, na_rep=NA_REP, escape="latex")
              .format_index(escape="latex", axis=1))
    tex = styler.to_latex(column_format=column_format or _column_format(frame), hrules=True, multicol_align="c")
    if not grouped:
        return tex
    lines = tex.split("\n")
    top = lines.index(r"\toprule")
    lines.insert(top + 2, _group_rules(pairs))  # under the group row
    return "\n".join(lines)


def write_latex(table: pd.DataFrame, path: str | Path, headers: Mapping[str, Header] | None = None,
                formats: Mapping[str, Format] | None = None, column_format: str | None = None) -> Path:
    """Write :func:`latex_table` of ``table`` to ``path`` atomically; return ``path``."""
    return atomic_write_text(path, latex_table(table, headers, formats, column_format))


def write_report_table(table: pd.DataFrame, stem: str | Path, headers: Mapping[str, Header] | None = None,
                       formats: Mapping[str, Format] | None = None) -> None:
    """``<stem>.parquet``, ``<stem>.csv`` and ``<stem>.tex`` (:func:`write_latex`), each written atomically."""
    write_table(table, stem)
    write_latex(table, Path(stem).with_suffix(".tex"), headers, formats)
