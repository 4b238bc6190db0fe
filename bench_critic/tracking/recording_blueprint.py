"""The recording's default blueprint: a tab per goal with a 2-D panel per variant, the 3-D hands, the series.

See :mod:`bench_critic.tracking.recording` for the entity layout the views show.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from bench_critic.tracking.recording_layout import goal_entity, hand_goal, series_goal, series_root, variant_root
from bench_critic.tracking.recording_style import _DRAW_ORDER, _POINT_RADIUS, HAND_SPACING_MM, TIMELINE

TRAIL_TIME_RANGE = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                        end=rrb.TimeRangeBoundary.cursor_relative())
"""The 2-D views' visible time range: everything on ``step`` up to the cursor, so the points so far are the trail."""


def _spatial_view(contents: Any, name: str) -> rrb.Spatial2DView:
    """A 2-D view of ``/world`` that shows the ``step`` timeline up to the cursor (the trails) and gives per-step
    points their radius and draw order."""
    return rrb.Spatial2DView(origin="/world", contents=contents, name=name, time_ranges=TRAIL_TIME_RANGE,
                             defaults=[rr.Points2D.from_fields(radii=_POINT_RADIUS, draw_order=_DRAW_ORDER["point"])])


_PROBLEM_PARTS = ("workspace", "obstacles", "goal", "success", "start")


def hand_grid(n_hands: int) -> tuple[int, int]:
    """The 3-D hands of a goal stand in a grid of (columns, rows), as square as it gets."""
    cols = max(1, math.ceil(math.sqrt(n_hands)))
    return cols, max(1, math.ceil(n_hands / cols))


def hand_offset(i: int, n_hands: int) -> tuple[float, float]:
    """Where the ``i``-th of ``n_hands`` hands stands (mm): row by row, :data:`HAND_SPACING_MM` apart."""
    cols, _ = hand_grid(n_hands)
    return (i % cols) * HAND_SPACING_MM, -(i // cols) * HAND_SPACING_MM * 1.2


def _hand_eye(n_hands: int) -> rrb.EyeControls3D:
    """A camera in front of the grid of hands, a little above and to the side, so the cylinders read as 3-D."""
    cols, rows = hand_grid(n_hands)
    cx, cy = (cols - 1) * HAND_SPACING_MM / 2.0, -80.0 - (rows - 1) * HAND_SPACING_MM * 0.6
    return rrb.EyeControls3D(position=[cx + 60.0, cy + 40.0, 150.0 + 300.0 * max(cols, rows)],
                             look_target=[cx, cy, 0.0], eye_up=[0.0, 1.0, 0.0])


def _goal_tab(goal: int, variants: Sequence[str], featured: Sequence[tuple[str, int]], n_hands: int) -> rrb.Container:
    root = goal_entity(goal)
    shared = [f"{root}/{part}" for part in _PROBLEM_PARTS]
    panels = [_spatial_view([*shared, f"{variant_root(goal, v)}/**"], name=v) for v in variants]
    if not panels:
        panels = [_spatial_view(f"{root}/**", name=f"goal {goal}")]
    grid = rrb.Grid(*panels, grid_columns=min(4, len(panels)), name=f"goal {goal}: one panel per variant")
    errors = [f"{series_root('errors', goal, v, s)}/**" for v, s in featured] or ["/errors/__none__"]
    bottom = rrb.Horizontal(
        rrb.Spatial3DView(origin=hand_goal(goal), name="hand (3-D): rollouts with detail",
                          eye_controls=_hand_eye(n_hands), line_grid=rrb.LineGrid3D(visible=False)),
        rrb.Vertical(rrb.TimeSeriesView(origin=series_goal("loads", goal),
                                        name="tendon loads (N): planned and measured"),
                     rrb.TimeSeriesView(origin=series_goal("actions", goal), name="plan actions (u_left, u_right)")),
        rrb.TimeSeriesView(origin="/errors", contents=errors, name="error (mm): critic's prediction vs actual"),
        rrb.TextDocumentView(origin="/legend", name="legend"),
        column_shares=[3, 3, 3, 2],
    )
    return rrb.Vertical(grid, bottom, row_shares=[3, 2], name=f"goal {goal}")


def default_blueprint(goals: Sequence[int], variants: Sequence[str] = (),
                      featured: dict[int, list[tuple[str, int]]] | None = None,
                      hands: dict[int, int] | None = None) -> rrb.Blueprint:
    """The layout the viewer opens on: per goal a tab with a 2-D view per variant, the 3-D hand, the loads,
    actions and errors of the plans with detail (``featured[goal]``: (variant, plan seed) pairs; ``hands[goal]``:
    how many hands stand in its 3-D view) and the legend; a last tab with the planner's best cost."""
    featured, hands = featured or {}, hands or {}
    tabs = [_goal_tab(int(g), variants, featured.get(int(g), []), hands.get(int(g), 0)) for g in goals]
    if not tabs:
        tabs = [_spatial_view("/world/**", name="world")]
    planner = [f"{series_root('planner', g, v, s)}" for g in goals for v, s in featured.get(int(g), [])]
    tabs.append(rrb.Vertical(
        rrb.TimeSeriesView(origin="/planner", contents=planner or ["/planner/**"],
                           name="best cost at each improvement (select the `iteration` timeline)"),
        rrb.TextDocumentView(origin="/legend", name="legend"), row_shares=[3, 1], name="planner"))
    return rrb.Blueprint(rrb.Tabs(*tabs, name="bench-critic"), rrb.TimePanel(timeline=TIMELINE, play_state="paused"),
                         collapse_panels=False)
