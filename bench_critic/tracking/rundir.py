"""Run directories: the unit of record of a ``bench-critic run``.

``runs/<scenario>/<UTC time>-<hash>/`` (or ``--out``) holds ``manifest.json`` -- the resolved scenario
and its hash, seeds, command line, provenance (git commit, package versions, host), stage timings and a
status that is set to ``complete`` last -- and the run's tables, figures and report.

Work is split into cells (a sweep point, a plan and its rollouts); ``map_cells`` stores each cell's result
atomically under ``cells/`` as it arrives, so ``RunDir.resume`` continues a killed run without
recomputing finished cells. Every result goes through the same JSON round trip whether it was computed
now or read back, so a resumed run's tables equal an uninterrupted run's. A run killed during its data
collection has no directory yet (``holds_run`` says so): ``--resume`` starts it, and the episodes collected
before the kill come from the artifact cache, where each was stored as it finished.
"""

from __future__ import annotations

import json
import resource
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path

from bench_critic.scenario import Scenario
from bench_critic.tracking.atomic import TMP_SUFFIX, atomic_write_json, atomic_write_text, remove_stale_temporaries
from bench_critic.tracking.provenance import provenance

MANIFEST = "manifest.json"


class RunDir:
    """A run directory and its manifest (rewritten atomically at each change)."""

    def __init__(self, path: Path, scenario: Scenario, command: str):
        self.path = path
        self.donor = None  # a run whose finished cells this one adopts (tracking/reuse.py: Donor)
        self.manifest = {
            "scenario": scenario.name,
            "kind": scenario.kind,
            "profile": scenario.profile,
            "hash": scenario.digest(),
            "seed": scenario.seed,
            "resolved": scenario.model_dump(mode="json"),
            "command": command,
            "started_utc": _utc(),
            "status": "running",
            "stages": {},
            "cache_keys": {},
            **provenance(),
        }
        path.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(path / "cells", ignore_errors=True)  # a fresh run into an old directory reuses nothing
        (path / "instrument.json").unlink(missing_ok=True)
        _remove_temporaries(path)
        self._write()

    @classmethod
    def create(cls, scenario: Scenario, command: str, out: str | Path | None = None,
               root: str | Path = "runs") -> RunDir:
        if out is None:
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            out = Path(root) / scenario.name / f"{stamp}-{scenario.digest()[:8]}"
        return cls(Path(out), scenario, command)

    @classmethod
    def resume(cls, path: str | Path, scenario: Scenario, command: str) -> RunDir:
        """Continue the run in ``path``: same scenario (hash) required; finished cells are kept."""
        path = Path(path)
        old = _same_scenario(path, read_manifest(path), scenario)
        run = cls.__new__(cls)
        run.path = path
        run.donor = None
        run.manifest = {**old, **provenance(), "status": "running", "command": command,
                        "resumed_utc": [*old.get("resumed_utc", []), _utc()]}
        _remove_temporaries(path)  # what a killed writer left half-written
        run._write()
        return run

    def _write(self) -> None:
        atomic_write_json(self.path / MANIFEST, self.manifest)

    def map_cells(self, name: str, fn: Callable, cells: Sequence, keys: Sequence[str], executor,
                  progress=None) -> list:
        """``[fn(c) for c in cells]`` on ``executor``, each result stored under ``cells/<name>/`` as it arrives;
        cells whose result is stored (same key) are read back instead of run."""
        if len(set(keys)) != len(keys) or len(keys) != len(cells):
            raise ValueError("map_cells needs one distinct key per cell")
        store = self.path / "cells" / name
        store.mkdir(parents=True, exist_ok=True)
        files = [store / f"{i:05d}.json" for i in range(len(cells))]
        stored = [_read_cell(f, k) for f, k in zip(files, keys, strict=True)]
        if self.donor is not None:  # what another run of the study computed: copied in, as if computed here
            for i, (f, k) in enumerate(zip(files, keys, strict=True)):
                text = self.donor.take(name, k, self.manifest) if stored[i] is None else None
                if text is not None:  # a stored cell of key k (the donor's index), as _read_cell would read it
                    atomic_write_text(f, text)
                    stored[i] = json.loads(text)
            self.manifest["adopted"] = self.donor.record(self.manifest.get("adopted"))
        results: list = [None if s is None else s["result"] for s in stored]
        used = [_cost(s) for s in stored if s is not None]  # what the reused cells cost when they ran
        todo = [i for i, s in enumerate(stored) if s is None]
        done = len(cells) - len(todo)
        self.manifest.setdefault("cells", {})[name] = {"total": len(cells), "reused": done}
        self._write()
        if progress:
            progress(done, len(cells), 0, stage=name)
        tasks = [(fn, cells[i]) for i in todo]
        for n, (i, (res, cost)) in enumerate(zip(todo, executor.map(measured, tasks), strict=True)):
            text = json.dumps({"key": keys[i], "result": res, **cost}, default=_plain)
            atomic_write_text(files[i], text)
            results[i] = json.loads(text)["result"]
            used.append(cost)
            if progress:
                progress(done + n + 1, len(cells), 0, stage=name)
        self._record_costs(name, used)
        return results

    def _record_costs(self, name: str, costs: list[dict | None]) -> None:
        """The manifest's ``resources[name]``: the CPU seconds its cells took in their worker processes (summed)
        and the largest peak resident memory of a worker process that ran one, over the cells that measured them
        (cells stored before the measurement have none: ``measured_cells`` says how many did)."""
        known = [c for c in costs if c]
        self.manifest.setdefault("resources", {})[name] = {
            "cells_cpu_s": round(sum(c["cpu_s"] for c in known), 2),
            "worker_peak_rss_mb": round(max((c["peak_rss_mb"] for c in known), default=0.0), 1),
            "measured_cells": len(known)}
        self._write()

    @contextmanager
    def stage(self, name: str):
        """Time a stage and record it in the manifest."""
        start = time.perf_counter()
        yield
        self.manifest["stages"][name] = round(time.perf_counter() - start, 2)
        self._write()

    def record(self, **fields) -> None:
        self.manifest.update(fields)
        self._write()

    def fail(self, status: str, reason: str) -> None:
        """Mark the run ``failed`` (or ``interrupted``) with its reason; ``--resume`` continues it."""
        self.manifest.update(status=status, reason=reason, stopped_utc=_utc())
        self._write()

    def complete(self) -> None:
        self.manifest.pop("reason", None)
        # The driver process's own CPU time and peak memory (this process, its threads included; the workers'
        # are in ``resources``). A resumed run's driver counts from its own start.
        self.manifest["driver"] = {"cpu_s": round(time.process_time(), 2), "peak_rss_mb": round(_peak_rss_mb(), 1)}
        self.manifest["status"] = "complete"
        self.manifest["finished_utc"] = _utc()
        self._write()


def holds_run(path: str | Path, scenario: Scenario) -> bool:
    """Whether ``path`` holds a run of ``scenario`` for ``--resume`` to continue; False where no run directory was
    made there yet (a run killed during its data collection, before its directory existed).

    Raises:
        ValueError: ``path`` holds another scenario's run, or files but no manifest (it is no run directory).
    """
    path = Path(path)
    if not (path / MANIFEST).exists():
        if path.is_dir() and any(not p.name.endswith(TMP_SUFFIX) for p in path.iterdir()):
            raise ValueError(f"{path}: holds no {MANIFEST}, so it is no run directory to resume; give a run's "
                             "directory, or a new one")
        return False
    _same_scenario(path, read_manifest(path), scenario)
    return True


def _same_scenario(path: Path, manifest: dict, scenario: Scenario) -> dict:
    """``manifest`` (of the run in ``path``), if that run was made from ``scenario`` (same hash and profile)."""
    if manifest.get("hash") != scenario.digest() or manifest.get("profile") != scenario.profile:
        raise ValueError(f"{path}: cannot resume: the run was made from scenario {manifest.get('scenario')!r} "
                         f"(profile {manifest.get('profile')!r}, hash {manifest.get('hash')}), not {scenario.name!r} "
                         f"(profile {scenario.profile!r}, hash {scenario.digest()})")
    return manifest


def read_manifest(run_dir: str | Path) -> dict:
    """The manifest of a run directory (ValueError if it has none)."""
    path = Path(run_dir) / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a run directory's manifest ({err})") from None


def _remove_temporaries(path: Path) -> None:
    """Remove the temporary files killed writers left in a run directory and its cell stores."""
    for directory in [path, *(path / "cells").glob("*")]:
        if directory.is_dir():
            remove_stale_temporaries(directory)


def _plain(obj):
    """JSON for numpy scalars and arrays in cell results."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cell results must be JSON data, got {type(obj).__name__}")


def _read_cell(path: Path, key: str) -> dict | None:
    """A stored cell (its ``result`` and, where measured, its cost), or None when absent, unreadable or stored for
    another cell."""
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return stored if isinstance(stored, dict) and stored.get("key") == key and "result" in stored else None


def _cost(stored: dict) -> dict | None:
    return {k: stored[k] for k in COST_FIELDS} if all(k in stored for k in COST_FIELDS) else None


COST_FIELDS = ("cpu_s", "peak_rss_mb")


def _peak_rss_mb() -> float:
    """This process's peak resident memory so far, MiB (``ru_maxrss`` is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def measured(task: tuple[Callable, object]) -> tuple[object, dict]:
    """``fn(cell)`` of ``task = (fn, cell)`` in a worker, with what it cost there: the CPU seconds of the worker
    process during the cell (its threads included) and the process's peak resident memory after it."""
    fn, cell = task
    start = time.process_time()
    result = fn(cell)
    return result, {"cpu_s": round(time.process_time() - start, 3), "peak_rss_mb": round(_peak_rss_mb(), 1)}


def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
