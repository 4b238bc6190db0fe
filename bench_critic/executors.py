"""Executors: one ``map`` interface over a serial loop, a local process pool, and Ray.

``map(fn, items, context)`` yields ``fn(item)`` for each item *in the order of the items*, lazily, so a caller
can store each result as soon as it (and those before it) are done. ``fn`` must be a module-level
function and items and results picklable. Results never depend on the executor or the worker count:
each task carries its own seed.

``context`` (a :class:`TaskContext`) is what every task of the map shares -- e.g. the trained models a planning cell
plans with -- built once by the driver: each worker process installs it once (``context.install()``, into the
process's memo) before its first task of the map, so the tasks need no artifact cache of their own. The local pool
starts its workers with it; Ray puts it in the object store once (fetched once per node) and passes the reference.
So nothing a task needs goes through a filesystem: on a Ray cluster whose nodes have their own disks, the driver
alone reads and writes the cache and the run directory. ``RayExecutor`` checks up front that every node runs the
same package source and library versions as the driver (:func:`node_environment`), and refuses the cluster naming
the node and what differs.
"""

from __future__ import annotations

import hashlib
import inspect
import multiprocessing
import pickle
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Protocol, TypeVar

from bench_critic.registry import Registry

T = TypeVar("T")
R = TypeVar("R")


class TaskContext(Protocol):
    """What the tasks of one ``map`` share (picklable): ``install()`` puts it where the tasks' function finds it."""

    def install(self) -> None: ...


class Executor(Protocol):
    """Runs independent tasks; see the module docstring."""

    workers: int

    def map(self, fn: Callable[[T], R], items: Iterable[T], context: TaskContext | None = None) -> Iterator[R]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """Runs tasks one after another in this process (what ``workers=1`` means locally)."""

    workers = 1

    def map(self, fn: Callable[[T], R], items: Iterable[T], context: TaskContext | None = None) -> Iterator[R]:
        if context is not None:
            context.install()
        for item in items:
            yield fn(item)

    def close(self) -> None:
        pass


def _install(blob: bytes | None) -> None:  # a pool worker's initializer: its own copy of the context
    if blob is not None:
        pickle.loads(blob).install()


class LocalExecutor:
    """A pool of ``workers`` processes on this machine (spawned: no inherited physics or torch state).

    A map with another context than the pool's starts a new pool whose workers install it as they start.
    """

    def __init__(self, workers: int):
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = workers
        self._context: TaskContext | None = None
        self._pool = self._start(None)

    def _start(self, context: TaskContext | None) -> ProcessPoolExecutor:
        # Pickled here, by value: multiprocessing's own pickler would put torch tensors in memory the workers
        # share, and a model or critic that writes into its buffers as it predicts would then race across workers.
        blob = None if context is None else pickle.dumps(context)
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_install, initargs=(blob,))

    def map(self, fn: Callable[[T], R], items: Iterable[T], context: TaskContext | None = None) -> Iterator[R]:
        if context is not None and context is not self._context:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._context, self._pool = context, self._start(context)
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


# ---------------------------------------------------------------------- Ray
def source_digest() -> str:
    """sha256 over the package's Python files (relative paths and contents) as they are now: what a worker process
    started now imports (so a driver process that outlived an edit compares the source its workers get)."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def node_environment() -> dict[str, object]:
    """What must be the same on every node for its tasks to give the driver's results: the package's source and
    version, and the versions of Python and the libraries results depend on."""
    from bench_critic.tracking.provenance import package_versions

    return {"source": source_digest(), **package_versions()}


def _node_report() -> tuple[str, dict]:  # a Ray task: where it ran, and that node's environment
    import platform

    return platform.node(), node_environment()


class ClusterMismatch(RuntimeError):
    """A node of the Ray cluster runs other code or libraries than the driver."""


_INSTALLED: list[str] = []  # in a Ray worker process: the reference of the context it installed last


def _ray_task(fn: Callable[[T], R], holder: list | None, item: T) -> R:
    """Run ``fn(item)`` in a Ray worker, after installing the map's context (``holder``: its object reference,
    wrapped so that Ray does not fetch it for every task) once per process."""
    if holder is not None and _INSTALLED != [holder[0].hex()]:
        import ray

        ray.get(holder[0]).install()
        _INSTALLED[:] = [holder[0].hex()]
    return fn(item)


class RayExecutor:
    """Tasks on Ray: a local Ray instance of ``workers`` CPUs, or the cluster at ``address`` (each of whose nodes is
    checked, when it is first seen, to run the driver's package source and library versions)."""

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
        self._task = ray.remote(num_cpus=1)(_ray_task)
        self._checked: set[str] = set()
        self._context: tuple[TaskContext, object] | None = None  # the last context put, and its reference
        try:
            self.check_nodes()
        except BaseException:
            self.close()
            raise

    def check_nodes(self) -> None:
        """Run one tiny task on each node not yet checked; ``ClusterMismatch`` naming the first node whose package
        source or library versions differ from the driver's."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        nodes = [n for n in self._ray.nodes() if n.get("Alive") and n["NodeID"] not in self._checked]
        report = self._ray.remote(num_cpus=0)(_node_report)
        refs = [report.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)).remote()
                for n in nodes]
        mine = node_environment()
        for node, ref in zip(nodes, refs, strict=True):
            host, theirs = self._ray.get(ref, timeout=300)
            diff = {k: (mine.get(k), theirs.get(k)) for k in sorted(set(mine) | set(theirs))
                    if mine.get(k) != theirs.get(k)}
            if diff:
                what = "; ".join(f"{k}: driver {a!r}, node {b!r}" for k, (a, b) in diff.items())
                raise ClusterMismatch(
                    f"Ray node {node.get('NodeManagerAddress')} ({host}, node id {node['NodeID'][:12]}) does not run "
                    f"the driver's environment ({what}): install the same bench-critic source and libraries on "
                    "every node (the source digest is bench_critic.executors.source_digest())")
            self._checked.add(node["NodeID"])

    def map(self, fn: Callable[[T], R], items: Iterable[T], context: TaskContext | None = None) -> Iterator[R]:
        self.check_nodes()  # a node that joined since
        holder = None
        if context is not None:
            if self._context is None or self._context[0] is not context:
                self._context = (context, self._ray.put(context))  # into the object store once per map's context
            holder = [self._context[1]]
        refs = [self._task.remote(fn, holder, item) for item in items]
        for ref in refs:
            yield self._ray.get(ref)

    def close(self) -> None:
        self._context = None
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


class Sharing:
    """``executor`` whose every map shares the context ``make_context()`` builds, on the first map that has tasks:
    for a caller that maps through code that knows no context (e.g. ``RunDir.map_cells``)."""

    def __init__(self, executor: Executor, make_context: Callable[[], TaskContext]):
        self.executor = executor
        self._make, self._context = make_context, None

    @property
    def workers(self) -> int:
        return self.executor.workers

    def map(self, fn: Callable[[T], R], items: Iterable[T], context: TaskContext | None = None) -> Iterator[R]:
        items = list(items)
        if not items:  # e.g. a resumed run with every cell stored: nothing to build or send
            return iter(())
        if self._context is None:
            self._context = self._make()
        return self.executor.map(fn, items, context or self._context)

    def close(self) -> None:
        self.executor.close()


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
