"""A planning problem: start state, goal region, obstacles and the valid workspace, with its validity test.

The workspace (``bench_critic/workspace.py``, with ``ProblemError``) is estimated from the collected data: an
occupancy grid of the object positions the hand visited, a cell valid where it was visited at least
``min_visits`` times. Planning outside it would trust the model where it never saw data.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from bench_critic.planning.geometry import Obstacle, obstacle_clearance
from bench_critic.workspace import ProblemError, Workspace, cell_centres


def workspace_cell_centres(spec: dict) -> np.ndarray:
    """The occupied cells' centres of a workspace spec (:meth:`Workspace.spec`, as ``problem.json`` stores it)."""
    cell = float(spec["cell_mm"])
    mask = np.asarray(spec["mask"])
    if mask.ndim != 2 or not (cell > 0):
        raise ValueError(f"workspace: expected a 2-D mask and cell_mm > 0, got shape {mask.shape}, cell_mm {cell}")
    return cell_centres(float(spec["x0"]), float(spec["y0"]), cell, mask).astype(np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class Problem:
    """Start state, goal disc, obstacles, workspace and the validity settings.

    A position is valid when it lies in the workspace and keeps ``clearance_mm`` from every obstacle; a
    transition is valid when every position along it is and the failure probability stays below
    ``failure_threshold`` (when a classifier is given to the planner). A problem posed from where a hand is
    (:meth:`from_state`, a replan) carries the actions executed before its start (``start_history``, what a history
    critic's first edges see) and need not start at a valid position.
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
    extras: dict = field(default_factory=dict)  # plain json facts written into spec(), e.g. a family's layout
    start_history: np.ndarray | None = None  # (n, 2) actions executed before the start, oldest first; None: none
    strict_start: bool = True  # the start must be a valid position (False: a replan from wherever the hand is)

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
        if self.strict_start and not self.valid_positions(self.start[None, :2])[0]:
            raise ProblemError(f"{self.name}: the start {self.start[:2].tolist()} is not a valid position "
                               "(inside an obstacle's clearance or outside the workspace)")

    def from_state(self, state, history=None) -> Problem:
        """The same problem posed from ``state`` (a replan from where the hand is) after the actions ``history``
        (n, 2). Its start need not be a valid position: a hand may have drifted into an obstacle's clearance or
        out of the workspace estimate, and the planner's edges still have to be valid from their first step."""
        return replace(self, start=np.asarray(state, dtype=float), strict_start=False,
                       start_history=None if history is None else np.asarray(history, dtype=float).reshape(-1, 2))

    def history(self, n: int) -> np.ndarray:
        """The last ``n`` actions before the start, oldest first (n, 2): zeros before the first one executed (and all
        zeros at the grasp, where none was)."""
        out = np.zeros((n, 2))
        if n and self.start_history is not None and len(self.start_history):
            past = self.start_history[-n:]
            out[n - len(past):] = past
        return out

    def valid_positions(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        return self.workspace.contains(xy) & (obstacle_clearance(self.obstacles, xy) >= self.clearance_mm)

    def goal_distance(self, xy) -> np.ndarray:
        d = np.asarray(xy, dtype=float) - self.goal_center  # np.linalg.norm's arithmetic, without its overhead
        return np.sqrt((d * d).sum(axis=-1))

    def in_goal(self, xy, radius: float | None = None) -> np.ndarray:
        return self.goal_distance(xy) <= (self.goal_radius if radius is None else radius)

    def spec(self, goal: int = 0) -> dict:
        """The problem as plain json (what reports and the recording draw), with its ``extras`` (a family's layout)."""
        return {"goal": goal, **self.extras, "start": self.start[:2].tolist(), "goal_center": self.goal_center.tolist(),
                "goal_radius": self.goal_radius, "success_radius": self.success_radius or self.goal_radius,
                "obstacles": [ob.spec() for ob in self.obstacles], "workspace": self.workspace.spec()}
