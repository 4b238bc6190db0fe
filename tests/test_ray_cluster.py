"""A real Ray cluster whose nodes share no artifact cache: a head started with ``ray start --head --block`` and a worker
node, each in its own process group with its own working directory, HOME and ``BENCH_CRITIC_CACHE``. A tiny collection
and planning run through it (``--executor ray --address``) gives the local executor's tables (serial and pool), and
neither node's cache receives anything (the driver, with a relative ``--cache-dir``, alone reads and writes the cache:
a task that opened that path would find nothing in its node's working directory and train there); a planning worker
killed mid-run is retried by Ray and the run completes with the same tables; a driver killed mid-run resumes
(``--resume``) to them; a node whose package source differs is refused up front, named."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest

from bench_critic.tracking.rundir import read_manifest
from bench_critic.tracking.tables import read_table

from conftest import SCENARIOS

pytest.importorskip("ray", reason="the multi-node test needs the 'ray' extra (pip install 'bench-critic[ray]')")
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# The shipped horseshoe, shrunk (as tests/test_resume_kill.py shrinks it), with a critic variant so that a fitted
# critic travels to the workers too, and enough cells of a few seconds each to kill something in the middle of them.
SETS = ["data.episodes=6", "data.max_steps=150", "hand.failure.overload_n=9.0", "data.split.model_fraction=0.6",
        "models.transition.train.max_epochs=5", "models.classifier.train.max_epochs=5", "critics.samples=200",
        "critics.hyper_subsample=100", "planning.variants=[STANDARD, CRITIC]", "planning.seeds=4",
        "planning.rollouts=1", "planning.planner.iterations=400", "planning.goals.0.center=[0.0, -96.0]",
        "planning.goals.0.obstacles=[]"]
CELLS = 8  # one goal, two variants, four seeds
TIMING = ["plan_time_s", "nodes_per_s", "time_to_first_s", "best_cost_trace", "setup_s", "planning_s",
          "execution_s", "cell_s"]
TIMEOUT = 900  # generous: a loaded 2-core machine runs all of this several times slower than an idle one


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """Ray nodes started by ``ray start --block``, each in its own session (process group), stopped by group id."""

    def __init__(self, base: Path, token: Path):
        self.base, self.token = base, token
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen] = []
        self.temp = Path(tempfile.mkdtemp(prefix="rc", dir="/tmp"))  # short: Ray's socket paths have a length limit

    def node_env(self, name: str, **extra: str) -> tuple[Path, dict[str, str]]:
        """A node's own working directory, HOME and cache directory (created empty), and its environment."""
        home = self.base / name
        for sub in ("home", "cache"):
            (home / sub).mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "HOME": str(home / "home"), "BENCH_CRITIC_CACHE": str(home / "cache"),
               "RAY_AUTH_TOKEN_PATH": str(self.token), "OMP_NUM_THREADS": "1", **extra}
        return home, env

    def start(self, name: str, head: bool = False, **extra: str) -> Path:
        home, env = self.node_env(name, **extra)
        where = (["--head", "--port", str(self.port), "--temp-dir", str(self.temp), "--include-dashboard=false"]
                 if head else ["--address", self.address])
        log = open(self.base / f"{name}.log", "w")
        self.procs.append(subprocess.Popen([str(BIN / "ray"), "start", "--block", "--num-cpus", "1",
                                            "--node-ip-address", "127.0.0.1", *where], cwd=home, env=env,
                                           stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        return home

    def wait_for(self, nodes: int) -> None:
        probe = ("import ray, sys; ray.init(address=sys.argv[1], log_to_driver=False); "
                 "print(sum(n['Alive'] for n in ray.nodes()))")
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            assert all(p.poll() is None for p in self.procs), self.logs()
            res = subprocess.run([sys.executable, "-c", probe, self.address], capture_output=True, text=True,
                                 env={**os.environ, "RAY_AUTH_TOKEN_PATH": str(self.token)}, timeout=TIMEOUT)
            if res.returncode == 0 and res.stdout.strip().splitlines()[-1:] == [str(nodes)]:
                return
            time.sleep(2)
        raise AssertionError(f"the cluster has not {nodes} nodes after {TIMEOUT} s\n{self.logs()}")

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted(self.base.glob("*.log")))

    def stop(self) -> None:
        for proc in reversed(self.procs):  # the worker nodes, then the head
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        for proc in self.procs:  # what a node's session left (its raylet's children), by its process group
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        shutil.rmtree(self.temp, ignore_errors=True)


def command(out: Path, *extra: str) -> list[str]:
    sets = [arg for s in SETS for arg in ("--set", s)]
    return [str(BIN / "bench-critic"), "run", str(SCENARIOS / "horseshoe.yaml"), "--profile", "quick", *sets,
            "--cache-dir", "cache", "--out", str(out), "--no-progress", *extra]


def driver_env(token: Path) -> dict[str, str]:
    path = [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path), "RAY_AUTH_TOKEN_PATH": str(token),
            "OMP_NUM_THREADS": "1"}


def run(cwd: Path, out: Path, token: Path, *extra: str) -> subprocess.CompletedProcess:
    res = subprocess.run(command(out, *extra), cwd=cwd, env=driver_env(token), capture_output=True, text=True,
                         timeout=TIMEOUT)
    assert res.returncode == 0, res.stderr[-5000:]
    return res


def tables(run_dir: Path) -> dict[str, pd.DataFrame]:
    out = {name: read_table(run_dir / name) for name in ("plans", "rollouts", "paths")}
    out["plans"] = out["plans"].drop(columns=TIMING)
    return out


def assert_same(a: dict, b: dict) -> None:
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], obj=name)


def stored_cells(out: Path) -> int:
    return len(list((out / "cells" / "plan_and_roll_out").glob("*.json")))


def planning_workers(cache: Path) -> list[int]:
    """The Ray worker processes running a task now on the node whose cache is ``cache`` (by their environment)."""
    pids = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            title = (proc / "cmdline").read_bytes().split(b"\0")[0]
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if title.startswith(b"ray::_ray_task") and f"BENCH_CRITIC_CACHE={cache}".encode() in env:
            pids.append(int(proc.name))
    return pids


def files_under(*dirs: Path) -> list[Path]:
    return [p for d in dirs if d.exists() for p in d.rglob("*") if p.is_file()]


def test_a_cluster_without_a_shared_cache_gives_the_local_tables_and_survives_killed_processes(tmp_path):
    started = time.monotonic()
    token = tmp_path / "auth_token"
    token.write_text(secrets.token_hex(32))
    local, driver = tmp_path / "local", tmp_path / "driver"
    local.mkdir()
    driver.mkdir()
    run(local, local / "run", token, "--executor", "local", "--workers", "1")
    local_s = time.monotonic() - started
    run(local, local / "pool", token, "--executor", "local", "--workers", "2")  # the pool's workers get the context
    assert_same(tables(local / "run"), tables(local / "pool"))

    cluster = Cluster(tmp_path / "nodes", token)
    driver_proc = None
    try:
        head = cluster.start("head", head=True)
        cluster.wait_for(1)
        worker = cluster.start("worker")
        cluster.wait_for(2)
        # Where a node's process would keep an artifact cache: its working directory's (the driver's relative
        # --cache-dir), its $BENCH_CRITIC_CACHE (the same directory here), and the default under its HOME.
        node_dirs = [p for d in (head, worker) for p in (d / "cache", d / "home" / ".cache" / "bench-critic")]

        # 1. Through the cluster, a planning worker on the worker node killed while cells run: Ray reruns its task.
        ray_args = ("--executor", "ray", "--address", cluster.address)
        first = driver / "run"
        t0 = time.monotonic()
        with open(tmp_path / "driver.log", "w") as log:
            driver_proc = subprocess.Popen(command(first, *ray_args), cwd=driver, env=driver_env(token), stdout=log,
                                           stderr=subprocess.STDOUT, start_new_session=True)
            killed = None
            deadline = time.monotonic() + TIMEOUT
            while driver_proc.poll() is None and time.monotonic() < deadline:
                if killed is None and (first / "cells" / "plan_and_roll_out").is_dir():
                    pids = planning_workers(worker / "cache")
                    if pids:
                        killed = pids[0]
                        os.kill(killed, signal.SIGKILL)
                time.sleep(0.05)
            assert driver_proc.wait(timeout=60) == 0, (tmp_path / "driver.log").read_text()[-5000:]
        ray_s = time.monotonic() - t0
        assert killed is not None, "no planning task ran on the worker node"
        assert_same(tables(local / "run"), tables(first))
        assert read_manifest(first)["execution"]["executor"] == "ray"
        assert files_under(*node_dirs) == []  # nothing collected, trained or fitted on the nodes
        assert list((driver / "cache").glob("models/*")) and list((driver / "cache").glob("critic_data/*.npz"))

        # 2. The driver killed mid-run (its process group: the run; Ray's workers are the nodes'): --resume completes.
        second = driver / "run2"
        with open(tmp_path / "driver2.log", "w") as log:
            driver_proc = subprocess.Popen(command(second, *ray_args), cwd=driver, env=driver_env(token), stdout=log,
                                           stderr=subprocess.STDOUT, start_new_session=True)
            deadline = time.monotonic() + TIMEOUT
            while stored_cells(second) < 2:
                assert driver_proc.poll() is None, (tmp_path / "driver2.log").read_text()[-5000:]
                assert time.monotonic() < deadline, "no planning cell stored"
                time.sleep(0.02)
            os.killpg(driver_proc.pid, signal.SIGKILL)
            driver_proc.wait()
        kept = stored_cells(second)
        assert 2 <= kept < CELLS, kept
        run(driver, second, token, *ray_args, "--resume")
        manifest = read_manifest(second)
        assert manifest["status"] == "complete" and manifest["cells"]["plan_and_roll_out"]["reused"] == kept
        assert_same(tables(local / "run"), tables(second))
        assert files_under(*node_dirs) == []

        # 3. A node that imports another package source is refused up front, by name.
        copy = tmp_path / "other-source"
        shutil.copytree(ROOT / "bench_critic", copy / "bench_critic", ignore=shutil.ignore_patterns("__pycache__"))
        with open(copy / "bench_critic" / "executors.py", "a") as fh:
            fh.write("# another version\n")
        cluster.start("stranger", PYTHONPATH=str(copy))
        cluster.wait_for(3)
        res = subprocess.run(command(driver / "run3", *ray_args), cwd=driver, env=driver_env(token),
                             capture_output=True, text=True, timeout=TIMEOUT)
        assert res.returncode == 1 and "does not run the driver's environment (source: driver" in res.stderr, \
            res.stderr[-3000:]
        assert not (driver / "run3").exists()
    finally:
        if driver_proc is not None and driver_proc.poll() is None:
            os.killpg(driver_proc.pid, signal.SIGKILL)
            driver_proc.wait()
        cluster.stop()
    figures = {"local_run_s": round(local_s, 1), "ray_run_with_killed_worker_s": round(ray_s, 1),
               "killed_worker_pid": killed, "cells_kept_after_killed_driver": kept,
               "total_s": round(time.monotonic() - started, 1)}
    print(json.dumps(figures))
