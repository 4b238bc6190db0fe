"""A planning problem: start state, goal region, obstacles and the valid workspace, with its validity test.

The workspace is estimated from the collected data: an occupancy grid of the object positions the hand
visited, a cell valid where it was visited at least ``min_visits`` times. Planning outside it would trust
the model where it never saw data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bench_critic.planning.geometry import Obstacle, obstacle_clearance


class ProblemError(ValueError):
    """A planning problem that cannot be posed (goal in an obstacle, outside the workspace, ...)."""


def cell_centres(x0: float, y0: float, cell_mm: float, mask) -> np.ndarray:
    """(n, 2) centres (mm) of the cells where ``mask`` is non-zero; ``mask[i, j]`` is the cell whose lower-left
    corner is ``(x0 + j * cell_mm, y0 + i * cell_mm)``."""
    i, j = np.nonzero(mask)
    return np.stack([x0 + (j + 0.5) * cell_mm, y0 + (i + 0.5) * cell_mm], axis=1)


def workspace_cell_centres(spec: dict) -> np.ndarray:
    """The occupied cells' centres of a workspace spec (:meth:`Workspace.spec`, as ``problem.json`` stores it)."""
    cell = float(spec["cell_mm"])
    mask = np.asarray(spec["mask"])
    if mask.ndim != 2 or not (cell > 0):
        raise ValueError(f"workspace: expected a 2-D mask and cell_mm > 0, got shape {mask.shape}, cell_mm {cell}")
    return cell_centres(float(spec["x0"]), float(spec["y0"]), cell, mask).astype(np.float64).reshape(-1, 2)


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

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` positions uniform over the valid cells."""
        centres = self.cell_centres()
        pick = centres[rng.integers(len(centres), size=n)]
        return pick + (rng.random((n, 2)) - 0.5) * self.cell_mm

    def spec(self) -> dict:
        return {"cell_mm": self.cell_mm, "x0": self.x0, "y0": self.y0, "mask": self.mask.astype(int).tolist()}


@dataclass(frozen=True)
class Problem:
    """Start state, goal disc, obstacles, workspace and the validity settings.

    A position is valid when it lies in the workspace and keeps ``clearance_mm`` from every obstacle; a
    transition is valid when every position along it is and the failure probability stays below
    ``failure_threshold`` (when a classifier is given to the planner).
    """

    start: np.ndarray  # full state (x, y, loads...)
    goal_center: np.ndarray  # (2,)
    goal_radius: float
    obstacles: list[Obstacle]
    workspace: Workspace
    clearance_mm: float = 0.5
    failure_threshold: float = 0.5
    success_radius: float | None = None
    load_range: tuple[np.ndarray, np.ndarray] | None = None  # per load dimension (low, high) for sampling
    name: str = "problem"
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "start", np.asarray(self.start, dtype=float))
        object.__setattr__(self, "goal_center", np.asarray(self.goal_center, dtype=float))
        if self.goal_radius <= 0:
            raise ProblemError(f"{self.name}: the goal radius must be positive, got {self.goal_radius}")
        clear = obstacle_clearance(self.obstacles, self.goal_center)
        if clear <= 0:
            raise ProblemError(f"{self.name}: the goal centre {self.goal_center.tolist()} lies inside an obstacle")
        if not self.workspace.contains(self.goal_center):
            raise ProblemError(f"{self.name}: the goal centre {self.goal_center.tolist()} lies outside the workspace "
                               "(the positions the collected data visited)")
        cells = self.workspace.cell_centres()
        for k, ob in enumerate(self.obstacles):  # an obstacle nowhere near the workspace is a mistyped one
            gap = float(obstacle_clearance([ob], cells).min()) if len(cells) else np.inf
            if gap > self.workspace.cell_mm:
                raise ProblemError(f"{self.name}.obstacles[{k}] lies outside the workspace (the nearest position "
                                   f"the collected data visited is {gap:.1f} mm from it)")
        if not self.valid_positions(self.start[None, :2])[0]:
            raise ProblemError(f"{self.name}: the start {self.start[:2].tolist()} is not a valid position "
                               "(inside an obstacle's clearance or outside the workspace)")

    def valid_positions(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        return self.workspace.contains(xy) & (obstacle_clearance(self.obstacles, xy) >= self.clearance_mm)

    def goal_distance(self, xy) -> np.ndarray:
        return np.linalg.norm(np.asarray(xy, dtype=float) - self.goal_center, axis=-1)

    def in_goal(self, xy, radius: float | None = None) -> np.ndarray:
        return self.goal_distance(xy) <= (self.goal_radius if radius is None else radius)

    def spec(self, goal: int = 0) -> dict:
        """The problem as plain json (what reports and the recording draw)."""
        return {"goal": goal, "start": self.start[:2].tolist(), "goal_center": self.goal_center.tolist(),
                "goal_radius": self.goal_radius, "success_radius": self.success_radius or self.goal_radius,
                "obstacles": [ob.spec() for ob in self.obstacles], "workspace": self.workspace.spec()}
