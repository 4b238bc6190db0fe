"""The recording's default blueprint: a tab per goal with a 2-D panel per variant, the 3-D hand, the series.

What each goal's tab shows by default is a :class:`GoalTab` (built from the tables by
:func:`bench_critic.tracking.recording.goal_tabs`): every variant's panel shows one plan (:attr:`GoalTab.shown`) and
its rollouts, framed on where the paths run; the variant's other plans and the planner's trees are in the panel but
hidden (``EntityBehavior(visible=False)`` overrides: one click on their eye icon in the blueprint panel shows them).
The 3-D view and the series show one plan (:attr:`GoalTab.focus`: the first hand's), the other plans with detail
hidden in the same views; the 3-D view's eye looks at that one hand. Legends are off in the series of a goal (a
line's name shows on hover, the legend document says what the colours are) and in a corner above the decreasing
best costs of the planner tab. See :mod:`bench_critic.tracking.recording` for the entity layout the views show.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from bench_critic.tracking.recording_layout import (
    goal_entity,
    hand_entity,
    hand_goal,
    plan_root,
    series_goal,
    series_root,
    tree_entity,
    variant_root,
)
from bench_critic.tracking.recording_style import _DRAW_ORDER, _POINT_RADIUS, HAND_SPACING_MM, TIMELINE

TRAIL_TIME_RANGE = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                        end=rrb.TimeRangeBoundary.cursor_relative())
"""The 2-D views' visible time range: everything on ``step`` up to the cursor, so the points so far are the trail."""

HIDDEN = rrb.EntityBehavior(visible=False)
"""The override that hides an entity (and what lies under it) in one view; the viewer lists it, greyed, to show."""

HAND_EYE_OFFSET_MM = (50.0, 30.0, 200.0)
"""Where the 3-D view's eye stands relative to the point it looks at (mm: right, up, towards the viewer): in front
of the hand, a little above and to the side, so the cylinders read as 3-D."""
HAND_LOOK_MM = (0.0, -68.0, 0.0)
"""The point of a hand the eye looks at (mm, in the hand's frame: between the fingers, above the object)."""


@dataclass(frozen=True)
class GoalTab:
    """What one goal's tab shows by default.

    Attributes:
        goal: The goal index.
        variants: Every variant, in panel order.
        seeds: Per variant, the plan seeds drawn in the plane (solved, with a path).
        shown: Per variant, the one plan seed its panel shows; the others of ``seeds`` are hidden.
        trees: The (variant, plan seed) of the plans drawn with their tree (hidden).
        featured: The plans with detail (variant, plan seed): their series are in the views.
        hands: The 3-D hands in grid order, (variant, plan seed, rollout).
        bounds: What the 2-D panels frame, (x_min, x_max, y_min, y_max) in mm, y up; None frames everything.
    """

    goal: int
    variants: list[str]
    seeds: dict[str, list[int]] = field(default_factory=dict)
    shown: dict[str, int] = field(default_factory=dict)
    trees: list[tuple[str, int]] = field(default_factory=list)
    featured: list[tuple[str, int]] = field(default_factory=list)
    hands: list[tuple[str, int, int]] = field(default_factory=list)
    bounds: tuple[float, float, float, float] | None = None

    @property
    def focus(self) -> tuple[str, int] | None:
        """The plan the 3-D view and the series show: the first hand's, else the first plan with detail."""
        if self.hands:
            return self.hands[0][:2]
        return self.featured[0] if self.featured else None


def _spatial_view(contents: Any, name: str, overrides: dict[str, Any] | None = None,
                  bounds: tuple[float, float, float, float] | None = None) -> rrb.Spatial2DView:
    """A 2-D view of ``/world`` that shows the ``step`` timeline up to the cursor (the trails), gives per-step
    points their radius and draw order, and frames ``bounds`` (y up: ``/world/g{goal}`` flips y, so the view's own
    y range is the negated one)."""
    visual = None if bounds is None else rrb.VisualBounds2D(x_range=bounds[:2], y_range=(-bounds[3], -bounds[2]))
    return rrb.Spatial2DView(origin="/world", contents=contents, name=name, time_ranges=TRAIL_TIME_RANGE,
                             defaults=[rr.Points2D.from_fields(radii=_POINT_RADIUS, draw_order=_DRAW_ORDER["point"])],
                             overrides=overrides or None, visual_bounds=visual)


_PROBLEM_PARTS = ("workspace", "obstacles", "goal", "success", "start")
_NO_LEGEND = rrb.PlotLegend(visible=False)


def hand_grid(n_hands: int) -> tuple[int, int]:
    """The 3-D hands of a goal stand in a grid of (columns, rows), as square as it gets."""
    cols = max(1, math.ceil(math.sqrt(n_hands)))
    return cols, max(1, math.ceil(n_hands / cols))


def hand_offset(i: int, n_hands: int) -> tuple[float, float]:
    """Where the ``i``-th of ``n_hands`` hands stands (mm): row by row, :data:`HAND_SPACING_MM` apart."""
    cols, _ = hand_grid(n_hands)
    return (i % cols) * HAND_SPACING_MM, -(i // cols) * HAND_SPACING_MM * 1.2


def hand_eye(i: int, n_hands: int) -> rrb.EyeControls3D:
    """A camera framed on the ``i``-th of ``n_hands`` hands (:data:`HAND_EYE_OFFSET_MM` from
    :data:`HAND_LOOK_MM`)."""
    x, y = hand_offset(i, n_hands)
    target = [x + HAND_LOOK_MM[0], y + HAND_LOOK_MM[1], HAND_LOOK_MM[2]]
    return rrb.EyeControls3D(position=[t + o for t, o in zip(target, HAND_EYE_OFFSET_MM, strict=True)],
                             look_target=target, eye_up=[0.0, 1.0, 0.0])


def _panel(tab: GoalTab, variant: str) -> rrb.Spatial2DView:
    """A variant's 2-D panel: the problem and the variant's plans, all but the shown one hidden, trees hidden."""
    shared = [f"{goal_entity(tab.goal)}/{part}" for part in _PROBLEM_PARTS]
    shown = tab.shown.get(variant)
    hidden = {plan_root(tab.goal, variant, s): HIDDEN for s in tab.seeds.get(variant, []) if s != shown}
    hidden |= {tree_entity(tab.goal, v, s): HIDDEN for v, s in tab.trees if v == variant}
    return _spatial_view([*shared, f"{variant_root(tab.goal, variant)}/**"], variant, hidden, tab.bounds)


def _series_view(tab: GoalTab, kind: str, name: str, origin: str | None = None,
                 contents: Any = "$origin/**") -> rrb.TimeSeriesView:
    """The series of ``kind`` of the plans with detail, all but the focus's hidden, without a legend."""
    hidden = {series_root(kind, tab.goal, v, s): HIDDEN for v, s in tab.featured if (v, s) != tab.focus}
    return rrb.TimeSeriesView(origin=origin or series_goal(kind, tab.goal), contents=contents, name=name,
                              overrides=hidden or None, plot_legend=_NO_LEGEND)


def _hand_view(tab: GoalTab) -> rrb.Spatial3DView:
    """The 3-D hands: the focus's first hand in front of the eye, the others hidden."""
    n = len(tab.hands)
    hidden = {hand_entity(tab.goal, v, s, k): HIDDEN for v, s, k in tab.hands[1:]}
    name = f"hand (3-D): {tab.hands[0][0]} s{tab.hands[0][1]} rollout {tab.hands[0][2]}" if n else "hand (3-D)"
    return rrb.Spatial3DView(origin=hand_goal(tab.goal), name=name, eye_controls=hand_eye(0, n) if n else None,
                             line_grid=rrb.LineGrid3D(visible=False), overrides=hidden or None)


def _goal_tab(tab: GoalTab) -> rrb.Container:
    panels: list[Any] = [_panel(tab, v) for v in tab.variants]
    if not panels:
        panels = [_spatial_view(f"{goal_entity(tab.goal)}/**", f"goal {tab.goal}")]
    panels.append(_hand_view(tab))  # the grid's last cell: as large as a variant's panel
    grid = rrb.Grid(*panels, grid_columns=min(4, len(panels)), name=f"goal {tab.goal}: one panel per variant")
    focus = f"{tab.focus[0]} s{tab.focus[1]}: " if tab.focus else ""
    errors = [f"{series_root('errors', tab.goal, v, s)}/**" for v, s in tab.featured] or ["/errors/__none__"]
    bottom = rrb.Horizontal(
        _series_view(tab, "loads", f"{focus}tendon loads (N): planned and measured"),
        _series_view(tab, "actions", f"{focus}plan actions (u_left, u_right)"),
        _series_view(tab, "errors", f"{focus}error (mm): critic's prediction vs actual", "/errors", errors),
        rrb.TextDocumentView(origin="/legend", name="legend"),
        column_shares=[3, 3, 3, 2],
    )
    return rrb.Vertical(grid, bottom, row_shares=[5, 2], name=f"goal {tab.goal}")


def default_blueprint(tabs: Sequence[GoalTab]) -> rrb.Blueprint:
    """The layout the viewer opens on: per goal (``tabs``) a tab with a 2-D view per variant and the 3-D hand in one
    grid, the loads, actions and errors of the plans with detail and the legend below; a last tab with the
    planner's best cost. The selection panel starts collapsed (more room for the views), the blueprint panel open
    (it lists the hidden plans)."""
    views: list[Any] = [_goal_tab(tab) for tab in tabs]
    if not views:
        views = [_spatial_view("/world/**", name="world")]
    planner = [series_root("planner", t.goal, v, s) for t in tabs for v, s in t.featured]
    views.append(rrb.Vertical(
        rrb.TimeSeriesView(origin="/planner", contents=planner or ["/planner/**"],
                           name="best cost at each improvement (select the `iteration` timeline)",
                           plot_legend=rrb.PlotLegend(corner="RightTop")),
        rrb.TextDocumentView(origin="/legend", name="legend"), row_shares=[3, 1], name="planner"))
    return rrb.Blueprint(rrb.Tabs(*views, name="bench-critic"),
                         rrb.TimePanel(timeline=TIMELINE, play_state="paused", state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.BlueprintPanel(state="expanded"),
                         collapse_panels=False)
