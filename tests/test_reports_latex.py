"""Paper-ready outputs: the LaTeX of every report table (booktabs, grouped headers, escaping, ``--`` for NaN,
byte-identical on rebuild), the PDF twin of every figure (byte-identical on re-save) and Fig. 2a's one unit
per axis."""

from __future__ import annotations

import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from bench_critic.reports import model_sweep  # noqa: E402
from bench_critic.reports.common import save_fig  # noqa: E402
from bench_critic.reports.latex import latex_table, write_latex, write_report_table  # noqa: E402
from bench_critic.tracking import schemas  # noqa: E402
from bench_critic.tracking.atomic import atomic_write_json  # noqa: E402
from bench_critic.tracking.tables import write_table  # noqa: E402

SPECIALS = "a_b&c%d#e$f{g}h~i^j\\k"
ESCAPED = (r"a\_b\&c\%d\#e\$f\{g\}h\textasciitilde i\textasciicircum j\textbackslash k")


def _table() -> pd.DataFrame:
    return pd.DataFrame({"critic": ["H-CRITIC", SPECIALS], "n": [3, 4], "rate": [12.3456, float("nan")],
                         "rate_low": [10.0, float("nan")], "rate_high": [14.25, 20.0], "rmse": [1.23456, 2.5]})


HEADERS = {"critic": "critic_name", "n": "n #", "rate": ("success (%)", "mean"), "rate_low": ("success (%)", "CI low"),
           "rate_high": ("success (%)", "CI high"), "rmse": ("RMSE_mm & more", "mean")}
FORMATS = {"rate": "{:.1f}", "rate_low": "{:.1f}", "rate_high": "{:.1f}", "rmse": lambda x: f"{x:.2f}"}


def test_grouped_booktabs_table_with_escaping_and_dashes_for_nan():
    tex = latex_table(_table(), HEADERS, FORMATS)
    lines = tex.splitlines()
    assert lines[0] == r"\begin{tabular}{lrrrrr}" and lines[-1] == r"\end{tabular}" and tex.endswith("\n")
    # booktabs rules, once each and in order; no \hline, no vertical rules
    assert [line for line in lines if line in (r"\toprule", r"\midrule", r"\bottomrule")] == [
        r"\toprule", r"\midrule", r"\bottomrule"]
    assert r"\hline" not in tex and "|" not in lines[0]
    # two header rows: the groups centred over their columns, a rule under each labelled group, the labels
    assert lines[2] == r"\multicolumn{2}{c}{} & \multicolumn{3}{c}{success (\%)} & RMSE\_mm \& more \\"
    assert lines[3] == r"\cmidrule(lr){3-5} \cmidrule(lr){6-6}"
    assert lines[4] == r"critic\_name & n \# & mean & CI low & CI high & mean \\"
    # cells: the caller's formats, specials escaped, NaN as --
    assert lines[6] == r"H-CRITIC & 3 & 12.3 & 10.0 & 14.2 & 1.23 \\"
    assert lines[7] == ESCAPED + r" & 4 & -- & -- & 20.0 & 2.50 \\"
    assert "NA" not in tex and "nan" not in tex
    # every specials is escaped: no bare % _ # $ or & outside column separators, and braces balance
    assert not re.findall(r"(?<!\\)[%_#$]", tex)
    assert not re.findall(r"(?<!\\)&", tex.replace(" & ", " "))
    body = [line for line in lines if line.endswith(r"\\")]
    assert len(body) == 4
    assert tex.count("{") == tex.count("}")
    # deterministic
    assert latex_table(_table(), HEADERS, FORMATS) == tex


def test_flat_header_escapes_and_default_float_format():
    table = pd.DataFrame({"rate %": [12.3456, float("nan")], "what_~^": [SPECIALS, None], "ok": [True, False]})
    tex = latex_table(table)
    lines = tex.splitlines()
    assert lines[0] == r"\begin{tabular}{rll}" and lines[1] == r"\toprule" and r"\cmidrule" not in tex
    assert lines[2] == r"rate \% & what\_\textasciitilde \textasciicircum  & ok \\"
    assert lines[4] == r"12.35 & " + ESCAPED + r" & True \\" and lines[5] == r"-- & -- & False \\"


def test_header_order_and_columns_left_out_of_the_headers():
    table = pd.DataFrame({"a": [1], "b_lo": [0.5], "b": [1.5]})
    tex = latex_table(table, {"b": ("b", "est."), "b_lo": ("b", "low")})
    assert r"est. & low & a \\" in tex and r"1.5 & 0.5 & 1 \\" in tex
    with pytest.raises(ValueError, match="two columns under one header"):
        latex_table(table, {"a": "x", "b": "x"})


def test_empty_table_keeps_its_header():
    tex = latex_table(_table().iloc[:0], HEADERS, FORMATS)
    assert r"critic\_name & n \# & mean & CI low & CI high & mean \\" in tex
    assert tex.splitlines()[-3:] == [r"\midrule", r"\bottomrule", r"\end{tabular}"]


def test_written_tables_are_atomic_and_byte_identical_on_rebuild(tmp_path):
    write_report_table(_table(), tmp_path / "t", HEADERS, FORMATS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.parquet", "t.tex"]
    first = (tmp_path / "t.tex").read_bytes()
    assert first.decode() == latex_table(_table(), HEADERS, FORMATS)
    (tmp_path / "t.tex").unlink()
    write_latex(_table(), tmp_path / "t.tex", HEADERS, FORMATS)
    assert (tmp_path / "t.tex").read_bytes() == first
    assert not list(tmp_path.glob(".*.tmp"))


def _figure():
    fig, axes = plt.subplots(1, 2, figsize=(6, 3), constrained_layout=True)
    rng = np.random.default_rng(0)
    axes[0].plot([1, 2, 3], [3, 1, 2], "o-", label="a line")
    axes[0].fill_between([1, 2, 3], [2, 0, 1], [4, 2, 3], alpha=0.3)
    axes[0].set_ylabel("error (mm)")
    axes[0].legend()
    im = axes[1].imshow(rng.random((6, 6)), cmap="magma")
    axes[1].scatter(*rng.random((2, 50)) * 5, s=2, rasterized=True)
    fig.colorbar(im, ax=axes[1], label="load (N)")
    fig.suptitle("95 % -- a title")
    return fig


def test_figure_has_a_byte_identical_pdf_twin(tmp_path):
    assert save_fig(_figure(), tmp_path / "a" / "fig.png") == tmp_path / "a" / "fig.png"
    save_fig(_figure(), tmp_path / "b" / "fig.png")
    for run in ("a", "b"):
        assert sorted(p.name for p in (tmp_path / run).iterdir()) == ["fig.pdf", "fig.png"]  # no temporaries
    png, pdf = (tmp_path / "a" / "fig.png").read_bytes(), (tmp_path / "a" / "fig.pdf").read_bytes()
    assert png[:4] == b"\x89PNG" and pdf[:5] == b"%PDF-" and pdf.rstrip().endswith(b"%%EOF")
    assert (tmp_path / "b" / "fig.png").read_bytes() == png
    assert (tmp_path / "b" / "fig.pdf").read_bytes() == pdf
    assert b"/CreationDate" not in pdf and b"/ModDate" not in pdf
    assert b"/Type3" not in pdf and b"/FontFile2" in pdf  # TrueType fonts, embedded
    assert not plt.get_fignums()  # closed


def test_fig2a_has_one_unit_per_axis(tmp_path, monkeypatch):
    run = tmp_path / "run"
    run.mkdir()
    atomic_write_json(run / "manifest.json", {
        "scenario": "model_data_sweep", "profile": "quick", "command": "bench-critic run x.yaml", "hash": "h",
        "seed": 1, "git": {"commit": "c", "dirty": False}, "resolved": {"hand": {"model": "padded"}}})
    metrics = {"one_step_rmse_position_mm": 0.1, "one_step_rmse_load_left_n": 0.03, "rollout_rmse_mm_h1": 0.1,
               "rollout_rmse_mm_h10": 1.0}
    rows = [{"predictor": "model", "fraction": f, "seed": s, "episodes": int(40 * f), "transitions": int(4000 * f),
             "metric": m, "value": v / f ** 0.2 + 0.01 * s} for f in (0.25, 1.0) for s in (0, 1)
            for m, v in metrics.items()]
    rows += [{"predictor": p, "fraction": 1.0, "seed": 0, "episodes": 40, "transitions": 4000, "metric": m,
              "value": v} for p, k in (("zero-change", 2.0), ("constant-velocity", 0.5))
             for m, v in (("one_step_rmse_position_mm", 0.1 * k), ("one_step_rmse_load_left_n", 0.03 * k))]
    write_table(schemas.MODEL_SWEEP.frame(rows), run / "sweep")
    figures = []

    def keep(fig, path):
        figures.append(fig)
        return save_fig(fig, path)

    monkeypatch.setattr(model_sweep, "save_fig", keep)
    model_sweep.write_model_sweep_report(run)
    (fig,) = figures
    axes = [ax for ax in fig.axes if ax.get_ylabel()]
    units = [re.findall(r"\(([^()]*)\)", ax.get_ylabel()) for ax in axes]
    assert units == [["mm"], ["N"], ["mm"]]
    assert all(ax.get_xlabel() == "% of H_model episodes used for training" for ax in axes)
    # the model and the two baselines on each one-step panel, the two horizons on the open-loop one
    assert [len(ax.get_lines()) for ax in axes] == [3, 3, 2]
    assert (run / "fig2a.pdf").read_bytes()[:5] == b"%PDF-"
    tex = (run / "summary.tex").read_text()
    assert r"\multicolumn{3}{c}{mean, 95 \% t interval over seeds}" in tex and r"\toprule" in tex
    assert r"25 & one\_step\_rmse\_load\_left\_n & 2 & " in tex
