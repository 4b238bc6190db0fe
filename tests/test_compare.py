"""``bench-critic compare``: finished planning runs gathered into one table keyed by what was run, whose numbers
are the runs' own."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from bench_critic.cli import main
from bench_critic.reports.compare import KEYS, compare
from bench_critic.tracking.tables import read_table

from conftest import ROOT

HORSESHOE, FIVE_GOALS = ROOT / "results/horseshoe/default", ROOT / "results/five_goals/default"


def test_two_runs_give_one_row_per_variant_with_their_own_numbers():
    table, skipped = compare([HORSESHOE, FIVE_GOALS, ROOT / "results/critic_map/default"])
    assert len(skipped) == 1 and "critic_map" in skipped[0] and "not a planning run" in skipped[0]
    assert not table.duplicated(KEYS).any()
    horseshoe = table[table["scenario"] == "horseshoe"].set_index("variant")
    assert list(horseshoe.index) == ["STANDARD", "CRITIC", "H-CRITIC", "EXACT-GP", "ENSEMBLE", "MC-DROPOUT",
                                     "H-CRITIC-R"]
    assert horseshoe.loc["H-CRITIC", ["cost", "critic", "planner", "hand"]].tolist() == [
        "moving_average", "H-CRITIC", "tree", "padded"]
    assert horseshoe.loc["STANDARD", ["cost", "critic"]].tolist() == ["path_length", ""]
    # every horseshoe plan was rolled out 10 times: the mean over plans is the pooled rollout rate of the report
    summary = read_table(HORSESHOE / "summary").set_index("variant")
    assert horseshoe["success_pct"].to_dict() == pytest.approx(summary["success_rate_pct"].to_dict())
    paired = read_table(HORSESHOE / "paired").set_index("variant")
    for column, theirs in (("diff_pts", "success_diff_pts"), ("diff_ci_low", "ci_low_pts"), ("p_value", "p_value")):
        assert horseshoe.loc[paired.index, column].to_numpy() == pytest.approx(paired[theirs].to_numpy())
    assert pd.isna(horseshoe.loc["STANDARD", "diff_pts"])
    assert set(table.loc[table["scenario"] == "five_goals", "variant"]) == {"STANDARD", "H-CRITIC"}


def test_the_command_writes_the_table_and_a_leaderboard(tmp_path, capsys):
    assert main(["compare", str(HORSESHOE), str(FIVE_GOALS), "--out", str(tmp_path)]) == 0
    text = (tmp_path / "README.md").read_text()
    assert "## horseshoe (padded hand, default profile, planner tree" in text and "## five_goals" in text
    assert "| H-CRITIC | moving_average | H-CRITIC | 20 (20) | 81.5 [" in text
    assert len(read_table(tmp_path / "comparison")) == 9
    assert main(["compare", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 1
    assert "no finished planning run" in capsys.readouterr().err


def test_the_leaderboard_says_what_each_run_cost(tmp_path):
    from bench_critic.reports.costs import costs_markdown, run_costs

    run = tmp_path / "run"
    run.mkdir()
    (run / "manifest.json").write_text(json.dumps({
        "kind": "planning", "host": {"cpu": "AMD EPYC", "cores": 2}, "stages": {"prepare": 30.0, "plan": 570.0},
        "resources": {"plan": {"cells_cpu_s": 1000.0, "worker_peak_rss_mb": 812.4}},
        "driver": {"cpu_s": 40.0, "peak_rss_mb": 1500.0}}))
    pd.DataFrame({"plan_id": ["a", "b"], "cell_s": [60.0, 120.0]}).to_parquet(run / "plans.parquet")
    (run / "report.md").write_text("not a table")  # reports and figures are not counted
    old = tmp_path / "old"
    old.mkdir()
    (old / "manifest.json").write_text(json.dumps({"kind": "model_data_sweep", "host": "vm", "stages": {"a": 6.0}}))
    costs = run_costs([run, old, tmp_path / "nothing"]).set_index("kind")
    assert list(costs.index) == ["planning", "model_data_sweep"]  # a directory without a manifest is left out
    p = costs.loc["planning"]
    assert (p["wall_s"], p["cell_worker_s"], p["worker_peak_rss_mb"], p["driver_peak_rss_mb"]) == (600, 180, 812.4,
                                                                                                   1500)
    assert p["files"] == 1 and p["bytes"] == (run / "plans.parquet").stat().st_size
    text = "\n".join(costs_markdown(run_costs([run, old])))
    assert "| AMD EPYC, 2 cores | 10.0 | 3.0 | 812 | 1,500 |" in text
    assert "| model_data_sweep | vm | 0.1 | -- | not recorded | not recorded | 0.0 (0) |" in text
    manifest = json.loads((run / "manifest.json").read_text())  # a run grown from another: its cells counted
    manifest.update(cells={"plan": {"total": 2, "reused": 1}}, adopted={"cells": {"plan": 1}})
    (run / "manifest.json").write_text(json.dumps(manifest))
    assert "| AMD EPYC, 2 cores | 10.0 (1 of its 2 cells adopted) | 3.0 | 812 |" in "\n".join(
        costs_markdown(run_costs([run])))
