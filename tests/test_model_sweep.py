import json

import pandas as pd

from bench_critic.reports.model_sweep import write_model_sweep_report
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS
from test_cli_collect import bench_critic


def test_model_sweep_quick_end_to_end_and_report_rebuild(tmp_path, quick_cache, quick_data):
    # The suite's quick data (the same data key): the session's cache holds them, so the run collects nothing.
    res = bench_critic("run", str(SCENARIOS / "model_data_sweep.yaml"), "--profile", "quick", "--workers", "2",
                       "--no-progress", "--cache-dir", str(quick_cache), "--out", "run", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    run = tmp_path / "run"
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["kind"] == "model_data_sweep"
    assert manifest["packages"]["torch"].startswith("2.13.0") and manifest["resolved"]["seed"] == 1
    table = read_table(run / "sweep")
    model = table[table["predictor"] == "model"]
    # one row per (fraction, seed, metric): 2 fractions x 2 seeds x (5 one-step + 3 horizons)
    assert len(model) == 2 * 2 * 8
    assert not model["value"].isna().any()
    assert set(table["predictor"]) == {"model", "zero-change", "constant-velocity", "classifier"}
    auc = table[(table["predictor"] == "classifier") & (table["metric"] == "auc")]["value"].item()
    assert 0.5 < auc <= 1.0
    # more data -> more transitions; open-loop error grows with the horizon
    sizes = model.groupby("fraction")["transitions"].median()
    assert sizes[1.0] > sizes[0.25]
    h = model[model["metric"].str.startswith("rollout")].groupby("metric")["value"].mean()
    assert h["rollout_rmse_mm_h20"] > h["rollout_rmse_mm_h1"]
    assert (run / "fig2a.png").read_bytes()[:4] == b"\x89PNG"
    report = (run / "report.md").read_text()
    summary = pd.read_csv(run / "summary.csv")
    assert "| 25 |" in report and "| 100 |" in report and "ROC AUC" in report
    # the report is rebuilt from the stored table alone, identically
    for name in ("report.md", "summary.csv", "summary.tex", "fig2a.png"):
        (run / name).unlink()
    assert write_model_sweep_report(run) == report
    pd.testing.assert_frame_equal(pd.read_csv(run / "summary.csv"), summary)
    rebuilt = bench_critic("report", str(run), cwd=tmp_path)
    assert rebuilt.returncode == 0, rebuilt.stderr
