"""A run killed during its data collection -- before its run directory exists -- resumes with ``--resume`` into the
tables an uninterrupted run makes: the real CLI, a real SIGKILL to its process group."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from bench_critic.tracking.atomic import TMP_SUFFIX
from bench_critic.tracking.rundir import read_manifest
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS

EPISODES = 6
# The shipped horseshoe, shrunk: a few short episodes (a lower overload threshold ends one of the classifier's in a
# failure, which it needs to train on), a goal inside the cells they visit, one plan rolled out once, few epochs.
SETS = [f"data.episodes={EPISODES}", "data.max_steps=150", "hand.failure.overload_n=9.0",
        "data.split.model_fraction=0.6", "models.transition.train.max_epochs=5", "models.classifier.train.max_epochs=5",
        "critics.samples=200", "critics.hyper_subsample=100", "planning.variants=[STANDARD]", "planning.seeds=1",
        "planning.rollouts=1", "planning.planner.iterations=100", "planning.goals.0.center=[0.0, -96.0]",
        "planning.goals.0.obstacles=[]"]
TIMING = ["plan_time_s", "nodes_per_s", "time_to_first_s", "best_cost_trace", "setup_s", "planning_s",
          "execution_s", "cell_s"]


def command(out: Path, *extra: str) -> list[str]:
    exe = Path(sys.executable).with_name("bench-critic")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "bench_critic.cli"]
    sets = [arg for s in SETS for arg in ("--set", s)]
    return [*cmd, "run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", *sets, "--workers", "1", "--out",
            str(out), "--no-progress", *extra]


def environment(cache: Path) -> dict[str, str]:
    path = [str(Path(__file__).resolve().parents[1]), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path), "BENCH_CRITIC_CACHE": str(cache)}


def run(out: Path, cache: Path, *extra: str) -> subprocess.CompletedProcess:
    res = subprocess.run(command(out, *extra), cwd=out.parent, env=environment(cache), capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    return res


def episode_files(cache: Path) -> list[Path]:
    return sorted(cache.glob("episodes/*/ep_*.parquet"))


def kill_during_collection(out: Path, cache: Path) -> dict[Path, int]:
    """Start the run, SIGKILL its process group once the cache holds some but not all episodes; what it held."""
    with open(out.parent / "killed.log", "w") as log:
        proc = subprocess.Popen(command(out), cwd=out.parent, env=environment(cache), stdout=log, stderr=log,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + 300
            while len(episode_files(cache)) < 2:
                assert proc.poll() is None, (out.parent / "killed.log").read_text()
                assert time.monotonic() < deadline, "no episode collected in 300 s"
                time.sleep(0.05)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)  # the run and its worker processes
            proc.wait()
    return {f: f.stat().st_mtime_ns for f in episode_files(cache)}


def tables(run_dir: Path) -> dict[str, pd.DataFrame]:
    out = {name: read_table(run_dir / name) for name in ("plans", "rollouts", "paths")}
    out["plans"] = out["plans"].drop(columns=TIMING)
    return out


def temporaries(*roots: Path) -> list[Path]:
    return [p for root in roots for p in root.rglob(f"*{TMP_SUFFIX}")]


def test_a_run_killed_during_its_collection_resumes_to_an_uninterrupted_runs_tables(tmp_path):
    killed, cache = tmp_path / "killed", tmp_path / "cache"
    before = kill_during_collection(killed, cache)
    assert 2 <= len(before) < EPISODES  # some episodes stored, not all
    assert not killed.exists()  # stopped before its run directory existed
    assert not list(cache.glob("episodes/*/dataset-*"))

    res = run(killed, cache, "--resume")
    assert f"{killed} holds no run yet: starting it" in res.stderr
    manifest = read_manifest(killed)
    assert manifest["status"] == "complete" and "--resume" in manifest["command"]
    assert len(episode_files(cache)) == EPISODES
    assert {f: f.stat().st_mtime_ns for f in before} == before  # the episodes collected before the kill reused
    assert temporaries(cache, killed) == []  # nothing half-written left behind

    whole_cache = tmp_path / "whole-cache"
    whole = tmp_path / "whole"
    run(whole, whole_cache)  # the same scenario, uninterrupted, from an empty cache
    [data] = cache.glob(f"episodes/*/dataset-{EPISODES}.parquet")
    [whole_data] = whole_cache.glob(f"episodes/*/dataset-{EPISODES}.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(data), pd.read_parquet(whole_data))
    resumed, uninterrupted = tables(killed), tables(whole)
    assert len(resumed["plans"]) == 1 and len(resumed["rollouts"]) == 1
    for name, table in uninterrupted.items():
        pd.testing.assert_frame_equal(resumed[name], table, obj=name)


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_sigterm_stops_a_run_and_its_worker_processes_and_the_run_resumes(tmp_path):
    """SIGTERM to the run alone (not its process group): it stops as Ctrl-C does, terminating its pool's workers
    instead of waiting for their tasks or leaving them behind, and ``--resume`` then completes it."""
    out, cache = tmp_path / "termed", tmp_path / "cache"
    cmd = [a if a != "1" or i == 0 or command(out)[i - 1] != "--workers" else "2" for i, a in enumerate(command(out))]
    assert cmd[cmd.index("--workers") + 1] == "2"
    with open(tmp_path / "termed.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=tmp_path, env=environment(cache), stdout=log, stderr=log,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + 300
            while len(episode_files(cache)) < 1:
                assert proc.poll() is None, (tmp_path / "termed.log").read_text()
                assert time.monotonic() < deadline, "no episode collected in 300 s"
                time.sleep(0.05)
            workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
            assert len(workers) == 2
            proc.send_signal(signal.SIGTERM)
            code = proc.wait(timeout=60)
        finally:
            os.killpg(proc.pid, signal.SIGKILL) if proc.poll() is None else None
    log = (tmp_path / "termed.log").read_text()
    assert code == 130 and "interrupted; finished work is kept" in log
    deadline = time.monotonic() + 15
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)
    res = run(out, cache, "--resume")
    assert read_manifest(out)["status"] == "complete", res.stderr
    assert len(episode_files(cache)) == EPISODES and temporaries(cache, out) == []
