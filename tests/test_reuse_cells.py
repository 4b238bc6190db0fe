"""A study grown to more seeds and arms takes the cells another run already computed (``run --reuse-cells``), and
its tables are those of a run that computed every cell; a donor it cannot take from is refused, saying why."""

from __future__ import annotations

import json

import pytest
from test_runs import TINY, assert_same, run, tables

from bench_critic.cli import main
from bench_critic.executors import SerialExecutor
from bench_critic.experiments import get_kind
from bench_critic.reports.common import report_header
from bench_critic.scenario import ScenarioError
from bench_critic.tracking.reuse import Donor, reused_cells
from bench_critic.tracking.rundir import RunDir, read_manifest

from conftest import SCENARIOS, suite_quick

SMALL = {"planning": {**TINY["planning"], "variants": ["STANDARD"], "seeds": 1}}


@pytest.fixture(scope="module")
def tiny_planning():
    return suite_quick(TINY)


def test_a_grown_study_adopts_the_donors_cells_and_equals_a_whole_run(tiny_planning, quick_cache, quick_data,
                                                                        tmp_path):
    small = suite_quick(SMALL)  # one seed of one arm: the study before it grew
    donor = run(small, tmp_path / "donor", quick_cache, SerialExecutor())
    grown = RunDir.create(tiny_planning, "test", tmp_path / "grown")
    grown.donor = Donor(donor.path, tiny_planning)
    get_kind("planning").run(tiny_planning, grown, quick_cache, SerialExecutor())
    grown.complete()
    manifest = read_manifest(grown.path)
    assert manifest["cells"]["plan_and_roll_out"] == {"total": 4, "reused": 1}  # STANDARD/g0/s0 came from the donor
    assert manifest["adopted"]["cells"] == {"plan_and_roll_out": 1}
    assert manifest["adopted"]["git"] == read_manifest(donor.path)["git"]
    # A resume given the donor again finds the adopted cells stored already, and keeps counting them as adopted.
    assert Donor(donor.path, tiny_planning).record(manifest["adopted"])["cells"] == {"plan_and_roll_out": 1}
    kept = json.loads(next((donor.path / "cells" / "plan_and_roll_out").glob("*.json")).read_text())
    copied = [json.loads(f.read_text()) for f in (grown.path / "cells" / "plan_and_roll_out").glob("*.json")]
    assert kept in copied  # the donor's cell, its measured cost with it, now this run's own
    whole = run(tiny_planning, tmp_path / "whole", quick_cache, SerialExecutor())
    assert_same(tables(whole.path), tables(grown.path))
    report = (grown.path / "report.md").read_text()
    digest = donor.manifest["hash"]
    assert f"1 of its 4 cells were taken with `--reuse-cells` from the run `{donor.path}` (hash `{digest}`" in report
    assert "--reuse-cells" not in "\n".join(report_header(read_manifest(whole.path), "x"))


def test_the_report_traces_adopted_cells_back_through_each_donor():
    first = {"from": "runs/a", "hash": "aa", "git": {"commit": "c1", "dirty": False},
             "cells": {"plan_and_roll_out": 140}}
    second = {"from": "runs/b", "hash": "bb", "git": {"commit": "c2", "dirty": True},
              "cells": {"plan_and_roll_out": 350}, "adopted": first}
    manifest = {"scenario": "s", "profile": "default", "command": "c", "hash": "cc", "seed": 1, "git": {},
                "adopted": second, "cells": {"plan_and_roll_out": {"total": 490, "reused": 350}}}
    header = "\n".join(report_header(manifest, "Planning"))
    assert ("350 of its 490 cells were taken with `--reuse-cells` from the run `runs/b` (hash `bb`, commit `c2` "
            "(dirty)); that run had itself taken 140 of its cells from the run `runs/a` (hash `aa`, commit `c1`). The "
            "rest were computed here.") in header


def test_a_donor_that_differs_elsewhere_or_ran_elsewhere_is_refused(tiny_planning, tmp_path, capsys):
    other = suite_quick({"planning": {**SMALL["planning"], "planner": {"iterations": 700}}})
    RunDir.create(other, "test", tmp_path / "other")
    with pytest.raises(ValueError, match=r"differs in planning\.planner\.iterations \(700 there, 600 here\)"):
        Donor(tmp_path / "other", tiny_planning)
    RunDir.create(suite_quick(SMALL), "test", tmp_path / "empty")
    with pytest.raises(ValueError, match="holds no cells of the variants both runs share"):
        Donor(tmp_path / "empty", tiny_planning)
    path = tmp_path / "empty" / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["host"]["cpu"] = "Some Other CPU"
    path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="manifest's cpu is 'Some Other CPU'.*cells computed elsewhere"):
        Donor(tmp_path / "empty", tiny_planning)
    renamed = suite_quick({"planning": {**SMALL["planning"], "variants": [
        {"name": "STANDARD", "cost": {"name": "path_length"}, "planner": {"iterations": 500}}]}})
    RunDir.create(renamed, "test", tmp_path / "renamed")
    with pytest.raises(ValueError, match="no variant is in both runs with the same specification"):
        Donor(tmp_path / "renamed", tiny_planning)
    # Every plan is scored by the yardstick (H-CRITIC) where some variant plans with it: a donor without one
    # holds cells without that score.
    with pytest.raises(ValueError, match="differ from this run's in whether some variant plans with H-CRITIC"):
        Donor(tmp_path / "other", suite_quick({"planning": {**TINY["planning"], "variants": ["STANDARD", "H-CRITIC"],
                                                            "planner": {"iterations": 700}}}))
    with pytest.raises(ScenarioError, match="the run's own directory"):
        reused_cells(str(tmp_path / "other"), tiny_planning, tmp_path / "other")
    with pytest.raises(ScenarioError, match=f"--reuse-cells {tmp_path / 'nowhere'}: .*not a run directory"):
        reused_cells(str(tmp_path / "nowhere"), tiny_planning)
    # On the command line: refused before any work, naming the option.
    code = main(["run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", "--reuse-cells",
                 str(tmp_path / "other"), "--cache-dir", str(tmp_path / "cache"), "--no-progress",
                 "--out", str(tmp_path / "new")])
    assert code == 2 and f"--reuse-cells {tmp_path / 'other'}: the donor's scenario differs" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists() and not (tmp_path / "new").exists()
