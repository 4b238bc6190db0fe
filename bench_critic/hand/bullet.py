"""PyBullet for the hand package, imported without the build banner its C code prints on import ("pybullet build
time: ..."), and the silencing of C-level output that hides it (and each connect's "argv[0]=" line).

The one module that imports pybullet: no command's output carries a third party's banner.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import TextIO


@contextlib.contextmanager
def quiet(*streams: TextIO) -> Iterator[None]:
    """Silence the file descriptors of ``streams`` (C-level prints) for the duration of the block."""
    fds = []
    for stream in streams:
        try:
            fds.append(stream.fileno())
        except (AttributeError, OSError, ValueError):  # a captured stream without a descriptor: nothing to silence
            continue
        stream.flush()
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        with contextlib.suppress(OSError, AttributeError, TypeError):  # no C library to flush (Windows)
            ctypes.CDLL(None).fflush(None)  # C's buffered output goes where it was written: nowhere
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


# The banner goes to stdout on a terminal and to stderr otherwise: both are silenced around the import only.
with quiet(sys.stdout, sys.stderr):
    import pybullet  # noqa: E402
    from pybullet_utils import bullet_client  # noqa: E402

__all__ = ["bullet_client", "pybullet", "quiet"]
