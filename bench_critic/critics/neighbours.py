"""K-nearest-neighbour search for the local GP: exact -- a k-d tree in low dimension, a certified float32 matmul
screen in high dimension (H-CRITIC's 87-D queries) -- or, on request, approximate: faiss's HNSW graph."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Literal, get_args

import numpy as np
import torch
from scipy.spatial import cKDTree

from bench_critic.critics.options import HNSWOptions, NeighbourIndexName

NeighbourIndex = NeighbourIndexName

KDTREE_MAX_DIM = 16
"""Largest input dimension for which ``"auto"`` picks a k-d tree: above ~16-D a k-d tree visits most leaves
and loses to one dense matmul (CRITIC's 7-D queries get the tree, H-CRITIC's 87-D ones brute force)."""

_BRUTE_ELEMENTS = 1 << 23  # distance-matrix entries per brute-force chunk (32 MiB of float32)
_U32 = 2.0**-24  # float32 unit roundoff


ANN_EXTRA = "ann"
"""The optional dependency group that installs the approximate index's library (faiss-cpu)."""


class NearestNeighbours:
    """The K nearest of N points (rows of ``xn``, already normalized) to each query, nearest first.

    ``"kdtree"`` and ``"brute"`` are exact and agree with each other row for row. ``"hnsw"`` is approximate: faiss's
    ``IndexHNSWFlat`` graph (float32) with the settings ``hnsw``, built single-threaded so that the graph -- and
    so every search -- is a function of the points, their order, the settings and ``seed`` alone (faiss's
    multi-threaded insertion is not deterministic); searches run on ``torch.get_num_threads()`` threads (each
    query's search is independent, so their result does not depend on the count). Its K results are re-ranked
    by exact float64 distances; a query it returns fewer than K for is searched exactly.
    """

    def __init__(self, xn: torch.Tensor, k: int, index: NeighbourIndex = "auto", hnsw: HNSWOptions | None = None,
                 seed: int = 0):
        n, dim = xn.shape
        if not 1 <= k <= n:
            raise ValueError(f"k must be in [1, {n}] (the number of training points), got {k}")
        if index == "auto":
            index = "kdtree" if dim <= KDTREE_MAX_DIM else "brute"
        if index not in get_args(NeighbourIndexName):
            raise ValueError(f"neighbour_index must be one of {', '.join(map(repr, get_args(NeighbourIndexName)))}, "
                             f"got {index!r}")
        self.k, self.dim = k, dim
        self.index: Literal["kdtree", "brute", "hnsw"] = index
        self._xn = xn
        self._tree: cKDTree | None = None
        self._hnsw = None
        self.hnsw: HNSWOptions | None = None  # the HNSW graph's settings ("hnsw" only)
        self.brute_rechecks = 0  # queries whose float32 screen was not certified and were searched in float64
        self.hnsw_fallbacks = 0  # queries the HNSW graph returned fewer than K points for, searched exactly
        if index == "kdtree":
            self._tree = cKDTree(xn.numpy())
        elif index == "hnsw":
            self.hnsw = hnsw if hnsw is not None else HNSWOptions()
            self._hnsw = _build_hnsw(xn, self.hnsw, seed)
            self._sqnorm = (xn * xn).sum(dim=1)  # for the exact fallback only
        else:
            sqnorm = (xn * xn).sum(dim=1)
            # float32 copies for the screening matmul (half the memory traffic and ~1.7x the speed of float64).
            self._xn32 = xn.float()
            self._sqnorm32 = sqnorm.float()
            self._sqnorm = sqnorm
            self._max_norm = float(sqnorm.max().sqrt()) * (1 + 1e-6)

    @property
    def n(self) -> int:
        return int(self._xn.shape[0])

    def search(self, qn: np.ndarray) -> torch.Tensor:
        """(B, K) int64 indices of the nearest rows to each normalized query of ``qn`` (B, D)."""
        if len(qn) == 0:
            return torch.empty((0, self.k), dtype=torch.int64)
        if self._tree is not None:
            # workers=1: the planner may already run one search per core; the caller owns the parallelism.
            _, idx = self._tree.query(qn, k=self.k, workers=1)
            return torch.from_numpy(np.asarray(idx, dtype=np.int64).reshape(len(qn), self.k))
        if self._hnsw is not None:
            return self._approximate(qn)
        return self._brute(torch.from_numpy(qn))

    def set_ef_search(self, ef_search: int) -> None:
        """Widen or narrow the HNSW search's candidate list (``hnsw.ef_search``) without rebuilding the graph."""
        if self._hnsw is None:
            raise ValueError(f"ef_search is a setting of the 'hnsw' neighbour index, not of {self.index!r}")
        if ef_search < self.k:
            raise ValueError(f"ef_search must be at least k ({self.k}), got {ef_search}")
        self.hnsw = self.hnsw.model_copy(update={"ef_search": HNSWOptions(ef_search=ef_search).ef_search})
        self._hnsw.hnsw.efSearch = ef_search

    @property
    def index_bytes(self) -> int:
        """Memory the search structure holds beyond the float64 points it was given (HNSW: faiss's float32 copy of
        them and its graph; brute force: the float32 copy; k-d tree: its node and index arrays)."""
        if self._hnsw is not None:
            graph = self._hnsw.hnsw
            links = graph.neighbors.size() * 4 + graph.levels.size() * 4 + graph.offsets.size() * 8
            return int(self._hnsw.ntotal * self.dim * 4 + links)  # float32 vectors, int32 links and levels
        if self._tree is not None:
            return int(self._tree.indices.nbytes + self._tree.data.nbytes)  # cKDTree keeps its own copy of the data
        return int(self._xn32.nbytes + self._sqnorm32.nbytes + self._sqnorm.nbytes)

    def _approximate(self, qn: np.ndarray) -> torch.Tensor:
        """The HNSW graph's K nearest, re-ranked by exact float64 distances (stable: ties keep the graph's order)."""
        import faiss

        with _faiss_threads(faiss, torch.get_num_threads()):
            _, found = self._hnsw.search(np.ascontiguousarray(qn, dtype=np.float32), self.k)
        found = torch.from_numpy(np.asarray(found, dtype=np.int64))
        q = torch.from_numpy(qn)
        short = (found < 0).any(dim=1)
        if bool(short.any()):  # a graph cut off from part of the data (only seen with tiny ef on tiny data)
            found[short] = self._exact(q[short])
            self.hnsw_fallbacks += int(short.sum())
        diff = self._xn[found] - q[:, None, :]
        order = torch.sort((diff * diff).sum(-1), dim=1, stable=True).indices
        return found.gather(1, order)

    def _brute(self, q: torch.Tensor) -> torch.Tensor:
        """Exact K nearest neighbours by a float32 matmul screen, re-ranked and certified in float64.

        The screen keeps the C = 2K + 16 smallest float32 values of |x|^2 - 2 q.x (|q|^2 cannot change a
        row's ranking). Those C candidates are re-ranked by exact float64 distances. The result is certified
        exact when the K-th exact distance is below every non-candidate's smallest possible exact distance:
        the C-th float32 value minus a worst-case float32 error bound (rounding of the inputs, a length-D dot
        product, the addition). Rows that fail the check (near-duplicate points, far-away queries) are
        searched again entirely in float64 -- rare, and counted in ``brute_rechecks``.
        """
        n, k = self.n, self.k
        c = min(n, 2 * k + 16)
        # Reduced-precision float32 matmuls (bf16/tf32 modes) would void the error bound: stay in float64.
        screen = torch.get_float32_matmul_precision() == "highest" and c < n
        rows = max(1, _BRUTE_ELEMENTS // n)  # bounds the (rows, N) distance block
        bound_factor = 2.0 * (self.dim + 4) * _U32
        out = []
        for start in range(0, len(q), rows):
            block = q[start:start + rows]
            if not screen:
                out.append(self._exact(block))
                continue
            d32 = torch.addmm(self._sqnorm32, block.float(), self._xn32.T, alpha=-2.0)
            cand_d32, cand = torch.topk(d32, c, dim=1, largest=False, sorted=True)
            diff = self._xn[cand] - block[:, None, :]  # explicit differences: no cancellation in the re-rank
            exact, order = torch.sort((diff * diff).sum(-1), dim=1, stable=True)
            top = cand.gather(1, order[:, :k])
            qnorm = block.norm(dim=1)
            bound = bound_factor * (self._max_norm + qnorm) ** 2
            qq = qnorm * qnorm
            safe = exact[:, k - 1] - qq < cand_d32[:, -1].double() - bound
            if not bool(safe.all()):
                unsafe = ~safe
                top[unsafe] = self._exact(block[unsafe])
                self.brute_rechecks += int(unsafe.sum())
            out.append(top)
        return torch.cat(out)

    def _exact(self, block: torch.Tensor) -> torch.Tensor:
        """K nearest neighbours of ``block`` by a float64 matmul, re-ranked by explicit differences."""
        d = torch.addmm(self._sqnorm, block, self._xn.T, alpha=-2.0)
        c = min(self.n, 2 * self.k + 16)  # a margin against the Gram identity's float64 cancellation
        cand = torch.topk(d, c, dim=1, largest=False, sorted=True).indices
        diff = self._xn[cand] - block[:, None, :]
        order = torch.sort((diff * diff).sum(-1), dim=1, stable=True).indices
        return cand.gather(1, order[:, :self.k])


@contextmanager
def _faiss_threads(faiss, threads: int):
    """faiss's OpenMP thread count set to ``threads`` for the block, then put back."""
    before = faiss.omp_get_max_threads()
    faiss.omp_set_num_threads(threads)
    try:
        yield
    finally:
        faiss.omp_set_num_threads(before)


def _build_hnsw(xn: torch.Tensor, options: HNSWOptions, seed: int):
    """faiss's HNSW graph over the rows of ``xn``, built on one thread (deterministic), levels drawn from ``seed``."""
    try:
        import faiss
    except ImportError as err:
        raise ImportError(f"neighbour_index 'hnsw' needs the faiss library (faiss-cpu), which is not installed: "
                          f"pip install 'bench-critic[{ANN_EXTRA}]' ({err})") from None
    if not 0 <= seed < 2**63:
        raise ValueError(f"seed must be in [0, 2**63), got {seed}")
    index = faiss.IndexHNSWFlat(xn.shape[1], options.m)
    index.hnsw.efConstruction = options.ef_construction
    index.hnsw.efSearch = options.ef_search
    index.hnsw.rng = faiss.RandomGenerator(seed)  # the nodes' levels (faiss's own default seed is 12345)
    with _faiss_threads(faiss, 1):
        index.add(np.ascontiguousarray(xn.numpy(), dtype=np.float32))
    return index
