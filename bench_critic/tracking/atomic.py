"""Atomic file writes: write a temporary file beside the target, fsync, then rename into place."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

TMP_SUFFIX = ".tmp"


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` and rename the result to ``path``; a failure leaves ``path`` untouched.

    The file is fsynced before the rename and the directory after it, so a completion marker written
    last survives a crash only if everything before it does.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, _umask_mode())  # mkstemp makes 0600 files
        with open(tmp_path, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def remove_stale_temporaries(directory: str | Path) -> int:
    """Delete temporary files that a killed writer left in ``directory``; return how many."""
    n = 0
    for leftover in Path(directory).glob(f".*{TMP_SUFFIX}"):
        if leftover.is_dir():
            continue  # not a writer's temporary (those are files)
        leftover.unlink(missing_ok=True)
        n += 1
    return n


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json_object(path: str | Path, what: str) -> dict:
    """The JSON object stored in ``path``; ``ValueError`` with a one-line reason naming ``what`` it should be."""
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"cannot read the {what} ({' '.join(str(err).split())})") from None
    if not isinstance(obj, dict):
        raise ValueError(f"not a {what} (a JSON {type(obj).__name__}, not an object)")
    return obj


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
