"""Run directories: the unit of record of a ``bench-critic run``.

``runs/<scenario>/<UTC time>-<hash>/`` (or ``--out``) holds ``manifest.json`` -- the resolved scenario
and its hash, seeds, command line, provenance (git commit, package versions, host), stage timings and a
status that is set to ``complete`` last -- and the run's tables, figures and report.
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from pathlib import Path

from bench_critic.scenario import Scenario
from bench_critic.tracking.atomic import atomic_write_json
from bench_critic.tracking.provenance import provenance

MANIFEST = "manifest.json"


class RunDir:
    """A run directory and its manifest (rewritten atomically at each change)."""

    def __init__(self, path: Path, scenario: Scenario, command: str):
        self.path = path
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
        self._write()

    @classmethod
    def create(cls, scenario: Scenario, command: str, out: str | Path | None = None,
               root: str | Path = "runs") -> RunDir:
        if out is None:
            stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            out = Path(root) / scenario.name / f"{stamp}-{scenario.digest()[:8]}"
        return cls(Path(out), scenario, command)

    def _write(self) -> None:
        atomic_write_json(self.path / MANIFEST, self.manifest)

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

    def complete(self) -> None:
        self.manifest["status"] = "complete"
        self.manifest["finished_utc"] = _utc()
        self._write()


def read_manifest(run_dir: str | Path) -> dict:
    """The manifest of a run directory (ValueError if it has none)."""
    path = Path(run_dir) / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a run directory's manifest ({err})") from None


def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
