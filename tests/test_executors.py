"""The executors' shared context: built once by the driver, installed once per worker process, the same results on
every executor; and the node environment the Ray executor compares across a cluster."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from bench_critic.executors import LocalExecutor, SerialExecutor, Sharing, node_environment, source_digest

_INSTALLED: dict[str, object] = {}  # what this process installed
_INSTALLS: list[int] = []  # one entry per install in this process


@dataclass(frozen=True)
class Offset:
    value: int

    def install(self) -> None:
        _INSTALLED["offset"] = self.value
        _INSTALLS.append(self.value)


def shifted(item: int) -> tuple[int, int, int]:
    return item + _INSTALLED["offset"], os.getpid(), len(_INSTALLS)


def test_serial_and_pool_run_every_task_with_the_context_installed_once_per_process():
    items = list(range(12))
    serial = list(SerialExecutor().map(shifted, items, Offset(100)))
    pool = LocalExecutor(2)
    try:
        first = list(pool.map(shifted, items, Offset(100)))
        again = list(pool.map(shifted, items, Offset(1000)))  # another context: the workers install it
    finally:
        pool.close()
    assert [r[0] for r in serial] == [r[0] for r in first] == [i + 100 for i in items]
    assert [r[0] for r in again] == [i + 1000 for i in items]
    assert os.getpid() not in {r[1] for r in first + again}  # run in the workers, not here
    assert all(r[2] == 1 for r in first + again)  # each worker process installed its context once


@dataclass(frozen=True)
class Counter:
    count: object  # a torch tensor

    def install(self) -> None:
        _INSTALLED["counter"] = self.count


def bump(_: int) -> tuple[int, int]:
    time.sleep(0.05)  # so that both workers take tasks
    counter = _INSTALLED["counter"]
    counter += 1  # in place, as a model that writes into its buffers as it predicts
    return os.getpid(), int(counter)


def test_each_pool_worker_gets_its_own_copy_of_the_context_not_memory_shared_with_the_others():
    import torch  # (here: the other tests' workers import this module without it)

    pool = LocalExecutor(2)
    try:
        results = list(pool.map(bump, list(range(16)), Counter(torch.zeros(1))))
    finally:
        pool.close()
    by_worker: dict[int, list[int]] = {}
    for pid, value in results:
        by_worker.setdefault(pid, []).append(value)
    assert all(values == list(range(1, len(values) + 1)) for values in by_worker.values()), by_worker


def test_sharing_builds_the_context_on_the_first_map_with_tasks_only():
    built = []

    def make():
        built.append(1)
        return Offset(7)

    sharing = Sharing(SerialExecutor(), make)
    assert list(sharing.map(shifted, [])) == [] and built == []  # nothing to run: nothing built
    assert [r[0] for r in sharing.map(shifted, [1, 2])] == [8, 9]
    assert [r[0] for r in sharing.map(shifted, [3])] == [10] and built == [1]


def test_the_node_environment_names_the_source_digest_and_the_libraries_results_depend_on():
    env = node_environment()
    assert env["source"] == source_digest() and len(env["source"]) == 64
    assert {"python", "bench-critic", "numpy", "torch", "pybullet"} <= set(env)


@pytest.mark.ray
def test_ray_installs_the_context_once_per_worker_and_gives_the_pools_results(monkeypatch):
    pytest.importorskip("ray", reason="the Ray executor is an optional extra")
    from bench_critic.executors import RayExecutor

    # The local instance's workers inherit this environment: they import this module as the pool's workers do.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(Path(__file__).parent),
                                                      *filter(None, [os.environ.get("PYTHONPATH")])]))
    executor = RayExecutor(2)
    try:
        results = list(executor.map(shifted, list(range(8)), Offset(100)))
        again = list(executor.map(shifted, list(range(4)), Offset(1000)))
    finally:
        executor.close()
    assert [r[0] for r in results] == [i + 100 for i in range(8)]
    assert [r[0] for r in again] == [i + 1000 for i in range(4)]
    per_process = {}
    for _, pid, installs in results + again:
        per_process[pid] = max(per_process.get(pid, 0), installs)
    assert all(n <= 2 for n in per_process.values())  # at most one install per context in each process
