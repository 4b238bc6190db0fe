"""The artifact cache (``bench-critic cache ls | verify | gc``): what is stored, whether it is intact, cleanup.

Layout under the cache root, every entry named by the hash of exactly what determines it:
``episodes/<data key>/`` (one parquet per episode, the consolidated ``dataset-N.parquet`` with its
checksum in ``dataset-N.json``), ``models/<model key>/`` (``model.json`` + ``weights.pt``: transition
models, ensembles and classifiers) and ``critic_data/<key>.npz`` (Algorithm 1 samples). A corrupt or
partial entry is never used (each loader checks it and rebuilds); ``verify`` runs the same checks.
"""

from __future__ import annotations

import json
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
            files = _files(path)
            key = path.stem if path.is_file() else path.name
            out.append(Entry(kind, key, path, sum(f.stat().st_size for f in files), len(files),
                             max((f.stat().st_mtime for f in files), default=path.stat().st_mtime)))
    return out


def _verify_episodes(path: Path) -> list[str]:
    from bench_critic.data.store import read_episode

    problems = []
    for meta_path in sorted(path.glob("dataset-*.json")):
        table = meta_path.with_suffix(".parquet")
        try:
            expected = json.loads(meta_path.read_text()).get("sha256")
        except (OSError, ValueError) as err:
            problems.append(f"{meta_path.name}: unreadable ({err})")
            continue
        if not table.is_file():
            problems.append(f"{table.name}: missing (its {meta_path.name} exists)")
        elif sha256_file(table) != expected:
            problems.append(f"{table.name}: sha256 differs from {meta_path.name}")
    for ep in sorted(path.glob("ep_*.parquet")):
        if read_episode(ep, int(ep.stem.split("_")[1])) is None:
            problems.append(f"{ep.name}: corrupt or partial")
    return problems


def _verify_model(path: Path) -> list[str]:
    from bench_critic.models.classifier import FailureClassifier
    from bench_critic.models.transition import ModelFileError, TransitionModel

    try:
        kind = json.loads((path / "model.json").read_text()).get("kind")
    except (OSError, ValueError) as err:
        return [f"model.json: unreadable ({err})"]
    loader = FailureClassifier.load if kind == "classifier" else TransitionModel.load
    try:
        loader(path)
    except ModelFileError as err:
        return [str(err)]
    return []


def _verify_critic_data(path: Path) -> list[str]:
    from bench_critic.critics.setup import load_samples

    return [] if load_samples(path) is not None else [f"{path.name}: corrupt or partial"]


def verify(entry: Entry) -> list[str]:
    """What is wrong with ``entry`` (empty when intact)."""
    check = {"episodes": _verify_episodes, "models": _verify_model, "critic_data": _verify_critic_data}[entry.kind]
    return check(entry.path)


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
        problems = verify(entry)
        why = "; ".join(problems) if problems else (
            f"unused for over {older_than_days:g} days" if cutoff is not None and entry.modified < cutoff else None)
        if why is None:
            continue
        if not dry_run:
            remove(entry)
        removed.append((entry, why))
    return removed
