from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench_critic.data.episodes import STATE_NAMES
from bench_critic.data.store import Dataset
from bench_critic.experiments import get_kind
from bench_critic.planning.geometry import Circle, Polygon, horseshoe
from bench_critic.planning.problem import Problem, ProblemError, Workspace
from bench_critic.planning.reachability import connected_to, free_grid, goal_reachability
from bench_critic.scenario import load_scenario

from conftest import SCENARIOS


def grid(rows: list[str]) -> np.ndarray:
    """A boolean grid from strings, '.' free and '#' blocked; the first string is row 0."""
    return np.array([[c == "." for c in row] for row in rows])


def test_a_wall_with_a_gap_connects_and_a_closed_wall_does_not():
    gap = grid([".#...",
                ".#...",
                "...#.",
                ".#...",
                ".#..."])
    assert connected_to(gap, (0, 0)).sum() == gap.sum()
    closed = grid([".#...",
                   ".#...",
                   ".#...",
                   ".#...",
                   ".#..."])
    reached = connected_to(closed, (0, 0))
    assert reached[:, 0].all() and not reached[:, 2:].any() and reached.sum() == 5


def test_cells_touching_at_a_corner_are_neighbours():
    diagonal = grid([".#",
                     "#."])
    assert connected_to(diagonal, (0, 0)).tolist() == [[True, False], [False, True]]


def test_the_start_cell_counts_as_free_and_a_start_off_the_grid_reaches_nothing():
    boxed = grid(["...",
                  ".#.",
                  "..."])
    assert connected_to(boxed, (1, 1)).all()
    assert not connected_to(boxed, (5, 0)).any()
    with pytest.raises(ValueError, match="2-D grid"):
        connected_to(np.ones(3, dtype=bool), (0, 0))


def _box_problem(obstacles, clearance=0.5, goal=(8.0, 5.0), mask=None) -> Problem:
    ws = Workspace.box((0.0, 0.0), (10.0, 10.0), 1.0)
    if mask is not None:
        ws = Workspace(0.0, 0.0, 1.0, mask)
    return Problem(start=np.array([2.0, 5.0, 0.0, 0.0]), goal_center=np.array(goal), goal_radius=1.0,
                   obstacles=obstacles, workspace=ws, clearance_mm=clearance)


def test_a_goal_across_an_open_box_is_reachable():
    r = goal_reachability(_box_problem([]))
    assert r.reachable and r.connected_cells == r.free_cells == 40 * 40 and r.resolution_mm == 0.25
    assert r.goal_cells == pytest.approx(np.pi * 16, rel=0.15)  # the disc of radius 1 mm in 0.25 mm cells


def test_a_wall_across_the_workspace_cuts_the_goal_off_and_a_gap_in_it_does_not():
    wall = Polygon([(4.5, -1.0), (5.5, -1.0), (5.5, 11.0), (4.5, 11.0)])
    cut = goal_reachability(_box_problem([wall]))
    assert not cut.reachable and cut.goal_cells > 0 and 0 < cut.connected_cells < cut.free_cells
    # A 2 mm gap between the wall and the workspace's edge: 1.5 mm of it left once 0.5 mm of clearance is kept.
    lower = Polygon([(4.5, -1.0), (5.5, -1.0), (5.5, 8.0), (4.5, 8.0)])
    assert goal_reachability(_box_problem([lower])).reachable
    # A clearance over the gap's width closes it (the workspace's edge needs no clearance: it is no obstacle); the
    # answer errs towards open by up to half a sub-cell's diagonal (0.18 mm), never towards closed.
    assert goal_reachability(_box_problem([lower], clearance=1.95)).reachable
    assert not goal_reachability(_box_problem([lower], clearance=2.2)).reachable


def test_unvisited_cells_cut_the_goal_off_as_obstacles_do():
    mask = np.ones((10, 10), dtype=bool)
    mask[:, 5] = False  # a column of cells the data never visited
    assert not goal_reachability(_box_problem([], mask=mask)).reachable
    mask[9, 5] = True  # one visited cell bridges it
    assert goal_reachability(_box_problem([], mask=mask)).reachable


def test_a_goal_inside_a_closed_ring_is_cut_off_and_an_open_horseshoe_is_not():
    ring = horseshoe((7.0, 5.0), 1.5, 2.5, opening_deg=1e-3, direction_deg=0.0)  # closed up to a hair
    assert not goal_reachability(_box_problem([ring], clearance=0.3, goal=(7.0, 5.0))).reachable
    mouth = horseshoe((7.0, 5.0), 1.5, 2.5, opening_deg=120, direction_deg=180.0)  # open towards the start
    assert goal_reachability(_box_problem([mouth], clearance=0.3, goal=(7.0, 5.0))).reachable
    # Facing away from the start it is still reachable, around the outside.
    away = horseshoe((7.0, 5.0), 1.5, 2.5, opening_deg=120, direction_deg=0.0)
    assert goal_reachability(_box_problem([away], clearance=0.3, goal=(7.0, 5.0))).reachable
    # ... unless the data never went around it: no cell right of x = 8 mm visited, the mouth's side.
    mask = np.ones((10, 10), dtype=bool)
    mask[:, 8:] = False
    assert not goal_reachability(_box_problem([away], clearance=0.3, goal=(7.0, 5.0), mask=mask)).reachable


def test_every_valid_position_lies_in_a_free_sub_cell():
    mask = np.ones((10, 10), dtype=bool)
    mask[2:4, 6:9] = False
    p = _box_problem([Circle((5.0, 5.0), 2.0)], mask=mask)
    free, x0, y0, side = free_grid(p, 0.3)
    assert side == pytest.approx(0.25) and free.shape == (40, 40) and (x0, y0) == (0.0, 0.0)
    xy = np.random.default_rng(0).uniform(0.0, 10.0, size=(20000, 2))
    valid = p.valid_positions(xy)
    cells = np.floor(xy / side).astype(int)
    assert free[cells[valid, 1], cells[valid, 0]].all()
    # ... and the free sub-cells are those of visited cells whose centre is valid at the clearance less the slack
    i, j = np.nonzero(np.ones_like(free))
    centres = np.stack([x0 + (j + 0.5) * side, y0 + (i + 0.5) * side], axis=1)
    relaxed = Problem(start=p.start, goal_center=p.goal_center, goal_radius=1.0, obstacles=p.obstacles,
                      workspace=p.workspace, clearance_mm=p.clearance_mm - side * np.sqrt(0.5))
    np.testing.assert_array_equal(free[i, j], relaxed.valid_positions(centres))
    assert free_grid(p, 5.0)[3] == 1.0  # never coarser than the workspace's own cells
    with pytest.raises(ValueError, match="positive"):
        free_grid(p, 0.0)


def test_a_cut_off_goal_is_described_in_numbers():
    wall = Polygon([(4.5, -1.0), (5.5, -1.0), (5.5, 11.0), (4.5, 11.0)])
    text = goal_reachability(_box_problem([wall])).describe()
    assert "connected to the start" in text and "none of them connected" in text and "0.25 mm" in text


def _dataset(start, xy) -> Dataset:
    """A dataset of one episode that starts at ``start`` and visits the positions ``xy`` (only positions matter)."""
    xy = np.concatenate([np.asarray(start, dtype=float)[None], np.asarray(xy, dtype=float)])
    t = pd.DataFrame({"episode": 0, "step": np.arange(len(xy))})
    for k, name in enumerate(STATE_NAMES):
        t[name] = xy[:, k] if k < 2 else 1.0
    return Dataset(t)


def test_the_planning_check_names_a_goal_cut_off_in_the_workspace():
    sc = load_scenario(SCENARIOS / "horseshoe.yaml", "quick")
    check = get_kind("planning").check
    x, y = np.meshgrid(np.arange(-10.0, 30.0, 0.25), np.arange(-104.0, -74.0, 0.25))
    everywhere = np.stack([x.ravel(), y.ravel()], axis=1)
    everywhere = np.repeat(everywhere, 3, axis=0)
    check(sc, _dataset([0.0, -98.0], everywhere))  # the whole box visited: the goal is reachable
    # Nothing visited above y = -90 mm but inside the horseshoe: its mouth (opening upwards) is out of reach.
    below = everywhere[(everywhere[:, 1] < -90.0) | (np.linalg.norm(everywhere - [15.0, -92.0], axis=1) < 5.0)]
    with pytest.raises(ProblemError) as err:
        check(sc, _dataset([0.0, -98.0], below))
    message = str(err.value)
    assert "scenario 'horseshoe': planning.goals[0]" in message and "centre [15.0, -92.0]" in message
    assert "cut off from the start" in message and "planning.workspace: 2 mm cells visited at least 3 times" in message
