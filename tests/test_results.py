"""The committed results stand alone: each rebuilds its report byte-identically from what is committed, and a
planning result's recording (committed when at most COMMIT_LIMIT_BYTES) opens with ``bench-critic replay``."""

from __future__ import annotations

import filecmp
import shutil

import pytest

from bench_critic.cli import main
from bench_critic.reports.studies import STUDIES
from bench_critic.tracking.recording import COMMIT_LIMIT_BYTES
from bench_critic.tracking.rundir import read_manifest

from conftest import ROOT

# Each study's default-profile result, and its run on the real hand's recordings (``real-t42``) where there is one.
RESULTS = sorted(p for pattern in ("*/default", "*/real-t42") for p in (ROOT / "results").glob(pattern)
                 if (p / "manifest.json").is_file())
PLANNING = [p for p in RESULTS if read_manifest(p)["kind"] in ("planning", "plan_ranking")]
# The studies a script makes from files no scenario names (the authors' recordings and per-plan results): their
# tables and manifest are committed, and ``bench-critic report`` rebuilds them like a run directory.
STUDY_RESULTS = sorted(p.parent for pattern in ("*/manifest.json", "*/*/manifest.json")
                       for p in (ROOT / "results").glob(pattern) if read_manifest(p.parent)["kind"] in STUDIES)
# Reports whose rebuild takes long (bootstrap intervals over many plans) are rebuilt by tests/test_kinds.py's
# shrunk runs instead; the others are rebuilt here from the committed files.
SLOW = {"plan_ranking", "plan_ranking_repaired"}


def test_there_are_committed_results():
    assert len(RESULTS) >= 10 and len(PLANNING) >= 4


@pytest.mark.parametrize("result", [p for p in RESULTS if p.parent.name not in SLOW],
                         ids=lambda p: p.parent.name if p.name == "default" else f"{p.parent.name}/{p.name}")
def test_a_committed_report_rebuilds_byte_identically(result, tmp_path):
    out = tmp_path / "rebuilt"
    assert main(["report", str(result), "--out", str(out)]) == 0
    rebuilt = sorted(p.name for p in out.iterdir() if p.suffix in (".md", ".csv", ".tex", ".png", ".pdf"))
    assert "report.md" in rebuilt or "summary.md" in rebuilt
    match, mismatch, errors = filecmp.cmpfiles(result, out, rebuilt, shallow=False)
    assert mismatch == [] and errors == []


def test_every_script_made_study_has_a_committed_result():
    assert sorted({read_manifest(p)["kind"] for p in STUDY_RESULTS}) == sorted(STUDIES.names())


@pytest.mark.parametrize("result", STUDY_RESULTS, ids=lambda p: str(p.relative_to(ROOT / "results")))
def test_a_script_made_study_rebuilds_byte_identically(result, tmp_path):
    """From its tables and manifest alone: the README and figures are removed from a copy, which is then rebuilt."""
    manifest = read_manifest(result)
    assert manifest["status"] == "complete" and manifest["git"]["commit"] and manifest["git"]["dirty"] is False
    for source in manifest["sources"]:  # each file read in place is named with its repository, commit and sha256
        assert {"repository", "path", "commit", "sha256"} <= set(source)
    copy = tmp_path / result.name
    shutil.copytree(result, copy)
    outputs = sorted(p.name for p in copy.iterdir() if p.suffix in (".md", ".png", ".pdf"))
    assert "README.md" in outputs
    for name in outputs:
        (copy / name).unlink()
    assert main(["report", str(copy)]) == 0
    files = sorted(p.name for p in result.iterdir() if p.suffix in (".md", ".csv", ".png", ".json"))
    match, mismatch, errors = filecmp.cmpfiles(result, copy, files, shallow=False)
    assert mismatch == [] and errors == []


@pytest.mark.parametrize("result", PLANNING, ids=lambda p: p.parent.name)
def test_a_planning_result_carries_its_recording_or_says_why_not(result, capsys):
    recording = result / "recording.rrd"
    code = main(["replay", str(result), "--print-only"])
    captured = capsys.readouterr()
    if recording.is_file():
        assert recording.stat().st_size <= COMMIT_LIMIT_BYTES
        assert code == 0 and str(recording) in captured.out
    else:
        assert read_manifest(result).get("recording_bytes", COMMIT_LIMIT_BYTES + 1) > COMMIT_LIMIT_BYTES
        limit = COMMIT_LIMIT_BYTES // 2**20
        assert code == 1 and f"committed results carry their recording only up to {limit} MB" in captured.err


def test_the_committed_horseshoe_recording_has_the_readable_blueprint():
    """The committed default-profile horseshoe opens on a 2-D panel per variant (each with its own variant's plans),
    the 3-D hands of the rollouts with detail (those of hand_poses.parquet), the loads and the errors; its entity
    paths name variant, plan seed and rollout; the hand and the end markers are there; it fits the issue's 20 MB."""
    from bench_critic.tracking.recording import blueprint_views, recording_summary
    from bench_critic.tracking.recording_layout import hand_entity, rollout_entity
    from bench_critic.tracking.tables import read_table

    result = ROOT / "results" / "horseshoe" / "default"
    plans, poses = read_table(result / "plans"), read_table(result / "hand_poses")
    variants = list(dict.fromkeys(plans["variant"]))
    views = blueprint_views(result / "recording.rrd")
    panels = {v["name"]: v for v in views if v["class"] == "2D"}
    assert sorted(panels) == sorted(variants) and len(variants) == 7
    assert all(f"/world/g0/{name}/**" in v["contents"] for name, v in panels.items())
    assert [v["origin"] for v in views if v["class"] == "3D"] == ["/hand/g0"]
    assert {"/loads/g0", "/actions/g0", "/errors"} <= {v["origin"] for v in views if v["class"] == "TimeSeries"}
    summary = recording_summary(result / "recording.rrd")
    entities = set(summary["entity_paths"])
    chosen = poses.drop_duplicates(["plan_id", "rollout"])
    assert summary["hands"] == len(chosen) == len(variants) and summary["hand_steps"] == len(poses)
    assert all(f"{hand_entity(0, r.variant, r.plan_seed, r.rollout)}/fingers" in entities
               for r in chosen.itertuples(index=False))
    rolled = read_table(result / "rollouts")
    assert summary["rollouts"] == summary["ends"] == len(rolled)
    assert all(rollout_entity(0, r.variant, r.plan_seed, r.rollout) in entities for r in rolled.itertuples(index=False))
    assert (result / "recording.rrd").stat().st_size <= COMMIT_LIMIT_BYTES


def test_at_least_one_committed_recording_replays():
    assert any((p / "recording.rrd").is_file() for p in PLANNING)


def test_a_result_without_a_manifest_or_recording_gets_a_clear_message(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nowhere"), "--print-only"]) == 1
    assert "no such run directory" in capsys.readouterr().err
    shutil.copy(RESULTS[0] / "manifest.json", tmp_path / "manifest.json")
    assert main(["replay", str(tmp_path), "--print-only"]) == 1
    assert "recording" in capsys.readouterr().err


def test_the_committed_leaderboard_is_what_compare_makes_of_the_committed_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the table names each run by its path relative to the repository
    runs = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "results").glob("*/default"))
    command = "bench-critic compare results/*/default --out results"
    assert main(["compare", *runs, "--out", str(tmp_path), "--command-line", command]) == 0
    for name in ("README.md", "comparison.csv"):
        assert (tmp_path / name).read_text() == (ROOT / "results" / name).read_text(), name
