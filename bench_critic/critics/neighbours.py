"""Exact K-nearest-neighbour search for the local GP: a k-d tree in low dimension, a certified float32
matmul screen in high dimension (H-CRITIC's 87-D queries)."""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from scipy.spatial import cKDTree

NeighbourIndex = Literal["auto", "kdtree", "brute"]

KDTREE_MAX_DIM = 16
"""Largest input dimension for which ``"auto"`` picks a k-d tree: above ~16-D a k-d tree visits most leaves
and loses to one dense matmul (CRITIC's 7-D queries get the tree, H-CRITIC's 87-D ones brute force)."""

_BRUTE_ELEMENTS = 1 << 23  # distance-matrix entries per brute-force chunk (32 MiB of float32)
_U32 = 2.0**-24  # float32 unit roundoff


class NearestNeighbours:
    """The K nearest of N points (rows of ``xn``, already normalized) to each query, nearest first."""

    def __init__(self, xn: torch.Tensor, k: int, index: NeighbourIndex = "auto"):
        n, dim = xn.shape
        if not 1 <= k <= n:
            raise ValueError(f"k must be in [1, {n}] (the number of training points), got {k}")
        if index == "auto":
            index = "kdtree" if dim <= KDTREE_MAX_DIM else "brute"
        if index not in ("kdtree", "brute"):
            raise ValueError(f"neighbour_index must be 'auto', 'kdtree' or 'brute', got {index!r}")
        self.k, self.dim = k, dim
        self.index: Literal["kdtree", "brute"] = index
        self._xn = xn
        self._tree: cKDTree | None = None
        self.brute_rechecks = 0  # queries whose float32 screen was not certified and were searched in float64
        if index == "kdtree":
            self._tree = cKDTree(xn.numpy())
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
        return self._brute(torch.from_numpy(qn))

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
