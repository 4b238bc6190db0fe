"""Run directories of the planning experiment: resume after a kill, same seed -> same tables, Ray = local."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from bench_critic.cli import main
from bench_critic.executors import SerialExecutor
from bench_critic.experiments import get_kind
from bench_critic.scenario import load_scenario
from bench_critic.tracking.atomic import TMP_SUFFIX
from bench_critic.tracking.rundir import RunDir, holds_run, read_manifest
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS, suite_quick

# Wall-clock figures differ between any two runs; everything else must not.
TIMING = ["plan_time_s", "nodes_per_s", "time_to_first_s", "best_cost_trace", "setup_s", "planning_s",
          "execution_s", "cell_s"]
TINY = {"planning": {"variants": ["STANDARD", "CRITIC"], "seeds": 2, "rollouts": 2, "planner": {"iterations": 600}}}


@pytest.fixture(scope="module")
def tiny_planning():
    return suite_quick(TINY)


class Killed(Exception):
    pass


class DiesAfter:
    """A serial executor killed after ``n`` finished tasks (what a SIGKILL leaves, minus the process)."""

    workers = 1

    def __init__(self, n: int):
        self.n = n

    def map(self, fn, items, context=None):
        if context is not None:
            context.install()
        for i, item in enumerate(items):
            if i == self.n:
                raise Killed
            yield fn(item)


def tables(path) -> dict[str, pd.DataFrame]:
    out = {name: read_table(path / name) for name in ("plans", "rollouts", "paths")}
    out["plans"] = out["plans"].drop(columns=TIMING)
    return out


def run(sc, path, cache, executor, resume=False):
    run_dir = RunDir.resume(path, sc, "test") if resume else RunDir.create(sc, "test", path)
    get_kind(sc.kind).run(sc, run_dir, cache, executor)
    run_dir.complete()
    return run_dir


def assert_same(a: dict, b: dict) -> None:
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], obj=name)


def test_resume_after_a_kill_equals_an_uninterrupted_run(tiny_planning, quick_cache, quick_data, tmp_path):
    whole = run(tiny_planning, tmp_path / "whole", quick_cache, SerialExecutor())
    again = run(tiny_planning, tmp_path / "again", quick_cache, SerialExecutor())
    assert_same(tables(whole.path), tables(again.path))  # same seed, same tables
    plans = read_table(whole.path / "plans")  # each cell's time by part: the parts within the whole, all measured
    parts = plans[["setup_s", "planning_s", "execution_s"]]
    assert (parts >= 0).all().all() and (parts.sum(axis=1) <= plans["cell_s"]).all()
    assert (plans["planning_s"] >= plans["plan_time_s"]).all() and (plans["execution_s"] > 0).any()
    report, fitted = (whole.path / "report.md").read_text(), read_manifest(whole.path)["cells_context_s"]
    assert "## Where the time went" in report and fitted >= 0  # the critics built once, by the driver
    assert f"the cells were sent before them, in {fitted:.1f} s (`cells_context_s` in the manifest)" in report

    killed = RunDir.create(tiny_planning, "test", tmp_path / "killed")
    with pytest.raises(Killed):
        get_kind("planning").run(tiny_planning, killed, quick_cache, DiesAfter(3))
    manifest = read_manifest(killed.path)
    assert manifest["status"] == "running"  # nothing passes for complete
    assert not (killed.path / "plans.parquet").exists() and not (killed.path / "recording.rrd").exists()
    assert len(list((killed.path / "cells" / "plan_and_roll_out").glob("*.json"))) == 3

    resumed = run(tiny_planning, killed.path, quick_cache, SerialExecutor(), resume=True)
    manifest = read_manifest(resumed.path)
    assert manifest["status"] == "complete" and manifest["cells"]["plan_and_roll_out"] == {"total": 4, "reused": 3}
    assert len(manifest["resumed_utc"]) == 1
    assert_same(tables(whole.path), tables(resumed.path))
    # What the cells cost in their workers, the 3 reused ones' as measured when they ran, and the driver's own.
    cost = manifest["resources"]["plan_and_roll_out"]
    assert cost["measured_cells"] == 4 and cost["cells_cpu_s"] > 0 and cost["worker_peak_rss_mb"] > 50
    assert manifest["driver"]["cpu_s"] > 0 and manifest["driver"]["peak_rss_mb"] >= cost["worker_peak_rss_mb"]


def test_a_run_in_which_no_plan_is_solved_still_completes(tiny_planning, quick_cache, quick_data, tmp_path):
    hopeless = tiny_planning.model_copy(update={"planning": tiny_planning.planning.model_copy(update={
        "planner": tiny_planning.planning.planner.model_copy(update={"iterations": 3})})})
    done = run(hopeless, tmp_path / "hopeless", quick_cache, SerialExecutor())
    plans = read_table(done.path / "plans")
    assert len(plans) == 4 and (plans["status"] == "no_solution").all()
    assert (done.path / "recording.rrd").is_file() and "0 solved" in (done.path / "report.md").read_text()


def test_resume_refuses_another_scenario(tiny_planning, tmp_path):
    RunDir.create(tiny_planning, "test", tmp_path / "r")
    other = load_scenario(SCENARIOS / "horseshoe.yaml", "quick")
    with pytest.raises(ValueError, match="cannot resume"):
        RunDir.resume(tmp_path / "r", other, "test")


def test_holds_run_tells_a_run_to_resume_from_a_run_never_started(tiny_planning, tmp_path):
    assert not holds_run(tmp_path / "never", tiny_planning)  # stopped before its directory existed
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / f".manifest.json.x{TMP_SUFFIX}").write_text("{")  # a writer killed at the first write
    assert not holds_run(tmp_path / "empty", tiny_planning)
    RunDir.create(tiny_planning, "test", tmp_path / "empty")
    assert holds_run(tmp_path / "empty", tiny_planning)
    assert list((tmp_path / "empty").glob(f"*{TMP_SUFFIX}")) == []  # the half-written file removed
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds no manifest.json, so it is no run directory"):
        holds_run(tmp_path / "other", tiny_planning)
    with pytest.raises(ValueError, match="cannot resume"):
        holds_run(tmp_path / "empty", load_scenario(SCENARIOS / "horseshoe.yaml", "quick"))


def test_resume_without_out_continues_the_newest_unfinished_run_or_starts_one(tiny_planning, tmp_path, monkeypatch,
                                                                              capsys):
    from bench_critic.cli import _resume_target

    monkeypatch.chdir(tmp_path)
    assert _resume_target(tiny_planning, None) is None
    err = capsys.readouterr().err
    digest = tiny_planning.digest()[:8]
    assert f"no unfinished run of 'horseshoe' (profile quick, hash {digest}) under runs/horseshoe/: starting it" in err
    root = Path("runs", tiny_planning.name)  # where a run without --out goes (relative to the working directory)
    RunDir.create(tiny_planning, "test", root / f"20260101T000000Z-{tiny_planning.digest()[:8]}").complete()
    assert _resume_target(tiny_planning, None) is None  # a complete run is not continued: a new one starts
    older = RunDir.create(tiny_planning, "test", root / f"20260102T000000Z-{tiny_planning.digest()[:8]}")
    newer = RunDir.create(tiny_planning, "test", root / f"20260103T000000Z-{tiny_planning.digest()[:8]}")
    newer.fail("interrupted", "test")
    (root / f"20260104T000000Z-{tiny_planning.digest()[:8]}").mkdir()  # no manifest: never started
    assert _resume_target(tiny_planning, None) == newer.path != older.path
    assert _resume_target(tiny_planning, tmp_path / "new") is None
    assert f"{tmp_path / 'new'} holds no run yet: starting it" in capsys.readouterr().err


def test_resume_into_another_scenarios_run_is_refused_before_any_work(tiny_planning, tmp_path, capsys):
    RunDir.create(tiny_planning, "test", tmp_path / "r")
    code = main(["run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", "--resume", "--out",
                 str(tmp_path / "r"), "--cache-dir", str(tmp_path / "cache"), "--no-progress"])
    assert code == 1 and "cannot resume" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists()  # refused before collecting


def test_a_fresh_run_into_an_old_directory_reuses_nothing(tiny_planning, tmp_path):
    old = RunDir.create(tiny_planning, "test", tmp_path / "r")
    (old.path / "cells" / "x").mkdir(parents=True)
    (old.path / "cells" / "x" / "00000.json").write_text(json.dumps({"key": "k", "result": 1}))
    RunDir.create(tiny_planning, "test", tmp_path / "r")
    assert not (tmp_path / "r" / "cells").exists()


def test_cli_list_and_cache_commands(quick_cache, quick_data, capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "horseshoe.yaml" in out and "five_goals.yaml" in out and "H-CRITIC" in out
    assert main(["cache", "ls", "--cache-dir", str(quick_cache)]) == 0
    assert "episodes" in capsys.readouterr().out
    assert main(["cache", "verify", "--cache-dir", str(quick_cache)]) == 0
    assert "every entry intact" in capsys.readouterr().out


def test_cache_verify_and_gc_find_a_corrupt_entry(tiny_scenario, tmp_path, capsys):
    from bench_critic.data.store import Collector

    first = Collector(tiny_scenario, tmp_path).collect()
    episode = next((tmp_path / "episodes").rglob("ep_000001.parquet"))
    intact = sorted(p.name for p in episode.parent.glob("ep_*.parquet") if p != episode)
    episode.write_bytes(episode.read_bytes()[:-40])  # a torn write
    assert main(["cache", "verify", "--cache-dir", str(tmp_path)]) == 1
    assert "ep_000001.parquet: corrupt or partial" in capsys.readouterr().out
    assert main(["cache", "gc", "--dry-run", "--cache-dir", str(tmp_path)]) == 0
    assert episode.exists() and "would remove episodes/" in capsys.readouterr().out
    assert main(["cache", "gc", "--cache-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"removed {episode.relative_to(tmp_path)} (ep_000001.parquet: corrupt or partial)" in out, out
    # Only the damaged episode goes: the intact ones and the consolidated table stay, and the next collection
    # reruns that one episode and gives the same data.
    assert not episode.exists() and sorted(p.name for p in episode.parent.glob("ep_*.parquet")) == intact
    again = Collector(tiny_scenario, tmp_path)
    assert again.collect().table.equals(first.table) and again.stats["episodes_run"] == 0  # the table was intact
    (next(episode.parent.glob("dataset-*.json"))).unlink()  # now consolidated from the episode files again
    rebuilt = Collector(tiny_scenario, tmp_path)
    assert rebuilt.collect().table.equals(first.table) and rebuilt.stats["episodes_run"] == 1
    assert main(["cache", "verify", "--cache-dir", str(tmp_path)]) == 0


@pytest.mark.ray
def test_ray_gives_the_same_planning_tables_as_local(tiny_planning, quick_cache, quick_data, tmp_path):
    ray = pytest.importorskip("ray", reason="the Ray executor is an optional extra")
    from bench_critic.executors import RayExecutor

    assert ray is not None
    local = run(tiny_planning, tmp_path / "local", quick_cache, SerialExecutor())
    executor = RayExecutor(2)
    try:
        distributed = run(tiny_planning, tmp_path / "ray", str(quick_cache), executor)
    finally:
        executor.close()
    assert_same(tables(local.path), tables(distributed.path))
