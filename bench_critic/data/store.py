"""Collected datasets: a content-addressed, resumable cache of episode files, and episode splits.

Layout under the cache root::

    episodes/<key>/ep_000000.parquet ...   one file per finished episode (written atomically)
    episodes/<key>/arcs.parquet            quasi-static arcs of the same hand
    episodes/<key>/dataset-<N>.parquet     episodes 0..N-1 in one table
    episodes/<key>/dataset-<N>.json        its metadata, written last: its presence marks completion

``key`` hashes exactly what determines an episode's content (hand config, collection settings, seed),
not the number of episodes: a larger profile reuses a smaller one's episodes and adds the rest.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from bench_critic.data.episodes import (
    ACTION_NAMES,
    COLUMNS,
    NEXT_NAMES,
    STATE_NAMES,
    EpisodeTask,
    quasi_static_arcs,
    run_episode,
)
from bench_critic.executors import Executor, SerialExecutor
from bench_critic.hashing import config_hash
from bench_critic.scenario import Scenario
from bench_critic.seeding import generator
from bench_critic.tracking.atomic import (
    atomic_write,
    atomic_write_json,
    read_json_object,
    remove_stale_temporaries,
    sha256_file,
)
from bench_critic.tracking.provenance import provenance

# The version of the episodes this module and data/episodes.py collect, part of their cache key (``data_key``):
# bump when the output of this code changes (the random-action policy, the simulation loop, the episode table), so
# that no stale episodes are reused.
FORMAT_VERSION = 1


def data_key(scenario: Scenario) -> str:
    """Cache key of the scenario's episodes."""
    design = scenario.hand.design
    return config_hash({"format": FORMAT_VERSION, "hand_model": [design.name, design.version],
                        "pybullet": _version("pybullet"), "numpy": _version("numpy"), "seed": scenario.seed,
                        "hand": scenario.hand.model_dump(mode="json"),
                        "collection": scenario.data.collection_key()})


def _version(package: str) -> str:
    """The release of a package that episodes depend on (physics: pybullet; random streams: numpy)."""
    from importlib import metadata

    return metadata.version(package)


@dataclass
class Dataset:
    """A table of transitions (columns ``COLUMNS``) and its metadata."""

    table: pd.DataFrame
    meta: dict = field(default_factory=dict)

    @property
    def episode_ids(self) -> np.ndarray:
        return np.unique(self.table["episode"].to_numpy())

    def subset(self, episodes) -> Dataset:
        """The transitions of the given episodes only."""
        mask = self.table["episode"].isin(np.asarray(episodes))
        return Dataset(self.table[mask].reset_index(drop=True), dict(self.meta))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(states (N, 4), actions (N, 2), next states (N, 4)) as float arrays."""
        t = self.table
        return (t[list(STATE_NAMES)].to_numpy(float), t[list(ACTION_NAMES)].to_numpy(float),
                t[list(NEXT_NAMES)].to_numpy(float))


# The dataset a run has in hand (``reusing``): its stages' collectors take it instead of reading it again.
_REUSED: Dataset | None = None


@contextmanager
def reusing(dataset: Dataset):
    """Within the block, a collector whose key is ``dataset``'s returns it without reading or checking the files
    again: ``bench-critic run`` collects (or loads) the data once, then its kind's stages ask for them."""
    global _REUSED
    before, _REUSED = _REUSED, dataset
    try:
        yield dataset
    finally:
        _REUSED = before


def load_imported(directory: str | Path) -> Dataset:
    """The dataset of an imported recording's store (``bench-critic import``), its checksum and columns verified;
    ``ValueError`` saying why not."""
    out = Path(directory)
    metas = sorted(out.glob("dataset-*.json"))
    if len(metas) != 1:
        raise ValueError(f"{out}: not an imported recording (expected one dataset-N.json, found {len(metas)})")
    return _read_consolidated(metas[0].with_suffix(".parquet"), metas[0])


def _read_consolidated(table_path: Path, meta_path: Path) -> Dataset:
    """A consolidated table and its description, the table's sha256 and columns checked; ``ValueError`` saying
    which check failed."""
    meta = read_dataset_meta(meta_path)
    if not table_path.is_file() or sha256_file(table_path) != meta["sha256"]:
        raise ValueError(f"{table_path}: missing or changed since it was written (sha256 differs)")
    arrow = read_checked_table(table_path)
    if list(arrow.column_names) != list(COLUMNS):
        raise ValueError(f"{table_path}: columns {arrow.column_names}, expected {list(COLUMNS)}")
    return Dataset(arrow.to_pandas(), meta)


def _recorded_key(directory: Path) -> str | None:
    """The key an imported recording's description names (None where there is none yet)."""
    metas = sorted(directory.glob("dataset-*.json"))
    try:
        key = read_json_object(metas[0], "dataset description").get("key") if len(metas) == 1 else None
    except ValueError:
        return None
    return key if isinstance(key, str) else None


def episode_stats(table: pd.DataFrame) -> dict:
    """Episode lengths (median, mean, min, max) and how episodes ended (counts by failure kind)."""
    lengths = table.groupby("episode", observed=True).size()
    ends = table.groupby("episode", observed=True)["failure"].last().astype(str).value_counts()
    return {"episode_length": {"median": float(lengths.median()), "mean": round(float(lengths.mean()), 1),
                               "min": int(lengths.min()), "max": int(lengths.max())},
            "episode_end": {str(k): int(v) for k, v in ends.items()}}


def split_episodes(episode_ids, model_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Split episodes into (H_model, H_critic) by a seeded permutation; both sorted, disjoint."""
    ids = np.asarray(sorted(episode_ids))
    if len(ids) < 2:
        raise ValueError(f"need at least 2 episodes to split, got {len(ids)}")
    perm = generator(seed, "split").permutation(ids)
    n_model = min(len(ids) - 1, max(1, int(round(model_fraction * len(ids)))))
    return np.sort(perm[:n_model]), np.sort(perm[n_model:])


def take_fraction(episode_ids, fraction: float, seed: int, name: str) -> np.ndarray:
    """The first ``fraction`` of a seeded permutation of ``episode_ids`` (at least one).

    The permutation depends on ``seed`` and ``name`` only, so increasing fractions give nested subsets.
    """
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction}")
    ids = np.asarray(sorted(episode_ids))
    perm = generator(seed, f"fraction:{name}").permutation(ids)
    return np.sort(perm[: max(1, int(np.ceil(fraction * len(ids))))])


def _write_table(path: Path, table: pd.DataFrame, metadata: dict[str, str]) -> None:
    arrow = pa.Table.from_pandas(table, preserve_index=False)
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}),
                                           **{k.encode(): v.encode() for k, v in metadata.items()}})
    # Page checksums: a file whose bytes changed fails to read instead of loading altered numbers.
    atomic_write(path, lambda p: pq.write_table(arrow, p, write_page_checksum=True))


def read_checked_table(path: Path) -> pa.Table:
    """A parquet file of the cache, its page checksums verified (a changed byte fails instead of loading)."""
    return pq.read_table(path, page_checksum_verification=True)


def read_episode(path: Path, index: int) -> pd.DataFrame | None:
    """The episode file's table, or None if it is missing, unreadable or not episode ``index``."""
    if not path.is_file():
        return None
    try:
        arrow = read_checked_table(path)
        meta = arrow.schema.metadata or {}
        if meta.get(b"bench_critic.episode") != str(index).encode() or list(arrow.column_names) != list(COLUMNS):
            return None
        table = arrow.to_pandas()
        if int(meta.get(b"bench_critic.rows", b"-1")) != len(table):
            return None
        return table
    except (OSError, pa.ArrowException, ValueError, KeyError, TypeError, IndexError):
        return None


def read_arcs(path: Path) -> pd.DataFrame | None:
    """The cached quasi-static arcs, or None if the file is missing or unreadable."""
    if not path.is_file():
        return None
    try:
        return read_checked_table(path).to_pandas()
    except (OSError, pa.ArrowException, ValueError, KeyError, TypeError, IndexError):
        return None


def read_dataset_meta(path: Path) -> dict:
    """A consolidated dataset's metadata (``dataset-N.json``); ``ValueError`` saying why if it is unusable."""
    meta = read_json_object(path, "dataset description")
    if not isinstance(meta.get("sha256"), str):
        raise ValueError("no sha256 of its table")
    return meta


class Collector:
    """Collects, caches and loads the scenario's dataset.

    Args:
        scenario: the resolved scenario.
        cache_root: the artifact cache directory.
        executor: where episodes run (serial by default).
        progress: a callback ``progress(done, total, transitions)`` called as episodes finish.
    """

    def __init__(self, scenario: Scenario, cache_root: str | Path, executor: Executor | None = None,
                 progress: Callable[[int, int, int], None] | None = None):
        self.scenario = scenario
        self.recorded = scenario.data.recorded
        if self.recorded is None:
            self.key = data_key(scenario)
            self.dir = Path(cache_root) / "episodes" / self.key
        else:  # a recorded system: the imported store, keyed by what it was imported from
            self.dir = Path(cache_root) / "recorded" / self.recorded
            self.key = _recorded_key(self.dir) or config_hash({"recorded": self.recorded})
        self.executor = executor or SerialExecutor()
        self.progress = progress
        self.stats: dict[str, float] = {}

    @property
    def n_episodes(self) -> int:
        return self.scenario.data.episodes

    def episode_path(self, index: int) -> Path:
        return self.dir / f"ep_{index:06d}.parquet"

    def dataset_paths(self) -> tuple[Path, Path]:
        if self.recorded is not None:
            metas = sorted(self.dir.glob("dataset-*.json"))
            meta = metas[0] if metas else self.dir / "dataset-0.json"
            return meta.with_suffix(".parquet"), meta
        return self.dir / f"dataset-{self.n_episodes}.parquet", self.dir / f"dataset-{self.n_episodes}.json"

    def load_complete(self) -> Dataset | None:
        """The consolidated dataset if it exists and its checksum matches, else None (the dataset in hand, inside
        ``reusing(dataset)`` for this key)."""
        if _REUSED is not None and _REUSED.meta.get("key") == self.key:
            return Dataset(_REUSED.table, dict(_REUSED.meta))
        if self.recorded is not None:
            try:
                return load_imported(self.dir)
            except (ValueError, OSError, pa.ArrowException):
                return None
        table_path, meta_path = self.dataset_paths()
        if not (table_path.is_file() and meta_path.is_file()):
            return None
        try:
            return _read_consolidated(table_path, meta_path)
        except (OSError, ValueError, pa.ArrowException, KeyError, TypeError, IndexError):
            return None

    def collect(self) -> Dataset:
        """Load the dataset, running (only) the episodes that are missing or corrupt."""
        done = self.load_complete()
        if done is not None:
            self.stats = {"episodes_run": 0, "transitions_run": 0, "seconds": 0.0}
            return done
        if self.recorded is not None:
            try:
                load_imported(self.dir)
            except (ValueError, OSError, pa.ArrowException) as err:
                raise ValueError(f"data.recorded: {self.recorded!r}: no usable imported recording at {self.dir} "
                                 f"({err}); import it first: bench-critic import t42 FILES... --name "
                                 f"{self.recorded} --out {self.dir}") from None
        self.dir.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(self.dir)
        tables: dict[int, pd.DataFrame] = {}
        missing = []
        for i in range(self.n_episodes):
            t = read_episode(self.episode_path(i), i)
            if t is None:
                missing.append(i)
            else:
                tables[i] = t
        transitions = sum(len(t) for t in tables.values())
        if self.progress:
            self.progress(len(tables), self.n_episodes, transitions)
        started = provenance()  # the code as it was when the simulation started
        start = time.perf_counter()
        tasks = [EpisodeTask(self.scenario.hand, self.scenario.data, self.scenario.seed, i) for i in missing]
        run = 0
        for task, table in zip(tasks, self.executor.map(run_episode, tasks), strict=True):
            _write_table(self.episode_path(task.index), table,
                         {"bench_critic.episode": str(task.index), "bench_critic.rows": str(len(table))})
            tables[task.index] = table
            transitions += len(table)
            run += len(table)
            if self.progress:
                self.progress(len(tables), self.n_episodes, transitions)
        seconds = time.perf_counter() - start
        self.stats = {"episodes_run": len(missing), "transitions_run": run, "seconds": seconds}
        self._arcs()
        return self._consolidate(tables, started)

    def _arcs(self) -> pd.DataFrame:
        path = self.dir / "arcs.parquet"
        cached = read_arcs(path)
        if cached is not None:
            return cached
        if self.recorded is not None:
            raise ValueError(f"{path}: the recording's arcs are missing or unreadable: import it again")
        arcs = quasi_static_arcs(self.scenario.hand, self.scenario.seed)
        _write_table(path, arcs, {})
        return arcs

    def arcs(self) -> pd.DataFrame:
        """The quasi-static arcs of this scenario's hand (computed once, then cached)."""
        return self._arcs()

    def _consolidate(self, tables: dict[int, pd.DataFrame], started: dict) -> Dataset:
        table = pd.concat([tables[i] for i in range(self.n_episodes)], ignore_index=True)
        table_path, meta_path = self.dataset_paths()
        _write_table(table_path, table, {})
        meta = {
            "key": self.key,
            "format": FORMAT_VERSION,
            "scenario": self.scenario.name,
            "seed": self.scenario.seed,
            "episodes": self.n_episodes,
            "transitions": int(len(table)),
            **episode_stats(table),
            "hand": self.scenario.hand.model_dump(mode="json"),
            "data": self.scenario.data.model_dump(mode="json"),
            "sha256": sha256_file(table_path),
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "provenance": started,
        }
        atomic_write_json(meta_path, meta)  # last: marks the dataset complete
        return Dataset(table, meta)
