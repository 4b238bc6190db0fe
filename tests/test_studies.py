"""Script-made studies: their manifest, and ``bench-critic report`` dispatching to their report builders."""

from __future__ import annotations

import json

import pytest

from bench_critic.cli import main
from bench_critic.registry import RegistryError
from bench_critic.reports.studies import STUDIES, Study, write_study_manifest


def test_a_study_manifest_records_the_command_commit_sources_and_fields(tmp_path):
    source = {"repository": "owner/repo", "path": "a/b.txt", "commit": "0" * 40, "sha256": "f" * 64}
    manifest = write_study_manifest(tmp_path, "paper_anchor", "python scripts/paper_anchor.py --out x", [source],
                                    started=1.0, seed=0)
    stored = json.loads((tmp_path / "manifest.json").read_text())
    assert stored == manifest
    assert stored["kind"] == "paper_anchor" and stored["status"] == "complete"
    assert stored["made_by"] == "scripts/paper_anchor.py" and stored["sources"] == [source]
    assert stored["seed"] == 0 and stored["started_utc"] == "1970-01-01T00:00:01Z" and stored["wall_s"] > 0
    assert set(stored) >= {"git", "packages", "host", "command", "finished_utc"}


def test_an_unknown_study_is_refused_by_name(tmp_path):
    with pytest.raises(RegistryError, match="unknown script-made study 'nope'"):
        write_study_manifest(tmp_path, "nope", "x")
    assert not (tmp_path / "manifest.json").exists()


def test_report_dispatches_a_study_to_its_builder(tmp_path):
    seen = []

    def rebuild(out_dir):
        seen.append(out_dir)
        (out_dir / "README.md").write_text("rebuilt\n")
        return "rebuilt"

    STUDIES.register("toy_study", Study(rebuild, "scripts/toy.py"))
    try:
        run = tmp_path / "study"
        run.mkdir()
        write_study_manifest(run, "toy_study", "python scripts/toy.py")
        assert main(["report", str(run), "--out", str(tmp_path / "out")]) == 0
        assert seen == [tmp_path / "out"] and (tmp_path / "out" / "README.md").read_text() == "rebuilt\n"
    finally:
        STUDIES.unregister("toy_study")


def test_report_refuses_a_manifest_of_no_known_kind_naming_the_file(tmp_path, capsys):
    run = tmp_path / "odd"
    run.mkdir()
    (run / "manifest.json").write_text(json.dumps({"kind": "mystery", "status": "complete"}))
    assert main(["report", str(run)]) != 0
    err = capsys.readouterr().err
    assert f"{run}/manifest.json: kind: 'mystery'" in err and "sim_to_real" in err and "planning" in err
