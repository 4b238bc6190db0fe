"""Whether a problem's goal disc can be reached from its start through the valid workspace: a flood fill.

The planner only keeps positions that lie in the workspace estimate (the cells the data visited) and keep the
clearance from every obstacle (:meth:`Problem.valid_positions`). Where those valid positions split into pieces and
the goal disc lies in none of the start's, no plan exists, however long the planner runs. That is checked here,
before planning, on a grid: each workspace cell is split into ``k x k`` sub-cells (``resolution_mm`` or finer), and
the free sub-cells connected to the start's are flood-filled (8-connected). A sub-cell is free when it may hold a
valid position: it lies in a visited cell and its centre comes within half its diagonal of the clearance (the
distance to an obstacle changes by at most that much across the sub-cell). Every valid position lies in a free
sub-cell and a path of valid positions runs through neighbouring ones, so "cut off" is a proof that no such path
exists (up to the planner's discrete steps); "reachable" may be optimistic by a sub-cell.

What it does not check: the dynamics. A connected workspace says a path of valid positions exists, not that the
hand can follow it (the failure classifier, the loads, the model's reach).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from bench_critic.planning.problem import Problem, ProblemError
from bench_critic.planning.tree_batch import ClearanceScreen

# 8-connectivity: sub-cells that share an edge or a corner are neighbours.
_EIGHT = np.ones((3, 3), dtype=bool)


def connected_to(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """The cells of the boolean grid ``free`` connected to cell ``start`` (row, column) through free cells.

    ``start`` itself counts as free (a valid start may sit in a cell whose centre is not). Neighbours are the 8
    cells around a cell. Returns a boolean grid of ``free``'s shape; all False where ``start`` is off the grid.
    """
    free = np.asarray(free, dtype=bool)
    if free.ndim != 2:
        raise ValueError(f"expected a 2-D grid, got shape {free.shape}")
    i, j = start
    if not (0 <= i < free.shape[0] and 0 <= j < free.shape[1]):
        return np.zeros_like(free)
    free = free.copy()
    free[i, j] = True
    labels, _ = ndimage.label(free, structure=_EIGHT)
    return labels == labels[i, j]


@dataclass(frozen=True)
class Reachability:
    """The answer for one problem: whether its goal disc is connected to its start, and the grid's counts."""

    reachable: bool
    resolution_mm: float  # the sub-cell's side
    free_cells: int  # free sub-cells in the whole grid
    connected_cells: int  # free sub-cells connected to the start's
    goal_cells: int  # free sub-cells in the goal disc (connected to the start or not)

    def describe(self) -> str:
        return (f"{self.connected_cells} of the {self.free_cells} free {self.resolution_mm:g} mm sub-cells are "
                f"connected to the start; the goal disc holds {self.goal_cells} free ones, "
                f"{'at least one' if self.reachable else 'none'} of them connected")


def free_grid(problem: Problem, resolution_mm: float) -> tuple[np.ndarray, float, float, float]:
    """The sub-cells that may hold a valid position of the problem: (free (ny, nx) bool, x0, y0, side in mm).

    Each workspace cell splits into ``k x k`` sub-cells, ``k`` the smallest integer with a side of at most
    ``resolution_mm``, so every sub-cell lies in one workspace cell. A sub-cell of a visited cell is free when its
    centre keeps the clearance less half the sub-cell's diagonal from every obstacle.
    """
    if not resolution_mm > 0:
        raise ValueError(f"resolution_mm must be positive, got {resolution_mm}")
    ws = problem.workspace
    k = max(1, int(np.ceil(ws.cell_mm / resolution_mm - 1e-9)))
    side = ws.cell_mm / k
    ny, nx = ws.mask.shape[0] * k, ws.mask.shape[1] * k
    centres = np.stack(np.meshgrid(ws.x0 + (np.arange(nx) + 0.5) * side, ws.y0 + (np.arange(ny) + 0.5) * side),
                       axis=-1)  # (ny, nx, 2): [i, j] is the sub-cell at column j, row i
    free = np.zeros((ny, nx), dtype=bool)
    inside = np.repeat(np.repeat(ws.mask, k, axis=0), k, axis=1)  # only the workspace's cells need the distances
    slack = side * np.sqrt(0.5)
    # The planner's screened clearance test: the exact distance only near an obstacle.
    free[inside] = ClearanceScreen(problem.obstacles).at_least(centres[inside], problem.clearance_mm - slack)
    return free, ws.x0, ws.y0, side


def goal_reachability(problem: Problem, resolution_mm: float = 0.25) -> Reachability:
    """Whether ``problem``'s goal disc is connected to its start through valid positions (see the module)."""
    free, x0, y0, side = free_grid(problem, resolution_mm)

    def cell_of(xy) -> tuple[int, int]:
        return int(np.floor((xy[1] - y0) / side)), int(np.floor((xy[0] - x0) / side))

    reached = connected_to(free, cell_of(problem.start[:2]))
    ny, nx = free.shape
    centres = np.stack(np.meshgrid(x0 + (np.arange(nx) + 0.5) * side, y0 + (np.arange(ny) + 0.5) * side), axis=-1)
    goal = problem.in_goal(centres)
    gi, gj = cell_of(problem.goal_center)
    if 0 <= gi < ny and 0 <= gj < nx:
        goal[gi, gj] = True
    return Reachability(reachable=bool((reached & goal).any()),
                        resolution_mm=float(side), free_cells=int(free.sum()),
                        connected_cells=int((reached & free).sum()), goal_cells=int((goal & free).sum()))


def require_reachable(problem: Problem, resolution_mm: float = 0.25) -> Reachability:
    """:func:`goal_reachability`, raising :class:`ProblemError` (naming the problem and its goal) when cut off."""
    r = goal_reachability(problem, resolution_mm)
    if not r.reachable:
        raise ProblemError(f"{problem.name}: the goal (centre {problem.goal_center.tolist()}, radius "
                           f"{problem.goal_radius:g} mm) is cut off from the start "
                           f"{np.round(problem.start[:2], 2).tolist()} in the estimated workspace: no path of "
                           f"positions the data visited keeps {problem.clearance_mm:g} mm from the obstacles ("
                           f"{r.describe()}), so no plan can reach it")
    return r
