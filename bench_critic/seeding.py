"""Named random streams: every random choice of a run flows from the scenario's one root seed.

``stream(seed, "data", 12)`` is the SeedSequence of episode 12 of the data stream; names are mapped to
spawn keys by a stable hash, so adding a stream never shifts the others.
"""

from __future__ import annotations

import zlib

import numpy as np


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


def stream(seed: int, name: str, *index: int) -> np.random.SeedSequence:
    """The SeedSequence of stream ``name`` (optionally its child ``index``) under root ``seed``."""
    return np.random.SeedSequence(entropy=seed, spawn_key=(_name_key(name), *index))


def int_seed(seed: int, name: str, *index: int) -> int:
    """A 32-bit int seed drawn from ``stream(seed, name, *index)``, for consumers that take an int root seed.

    It is drawn from its own named stream, so the studies' cells (``int_seed(s, "model_sweep", 0)``,
    ``int_seed(s, "critic_sweep", 0)``) neither reuse the root seed ``s`` nor each other's seeds.
    """
    return int(stream(seed, name, *index).generate_state(1)[0])


def generator(seed: int, name: str, *index: int) -> np.random.Generator:
    """A ``numpy.random.Generator`` on ``stream(seed, name, *index)``."""
    return np.random.default_rng(stream(seed, name, *index))


def child_seed(seed: int | np.random.SeedSequence, k: int) -> np.random.SeedSequence:
    """Child ``k`` of ``seed``, derived without mutating it (``SeedSequence.spawn`` counts its calls)."""
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, k), pool_size=seq.pool_size)
