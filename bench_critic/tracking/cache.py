"""The artifact cache (``bench-critic cache ls | verify | gc``): what is stored, whether it is intact, cleanup.

Layout under the cache root, every entry named by the hash of exactly what determines it (the producing
code's ``FORMAT_VERSION`` included):
``episodes/<data key>/`` (one parquet per episode, the consolidated ``dataset-N.parquet`` with its
checksum in ``dataset-N.json``), ``models/<model key>/`` (``model.json`` + ``weights.pt``: transition
models, ensembles and classifiers) and ``critic_data/<key>.npz`` (Algorithm 1 samples). A corrupt or
partial entry is never used (each loader checks it and rebuilds); ``verify`` runs the same checks and
reports what is wrong, one line per problem, without ever raising.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from bench_critic.tracking.atomic import sha256_file

KINDS = ("episodes", "models", "critic_data")


@dataclass(frozen=True)
class Entry:
    kind: str
    key: str
    path: Path
    bytes: int
    files: int
    modified: float  # newest file's mtime

    def row(self) -> dict:
        return {"kind": self.kind, "key": self.key, "MB": round(self.bytes / 2**20, 2), "files": self.files,
                "modified_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime(self.modified))}


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _stat(path: Path) -> tuple[int, float]:
    """(size, mtime) of a file, zeros if it vanished meanwhile (a concurrent gc or writer)."""
    try:
        st = path.stat()
    except OSError:
        return 0, 0.0
    return st.st_size, st.st_mtime


def _files(path: Path) -> list[Path]:
    return [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())


def entries(root: str | Path) -> list[Entry]:
    """Every entry of the cache at ``root`` (nothing when it does not exist)."""
    root = Path(root)
    out = []
    for kind in KINDS:
        base = root / kind
        if not base.is_dir():
            continue
        for path in sorted(base.iterdir()):
            stats = [_stat(f) for f in _files(path)]
            key = path.stem if path.is_file() else path.name
            out.append(Entry(kind, key, path, sum(s for s, _ in stats), len(stats),
                             max((m for _, m in stats), default=_stat(path)[1])))
    return out


def _verify_episodes(path: Path) -> list[str]:
    return [message for _, message in _episode_damage(path)]


def _episode_damage(path: Path) -> list[tuple[list[Path], str]]:
    """What is wrong with an episodes entry: (the files to remove for it, the problem), one per problem. Only the
    damaged files go: the collector reruns just the missing episodes and consolidates again."""
    from bench_critic.data.store import read_arcs, read_dataset_meta, read_episode

    if not path.is_dir():
        return [([path], f"{path.name}: not a directory of episode files")]
    problems = []
    for meta_path in sorted(path.glob("dataset-*.json")):
        table = meta_path.with_suffix(".parquet")
        pair = [meta_path, table]
        try:
            expected = read_dataset_meta(meta_path)["sha256"]
        except ValueError as err:
            problems.append((pair, f"{meta_path.name}: {err}"))
            continue
        if not table.is_file():
            problems.append((pair, f"{table.name}: missing (its {meta_path.name} exists)"))
            continue
        try:
            actual = sha256_file(table)
        except OSError as err:
            problems.append((pair, f"{table.name}: unreadable ({_one_line(err)})"))
            continue
        if actual != expected:
            problems.append((pair, f"{table.name}: sha256 differs from {meta_path.name}"))
    for ep in sorted(path.glob("ep_*.parquet")):
        index = ep.stem.split("_", 1)[1]
        if not index.isdigit():
            problems.append(([ep], f"{ep.name}: not an episode file name (ep_<index>.parquet)"))
        elif read_episode(ep, int(index)) is None:
            problems.append(([ep], f"{ep.name}: corrupt or partial"))
    arcs = path / "arcs.parquet"
    if arcs.exists() and read_arcs(arcs) is None:
        problems.append(([arcs], f"{arcs.name}: corrupt or partial"))
    return problems


def _verify_model(path: Path) -> list[str]:
    from bench_critic.models.classifier import FailureClassifier
    from bench_critic.models.transition import META, ModelFileError, TransitionModel

    if not path.is_dir():
        return [f"{path.name}: not a model directory"]
    try:
        kind = json.loads((path / META).read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        kind = None  # the loader says what is wrong with the file
    loader = FailureClassifier.load if kind == "classifier" else TransitionModel.load
    try:
        loader(path)
    except ModelFileError as err:
        return [_one_line(str(err).replace(f"{path}{os.sep}", ""))]
    return []


def _verify_critic_data(path: Path) -> list[str]:
    from bench_critic.critics.setup import SamplesFileError, read_samples

    try:
        read_samples(path)
    except SamplesFileError as err:
        return [f"{path.name}: {err}"]
    return []


def verify(entry: Entry) -> list[str]:
    """What is wrong with ``entry`` (empty when intact), one line per problem; never raises for a damaged entry."""
    check = {"episodes": _verify_episodes, "models": _verify_model, "critic_data": _verify_critic_data}[entry.kind]
    try:
        return check(entry.path)
    except Exception as err:  # a damage no check foresaw is still a damaged entry, never a traceback
        return [f"{entry.path.name}: unreadable ({type(err).__name__}: {_one_line(err)})"]


def remove(entry: Entry) -> None:
    if entry.path.is_dir():
        shutil.rmtree(entry.path)
    else:
        entry.path.unlink()


def gc(root: str | Path, older_than_days: float | None = None, dry_run: bool = False) -> list[tuple[Entry, str]]:
    """Remove leftover temporaries, entries that fail ``verify`` and (optionally) entries unused for a while.

    Returns what was (or, with ``dry_run``, would be) removed and why. Removing an entry only costs its
    recomputation: every stage rebuilds what it does not find.
    """
    from bench_critic.tracking.atomic import remove_stale_temporaries

    root = Path(root)
    if not dry_run and root.is_dir():
        for d in [root, *(p for p in root.rglob("*") if p.is_dir())]:
            remove_stale_temporaries(d)
    cutoff = None if older_than_days is None else time.time() - older_than_days * 86400
    removed = []
    for entry in entries(root):
        if entry.kind == "episodes" and not (cutoff is not None and entry.modified < cutoff):
            removed += _gc_episodes(entry, dry_run)  # the damaged files only: the intact episodes are kept
            continue
        problems = verify(entry)
        why = "; ".join(problems) if problems else (
            f"unused for over {older_than_days:g} days" if cutoff is not None and entry.modified < cutoff else None)
        if why is None:
            continue
        if not dry_run:
            remove(entry)
        removed.append((entry, why))
    return removed


def _gc_episodes(entry: Entry, dry_run: bool) -> list[tuple[Entry, str]]:
    """Remove the damaged files of an episodes entry (the whole entry only where it is not a directory): one
    (entry, why) per problem, the entry's path being the file (or files' first) removed."""
    out = []
    for files, why in _episode_damage(entry.path):
        present = [f for f in files if f.exists()]
        if not dry_run:
            for f in present:
                remove(Entry(entry.kind, entry.key, f, 0, 1, 0.0))
        stats = [_stat(f) for f in present]
        first = present[0] if present else files[0]
        out.append((Entry(entry.kind, entry.key, first, sum(sz for sz, _ in stats), len(present),
                          max((m for _, m in stats), default=0.0)), why))
    return out

