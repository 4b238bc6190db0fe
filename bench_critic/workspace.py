"""The workspace a planning problem is posed in, estimated from the collected data: an occupancy grid of the
object positions the hand visited, a cell valid where it was visited at least ``min_visits`` times. Planning
outside it would trust the model where it never saw data.

numpy only, and below both its readers: the planner (``planning/problem.py``) and the reports that draw the
visited region from a dataset (``reports/workspace.py``), which import no planning module.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


class ProblemError(ValueError):
    """A planning problem that cannot be posed (no data to estimate its workspace from, its goal in an obstacle or
    outside the workspace, ...: ``planning/problem.py`` raises it too)."""


def cell_centres(x0: float, y0: float, cell_mm: float, mask) -> np.ndarray:
    """(n, 2) centres (mm) of the cells where ``mask`` is non-zero; ``mask[i, j]`` is the cell whose lower-left
    corner is ``(x0 + j * cell_mm, y0 + i * cell_mm)``."""
    i, j = np.nonzero(mask)
    return np.stack([x0 + (j + 0.5) * cell_mm, y0 + (i + 0.5) * cell_mm], axis=1)


@dataclass(frozen=True)
class Workspace:
    """An occupancy grid over object positions (mm): ``mask[i, j]`` is the cell [x0 + j c, y0 + i c)."""

    x0: float
    y0: float
    cell_mm: float
    mask: np.ndarray  # (ny, nx) bool

    @classmethod
    def from_positions(cls, xy, cell_mm: float, min_visits: int) -> Workspace:
        xy = np.asarray(xy, dtype=float)
        if len(xy) == 0:
            raise ProblemError("no positions to estimate the workspace from")
        lo = np.floor(xy.min(axis=0) / cell_mm) * cell_mm - cell_mm
        idx = np.floor((xy - lo) / cell_mm).astype(int)
        shape = idx.max(axis=0) + 2
        counts = np.zeros((shape[1], shape[0]), dtype=np.int64)
        np.add.at(counts, (idx[:, 1], idx[:, 0]), 1)
        return cls(float(lo[0]), float(lo[1]), float(cell_mm), counts >= min_visits)

    @classmethod
    def box(cls, lo, hi, cell_mm: float = 1.0) -> Workspace:
        """Every cell of the box [lo, hi) valid (for synthetic problems)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        n = np.ceil((hi - lo) / cell_mm).astype(int)
        return cls(float(lo[0]), float(lo[1]), float(cell_mm), np.ones((n[1], n[0]), dtype=bool))

    def contains(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        j = np.floor((p[..., 0] - self.x0) / self.cell_mm).astype(int)
        i = np.floor((p[..., 1] - self.y0) / self.cell_mm).astype(int)
        ny, nx = self.mask.shape
        ok = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
        out = np.zeros(p.shape[:-1], dtype=bool)
        out[ok] = self.mask[i[ok], j[ok]]
        return out

    def cell_centres(self) -> np.ndarray:
        return cell_centres(self.x0, self.y0, self.cell_mm, self.mask)

    @cached_property
    def _centres(self) -> np.ndarray:  # found once: a planner samples every round
        return self.cell_centres()

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` positions uniform over the valid cells."""
        centres = self._centres
        pick = centres[rng.integers(len(centres), size=n)]
        return pick + (rng.random((n, 2)) - 0.5) * self.cell_mm

    def spec(self) -> dict:
        return {"cell_mm": self.cell_mm, "x0": self.x0, "y0": self.y0, "mask": self.mask.astype(int).tolist()}
