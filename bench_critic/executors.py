"""Executors: one ``map`` interface over a serial loop, a local process pool, and Ray.

``map(fn, items)`` yields ``fn(item)`` for each item *in the order of the items*, lazily, so a caller
can store each result as soon as it (and those before it) are done. ``fn`` must be a module-level
function and items and results picklable. Results never depend on the executor or the worker count:
each task carries its own seed.
"""

from __future__ import annotations

import inspect
import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Protocol, TypeVar

from bench_critic.registry import Registry

T = TypeVar("T")
R = TypeVar("R")


class Executor(Protocol):
    """Runs independent tasks; see the module docstring."""

    workers: int

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """Runs tasks one after another in this process (what ``workers=1`` means locally)."""

    workers = 1

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        for item in items:
            yield fn(item)

    def close(self) -> None:
        pass


class LocalExecutor:
    """A pool of ``workers`` processes on this machine (spawned: no inherited physics or torch state)."""

    def __init__(self, workers: int):
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = workers
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        futures = [self._pool.submit(fn, item) for item in items]
        try:
            for fut in futures:
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        """Stop now, on an interrupt: the queued tasks cancelled and the worker processes terminated, not waited for
        (their tasks' finished results were already taken; what they were doing is redone on ``--resume``)."""
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            if proc.is_alive():
                proc.terminate()
        for proc in processes:
            proc.join(timeout=10)


class RayExecutor:
    """Tasks on Ray: a local Ray instance of ``workers`` CPUs, or the cluster at ``address``."""

    def __init__(self, workers: int, address: str | None = None):
        try:
            import ray
        except ImportError as err:  # an optional extra
            raise RuntimeError("the Ray executor needs the 'ray' extra: pip install 'bench-critic[ray]'") from err
        self._ray = ray
        self.workers = workers
        self._owns = not ray.is_initialized()
        if self._owns:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)

    def map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        remote = self._ray.remote(num_cpus=1)(fn)
        refs = [remote.remote(item) for item in items]
        for ref in refs:
            yield self._ray.get(ref)

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


EXECUTORS: Registry[Callable[[int], Executor]] = Registry("executor")


@EXECUTORS.register("local", summary="this machine: serial for 1 worker, else a spawned process pool")
def _local(workers: int) -> Executor:
    return SerialExecutor() if workers == 1 else LocalExecutor(workers)


EXECUTORS.register("ray", RayExecutor,
                   summary="Ray: a local instance of N CPUs (RayExecutor(address=...) joins a cluster)")


def make_executor(kind: str, workers: int, address: str | None = None) -> Executor:
    """The executor registered as ``kind`` with ``workers`` workers (joining the cluster at ``address``, for
    the executors that take one)."""
    factory = EXECUTORS.get(kind)
    if address is None:
        return factory(workers)
    if "address" not in inspect.signature(factory).parameters:
        raise ValueError(f"--address {address}: the {kind!r} executor runs on this machine; a cluster address is "
                         "for --executor ray")
    return factory(workers, address=address)
