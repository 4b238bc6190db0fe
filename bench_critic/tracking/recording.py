"""A run's Rerun recording (``recording.rrd``): written from the stored tables, read back for tests and summaries.

This module and its sibling :mod:`bench_critic.tracking.recording_layout` (entity paths, shapes, the hand's
kinematics) are the only ones in the project that import :mod:`rerun` (rerun-sdk 0.41.0; an ``.rrd`` is only
readable by the release that wrote it). Everything is logged to a dedicated :class:`rerun.RecordingStream` (never the
global one) whose only sink is a file, so parallel writers and tests never share state and no viewer is spawned.

Entity layout (positions in millimetres in the plane of the fingers, x right, y up, exactly as in the tables)::

    /world/g{goal}                                    static Transform3D scale (1, -1, 1): Rerun's 2-D views draw
                                                      +y downwards, this makes the picture y-up; values stay in mm
    /world/g{goal}/workspace                          static Points2D: centres of the occupied workspace cells
    /world/g{goal}/obstacles                          static LineStrips2D: closed loops, polygons and circles (grey)
    /world/g{goal}/goal, .../success, .../start       static: goal circle and centre, success radius, start
    /world/g{goal}/{variant}/seed{s}/plan             static LineStrips2D: the planned path, every step (black);
                                                      on the ``step`` timeline Points2D: the planned position
    /world/g{goal}/{variant}/seed{s}/rollout{k}       on ``step`` Points2D: rollout k's position, coloured by
                                                      its outcome
    /world/g{goal}/{variant}/seed{s}/lines            static LineStrips2D: the plan's rollouts' whole lines (line
                                                      i rollout i; thinned, faded, labelled "{plan_id} rollout
                                                      {k}: {outcome}"); one entity for all, as each entity's chunk
                                                      costs ~5 kB of schema
    /world/g{goal}/{variant}/seed{s}/ends             on ``step``: a larger Points2D at each rollout's last step,
                                                      coloured and labelled by its outcome (what ended it)
    /world/g{goal}/{variant}/seed{s}/tree             static LineStrips2D (plans with detail): each node of the
                                                      planner's tree joined to its parent by a straight segment,
                                                      coloured by its cost-to-come (viridis, low = dark)
    /hand                                             static ViewCoordinates RIGHT_HAND_Y_UP
    /hand/g{goal}/{variant}/seed{s}/rollout{k}        a rollout with a recorded pose, in a grid (static
                                                      Transform3D, :func:`hand_offset`): .../palm (a static
                                                      box or, on a padded hand, the pad: Cylinders3D on
                                                      ``step``), .../fingers
                                                      (Capsules3D: four links, posed on ``step``), .../object
                                                      (Cylinders3D on ``step``; .../object/mark: a radius showing
                                                      its rotation), .../label (static Points3D with the name)
    (the series below are logged for the plans with detail only)
    /errors/g{goal}/{variant}/seed{s}/predicted       Scalars on ``step``: the yardstick critic's predicted error
                                                      of the plan's segment each step belongs to
    /errors/g{goal}/{variant}/seed{s}/actual          Scalars on ``step``: the model's actual error over that
                                                      segment from the rollout's own state, mean over the rollouts
                                                      that ran it in full (``actual_mm`` in the paths table)
    /loads/g{goal}/{variant}/seed{s}/planned          Scalars on ``step`` (two series: left, right): the loads the
                                                      model predicted along the plan (plans with detail)
    /loads/g{goal}/{variant}/seed{s}/rollout{k}       Scalars on ``step``: the measured loads (rollouts with a pose)
    /actions/g{goal}/{variant}/seed{s}                Scalars on ``step``: the plan's actions u_left, u_right
                                                      (plans with detail)
    /planner/g{goal}/{variant}/seed{s}                Scalars on the ``iteration`` timeline: the best cost at each
                                                      improvement
    /legend                                           static TextDocument (markdown): what the colours mean

Outcome colours: success blue, collision red, drop / overload / limit orange, missed_goal purple (any other outcome
dark grey). Only solved plans with a planned path get entities; unsolved plans log nothing. Variants get fixed
colours (:data:`VARIANT_COLORS`, in plan-table order) in the time series.

*Plans with detail* are those the tables hold a tree or hand poses for (the scenario's ``planning.detail_plans``
first plan seeds of each goal and variant, their first ``planning.detail_rollouts`` rollouts with poses); a run
stored before those tables existed features its lowest solved plan seed per goal and variant instead (its series,
without a hand or a tree).

Nothing logs a trail: the 2-D views show every point logged on the ``step`` timeline from its start up to the time
cursor (their visible time range), so the points up to the cursor are the trail and the latest is where the object
is. What is logged per step in the plane is thinned (:func:`~bench_critic.tracking.recording_layout.thinned`):
a path of n steps is logged at every k-th step, ``k = ceil(n / STEP_MAX_POINTS)``, and at its last step. The hand,
the series and the planned path's line are not thinned.

Default blueprint (sent with ``make_active`` and ``make_default``): one tab per goal, each holding a grid of 2-D
views, one per variant (contents: the goal's workspace, obstacles, goal, start and ``/world/g{goal}/{variant}/**``,
all with the visible time range ``step`` from ``infinite`` to ``cursor_relative(0)``, :data:`TRAIL_TIME_RANGE`), and
below them the 3-D hand, the loads, the actions, the predicted against the actual error of the plans with detail,
and the legend; a last tab holds the planner's best cost over iterations (switch the time panel to ``iteration``).
The time panel is set to the ``step`` timeline.

The file is written atomically (:func:`bench_critic.tracking.atomic.atomic_write`): logged into a temporary file
beside ``path``, the stream is disconnected (which writes the RRD footer and closes the file), then fsynced and
renamed, so a killed or failing run never leaves a ``recording.rrd`` that passes for complete.
:func:`recording_summary` reads the file back with the SDK's reader (:class:`rerun.chunk.RrdReader`), which needs the
footer that only a completed write leaves.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader
from rerun.error_utils import catch_and_log_exceptions

from bench_critic.tracking.atomic import atomic_write
from bench_critic.tracking.recording_layout import (
    STRIP_MAX_POINTS,
    circle_loop,
    ends_entity,
    finger_capsules,
    goal_entity,
    hand_entity,
    lines_entity,
    obstacle_loops,
    occupied_cell_centres,
    plan_entity,
    rollout_entity,
    series_root,
    thinned,
    tree_entity,
    variant_root,
    xy_pairs,
)
from bench_critic.tracking.schemas import HAND_POSES, PATHS, PLANS, TREE

TIMELINE = "step"
"""The sequence timeline that plans, rollouts, the hand and the series along a plan are logged on."""

ITERATION_TIMELINE = "iteration"
"""The sequence timeline of the planner's best cost (node expansions)."""

COMMIT_LIMIT_BYTES = 20 * 2**20
"""A planning result commits its recording when it is at most this big (bytes)."""

TRAIL_TIME_RANGE = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                        end=rrb.TimeRangeBoundary.cursor_relative())
"""The 2-D views' visible time range: everything on ``step`` up to the cursor, so the points so far are the trail."""

Color = tuple[int, int, int] | tuple[int, int, int, int]

WORKSPACE_COLOR: Color = (255, 240, 170)
OBSTACLE_COLOR: Color = (128, 128, 128)
GOAL_COLOR: Color = (230, 0, 230)
SUCCESS_COLOR: Color = (240, 150, 240)
START_COLOR: Color = (0, 160, 0)
PLAN_COLOR: Color = (0, 0, 0)
UNKNOWN_OUTCOME_COLOR: Color = (90, 90, 90)
OUTCOME_COLORS: dict[str, Color] = {
    "success": (30, 100, 255),
    "collision": (220, 30, 30),
    "drop": (255, 140, 0),
    "overload": (255, 140, 0),
    "limit": (255, 140, 0),
    "missed_goal": (140, 50, 200),
}
VARIANT_COLORS: tuple[Color, ...] = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                                     (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
"""Colours of the variants' series (matplotlib's tab10), in the order the plans table lists the variants."""
FINGER_COLOR: Color = (110, 130, 160)
PALM_COLOR: Color = (170, 170, 170)
OBJECT_COLOR: Color = (230, 160, 60)
FULL_ROLLOUT_ALPHA = 90
"""Opacity (0-255) of a rollout's static full line, so the points on the ``step`` timeline stand out."""
TREE_ALPHA = 110
"""Opacity of the planner's tree, drawn under the paths."""
HAND_SPACING_MM = 200.0
"""The 3-D hands of a goal stand in a grid, this far apart along x (and 1.2 times as far along y)."""

# Line radii and point radii in mm; draw order: higher is drawn on top.
_LINE_RADIUS = 0.3
_POINT_RADIUS = 0.6
_END_RADIUS = 1.5
_DRAW_ORDER = {"workspace": 0.0, "obstacles": 5.0, "tree": 7.0, "goal": 10.0, "full": 15.0, "plan": 20.0,
               "point": 30.0, "end": 35.0}

_LINES_RE = re.compile(r"^/world/.*/lines$")
_PLAN_RE = re.compile(r"/plan$")
_FINGERS_RE = re.compile(r"^/hand/.*/fingers$")
_ENDS_RE = re.compile(r"/ends$")
_PATH_POINTS_RE = re.compile(r"^/world/.*/(plan|rollout\d+)$")

LEGEND = """\
# bench-critic recording

Positions in mm in the plane of the fingers (x right, y up); scrub the `step` timeline.

* one 2-D panel per variant: **black** line, the planned path (dots: the planned positions up to `step`);
  rollouts (dots: the object's positions up to `step`; faded line: the whole rollout) coloured by outcome:
  **blue** success, **red** collision, **orange** drop / overload / limit, **purple** missed goal; the large
  dot at a rollout's last step says what ended it (hover for its name); the faint coloured web is the planner's
  tree of the plans with detail (its cost-to-come, dark = low)
* **grey**: obstacles; **pale yellow**: occupied workspace cells; **magenta**: goal and success circles;
  **green**: start
* `hand`: the hand itself (fingers, palm or pad, the object with a radius marking its rotation) of the rollouts
  with a recorded pose, posed at each step from the joint angles and object pose measured during the rollout
* `loads`: tendon loads (N), planned by the model (`planned`) and measured (`rollout k`); `actions`: the plan's
  normalized actuator velocities; `errors`: the critic's predicted error of each step's segment against the
  model's actual error over it from where the rollouts really were (mean over rollouts), mm
* `planner` tab: the best cost at each improvement, on the `iteration` timeline (select it in the time panel)
"""


class RecordingError(RuntimeError):
    """A recording could not be read back (missing, truncated, or not an RRD file)."""


# ---------------------------------------------------------------------------------------------------------------------
# Colours


def outcome_color(outcome: str) -> Color:
    """The colour a rollout with ``outcome`` is drawn in."""
    return OUTCOME_COLORS.get(outcome, UNKNOWN_OUTCOME_COLOR)


def variant_color(index: int) -> Color:
    """The colour of the ``index``-th variant's series."""
    return VARIANT_COLORS[index % len(VARIANT_COLORS)]


def _faded(color: Color, alpha: int) -> tuple[int, int, int, int]:
    return (color[0], color[1], color[2], alpha)


def _shade(color: Color, factor: float) -> tuple[int, int, int]:
    """``color`` darkened (factor < 1) or lightened (factor > 1)."""
    if factor <= 1.0:
        return tuple(int(round(c * factor)) for c in color[:3])  # type: ignore[return-value]
    return tuple(int(round(c + (255 - c) * (factor - 1.0))) for c in color[:3])  # type: ignore[return-value]


def _viridis(values: np.ndarray) -> np.ndarray:
    """RGB (n, 3) uint8 of ``values`` ranked within themselves (so one long branch does not wash the rest out)."""
    from matplotlib import colormaps

    if len(values) == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    finite = np.where(np.isfinite(values), values, np.nanmax(values, initial=0.0))
    ranks = pd.Series(finite).rank(pct=True).to_numpy()
    return (colormaps["viridis"](ranks)[:, :3] * 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------------------------------
# Blueprint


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
        rrb.Spatial3DView(origin=f"/hand/g{goal}", name="hand (3-D): rollouts with detail",
                          eye_controls=_hand_eye(n_hands), line_grid=rrb.LineGrid3D(visible=False)),
        rrb.Vertical(rrb.TimeSeriesView(origin=f"/loads/g{goal}", name="tendon loads (N): planned and measured"),
                     rrb.TimeSeriesView(origin=f"/actions/g{goal}", name="plan actions (u_left, u_right)")),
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


# ---------------------------------------------------------------------------------------------------------------------
# Writing: the plane


def _log_problem(rec: rr.RecordingStream, problem: dict[str, Any]) -> None:
    goal = int(problem["goal"])
    root = goal_entity(goal)
    rec.log(root, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True, strict=True)
    centres, cell = occupied_cell_centres(problem["workspace"])
    rec.log(f"{root}/workspace", rr.Points2D(centres, radii=cell / 2.0, colors=WORKSPACE_COLOR,
                                             draw_order=_DRAW_ORDER["workspace"]), static=True, strict=True)
    loops = obstacle_loops(problem.get("obstacles", []))
    rec.log(f"{root}/obstacles", rr.LineStrips2D(loops, radii=_LINE_RADIUS, colors=OBSTACLE_COLOR,
                                                 draw_order=_DRAW_ORDER["obstacles"]), static=True, strict=True)
    center = problem["goal_center"]
    rec.log(f"{root}/goal",
            rr.LineStrips2D([circle_loop(center, float(problem["goal_radius"]))], radii=_LINE_RADIUS,
                            colors=GOAL_COLOR, labels="goal", show_labels=False, draw_order=_DRAW_ORDER["goal"]),
            rr.Points2D(xy_pairs([center], "goal_center"), radii=_POINT_RADIUS, colors=GOAL_COLOR,
                        draw_order=_DRAW_ORDER["goal"]),
            static=True, strict=True)
    rec.log(f"{root}/success",
            rr.LineStrips2D([circle_loop(center, float(problem["success_radius"]))], radii=_LINE_RADIUS / 2,
                            colors=SUCCESS_COLOR, labels="success radius", show_labels=False,
                            draw_order=_DRAW_ORDER["goal"]),
            static=True, strict=True)
    rec.log(f"{root}/start", rr.Points2D(xy_pairs([problem["start"]], "start"), radii=_POINT_RADIUS * 1.5,
                                         colors=START_COLOR, labels="start", draw_order=_DRAW_ORDER["point"]),
            static=True, strict=True)


def _positions(rows: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Steps and [x, y] positions of one path, sorted by step; rows with a non-finite position are left out."""
    rows = rows.sort_values("step", kind="stable")
    xy = rows[["x_mm", "y_mm"]].to_numpy(dtype=np.float64)
    keep = np.isfinite(xy).all(axis=1)
    return rows["step"].to_numpy(dtype=np.int64)[keep], xy[keep]


def _series(rec: rr.RecordingStream, entity: str, steps: np.ndarray, values: np.ndarray, names: Sequence[str],
            colors: Sequence[Color], timeline: str = TIMELINE) -> None:
    """Time series at ``entity``: ``values`` (n, m) at ``steps``, m named lines; steps where any is NaN are left out."""
    values = np.asarray(values, dtype=np.float64).reshape(len(steps), -1)
    ok = np.isfinite(values).all(axis=1)
    if not ok.any():
        return
    rec.log(entity, rr.SeriesLines(names=list(names), colors=[c[:3] for c in colors]), static=True, strict=True)
    m = values.shape[1]
    rec.send_columns(entity, indexes=[rr.TimeColumn(timeline, sequence=np.asarray(steps, np.int64)[ok])],
                     columns=rr.Scalars.columns(scalars=values[ok].reshape(-1)).partition(np.full(int(ok.sum()), m)),
                     strict=True)


def _column(rows: pd.DataFrame, name: str) -> np.ndarray:
    """A float column of ``rows``, NaN where the table predates it."""
    return rows[name].to_numpy(dtype=np.float64) if name in rows else np.full(len(rows), np.nan)


def _log_plan(rec: rr.RecordingStream, plan: Any, rows: pd.DataFrame, rollouts: pd.DataFrame, color: Color,
              detail: bool) -> None:
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    steps, xy = _positions(rows)
    if len(steps) == 0:
        return
    entity = plan_entity(goal, variant, seed)
    rec.log(entity,
            rr.LineStrips2D([xy], radii=_LINE_RADIUS, colors=PLAN_COLOR, labels=str(plan.plan_id), show_labels=False,
                            draw_order=_DRAW_ORDER["plan"]),
            static=True, strict=True)
    keep = thinned(len(steps))
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, sequence=steps[keep])],
                     columns=rr.Points2D.columns(positions=xy[keep], colors=np.tile(PLAN_COLOR, (len(keep), 1))),
                     strict=True)

    if not detail:  # the series of the plans with detail only: each entity costs a chunk (~5 kB) or two
        return
    rows = rows.sort_values("step", kind="stable")
    at = rows["step"].to_numpy(np.int64)
    name = f"{variant} s{seed}"
    errors = series_root("errors", goal, variant, seed)
    _series(rec, f"{errors}/predicted", at, _column(rows, "critic"), [f"{name} predicted"], [color])
    if len(rollouts) and "actual_mm" in rollouts:
        actual = rollouts.groupby("step")["actual_mm"].mean()
        _series(rec, f"{errors}/actual", actual.index.to_numpy(np.int64), actual.to_numpy(np.float64),
                [f"{name} actual (mean over rollouts)"], [_shade(color, 0.55)])
    loads = np.stack([_column(rows, "load_left_n"), _column(rows, "load_right_n")], axis=1)
    _series(rec, f"{series_root('loads', goal, variant, seed)}/planned", at, loads,
            [f"{name} planned left", f"{name} planned right"], [color, _shade(color, 1.5)])
    actions = np.stack([_column(rows, "u_left"), _column(rows, "u_right")], axis=1)
    _series(rec, series_root("actions", goal, variant, seed), at, actions, [f"{name} u_left", f"{name} u_right"],
            [color, _shade(color, 1.5)])
    trace = json.loads(plan.best_cost_trace) if isinstance(plan.best_cost_trace, str) else []
    if trace:
        its = np.array([row[0] for row in trace], dtype=np.int64)
        _series(rec, series_root("planner", goal, variant, seed), its, np.array([row[2] for row in trace]),
                [f"{name} best cost"], [color], timeline=ITERATION_TIMELINE)


def _log_rollouts(rec: rr.RecordingStream, plan: Any, rows: pd.DataFrame) -> None:
    """Each of a plan's rollouts on its own entity (its positions on ``step``), their whole lines together on the
    plan's ``lines`` entity (static, line ``i`` the ``i``-th rollout, labelled) and the markers of where each ended on
    its ``ends`` entity. (A line per rollout entity would double the chunks, and each chunk carries its own schema:
    ~5 kB, the bulk of a default-profile file.)"""
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    ends: list[tuple[int, np.ndarray, str, int]] = []
    lines, line_colors, labels = [], [], []
    for k, r_rows in rows.groupby("rollout", sort=True):
        outcomes = sorted({str(o) for o in r_rows["outcome"].fillna("")})
        if len(outcomes) != 1:
            raise ValueError(f"plan {plan.plan_id!r} rollout {k}: rows disagree on the outcome ({outcomes})")
        outcome = outcomes[0]
        steps, xy = _positions(r_rows)
        if not len(steps):
            continue
        color = outcome_color(outcome)[:3]
        lines.append(xy[thinned(len(xy), STRIP_MAX_POINTS)])
        line_colors.append(_faded(color, FULL_ROLLOUT_ALPHA))
        labels.append(f"{plan.plan_id} rollout {k}: {outcome}")
        keep = thinned(len(steps))
        rec.send_columns(rollout_entity(goal, variant, seed, int(k)), indexes=[rr.TimeColumn(TIMELINE,
                                                                                             sequence=steps[keep])],
                         columns=rr.Points2D.columns(positions=xy[keep], colors=np.tile(color, (len(keep), 1))),
                         strict=True)
        ends.append((int(steps[-1]), xy[-1], outcome, int(k)))
    if not ends:
        return
    rec.log(lines_entity(goal, variant, seed),
            rr.LineStrips2D(lines, radii=_LINE_RADIUS / 2, colors=line_colors, labels=labels, show_labels=False,
                            draw_order=_DRAW_ORDER["full"]), static=True, strict=True)
    ends.sort(key=lambda e: (e[0], e[3]))
    at = np.array([e[0] for e in ends], dtype=np.int64)
    grid, counts = np.unique(at, return_counts=True)
    rec.send_columns(ends_entity(goal, variant, seed), indexes=[rr.TimeColumn(TIMELINE, sequence=grid)],
                     columns=rr.Points2D.columns(
                         positions=np.stack([e[1] for e in ends]),
                         colors=np.array([outcome_color(e[2])[:3] for e in ends], dtype=np.uint8),
                         radii=np.full(len(ends), _END_RADIUS, dtype=np.float32),
                         labels=[f"rollout {e[3]}: {e[2]}" for e in ends],
                         show_labels=np.zeros(len(ends), dtype=bool),
                         draw_order=np.full(len(ends), _DRAW_ORDER["end"], dtype=np.float32)).partition(counts),
                     strict=True)


def _log_tree(rec: rr.RecordingStream, plan: Any, nodes: pd.DataFrame) -> None:
    """The plan's search tree: each node joined to its parent, coloured by its cost-to-come."""
    nodes = nodes.sort_values("node", kind="stable")
    index = {int(n): i for i, n in enumerate(nodes["node"])}
    xy = nodes[["x_mm", "y_mm"]].to_numpy(np.float64)
    parents = nodes["parent"].to_numpy(np.int64)
    child = np.flatnonzero(parents >= 0)
    if not len(child):
        return
    if any(int(p) not in index for p in parents[child]):
        raise ValueError(f"plan {plan.plan_id!r}: its tree names a parent node it does not hold")
    pi = np.array([index[int(p)] for p in parents[child]])
    strips = np.stack([xy[pi], xy[child]], axis=1)
    colors = np.concatenate([_viridis(nodes["cost"].to_numpy(np.float64)[child]),
                             np.full((len(child), 1), TREE_ALPHA, dtype=np.uint8)], axis=1)
    rec.log(tree_entity(int(plan.goal), str(plan.variant), int(plan.plan_seed)),
            rr.LineStrips2D(strips, radii=_LINE_RADIUS / 3, colors=colors, draw_order=_DRAW_ORDER["tree"]),
            static=True, strict=True)


# ---------------------------------------------------------------------------------------------------------------------
# Writing: the hand in 3-D


def _log_hand(rec: rr.RecordingStream, plan: Any, k: int, poses: pd.DataFrame, outcome: str,
              offset_mm: tuple[float, float], load_rows: pd.DataFrame, color: Color) -> None:
    """One rollout's hand, posed at each step from its recorded joint angles and object pose, and its loads."""
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    poses = poses.sort_values("step", kind="stable")
    g = poses.iloc[0]
    steps = poses["step"].to_numpy(np.int64)
    root = hand_entity(goal, variant, seed, k)
    rec.log(root, rr.Transform3D(translation=[offset_mm[0], offset_mm[1], 0.0]), static=True, strict=True)
    px, r_link = float(g.pivot_x_mm), float(g.link_radius_mm)
    rec.log(f"{root}/label", rr.Points3D([[0.0, -185.0, 0.0]], radii=0.1, labels=f"{variant}\ns{seed} r{k}: {outcome}",
                                         show_labels=True, colors=color[:3]), static=True, strict=True)
    depth = float(g.object_length_mm)
    # The palm between the pivots (and, on a rigid palm, down to its face).
    rec.log(f"{root}/palm/base", rr.Boxes3D(centers=[[0.0, 8.0, 0.0]], half_sizes=[[px + r_link, 8.0, depth / 2]],
                                            colors=PALM_COLOR, fill_mode="solid"), static=True, strict=True)
    if float(g.palm_pad) > 0.5:
        pad = float(g.pad_face_mm) + float(g.pad_radius_mm) + poses["pad_mm"].to_numpy(np.float64)
        rec.log(f"{root}/palm/pad", rr.Cylinders3D.from_fields(lengths=[depth], radii=[float(g.pad_radius_mm)],
                                                               colors=[PALM_COLOR], fill_mode="solid"),
                static=True, strict=True)
        rec.send_columns(f"{root}/palm/pad", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                         columns=rr.Cylinders3D.columns(centers=np.stack([np.zeros_like(pad), pad, np.zeros_like(pad)],
                                                                         axis=1)), strict=True)
    else:
        face, half_w = float(g.palm_face_mm), float(g.palm_half_width_mm)
        rec.log(f"{root}/palm/face", rr.Boxes3D(centers=[[0.0, face / 2, 0.0]], half_sizes=[[half_w, -face / 2, 20.0]],
                                                colors=PALM_COLOR, fill_mode="solid"), static=True, strict=True)
    q = poses[["q_left_proximal", "q_left_distal", "q_right_proximal", "q_right_distal"]].to_numpy(np.float64)
    starts, quats, lengths = finger_capsules(q, px, float(g.proximal_length_mm), float(g.distal_length_mm))
    rec.log(f"{root}/fingers", rr.Capsules3D.from_fields(lengths=lengths[0], radii=np.full(4, r_link),
                                                         colors=[FINGER_COLOR] * 4, fill_mode="solid"),
            static=True, strict=True)
    n = len(steps)
    rec.send_columns(f"{root}/fingers", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.Capsules3D.columns(translations=starts.reshape(-1, 3),
                                                   quaternions=quats.reshape(-1, 4)).partition(np.full(n, 4)),
                     strict=True)
    obj = poses[["object_x_mm", "object_y_mm"]].to_numpy(np.float64)
    centers = np.concatenate([obj, np.zeros((n, 1))], axis=1)
    radius = float(g.object_radius_mm)
    rec.log(f"{root}/object", rr.Cylinders3D.from_fields(lengths=[depth], radii=[radius], colors=[OBJECT_COLOR],
                                                         fill_mode="solid"), static=True, strict=True)
    rec.send_columns(f"{root}/object", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.Cylinders3D.columns(centers=centers), strict=True)
    angle = poses["object_angle_rad"].to_numpy(np.float64)
    rim = centers + np.stack([radius * np.cos(angle), radius * np.sin(angle), np.full(n, depth / 2 + 0.5)], axis=1)
    face = centers + np.array([0.0, 0.0, depth / 2 + 0.5])
    rec.log(f"{root}/object/mark", rr.LineStrips3D.from_fields(radii=[1.0], colors=[(60, 40, 20)]), static=True,
            strict=True)
    rec.send_columns(f"{root}/object/mark", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.LineStrips3D.columns(strips=list(np.stack([face, rim], axis=1))), strict=True)
    if len(load_rows):
        load_rows = load_rows.sort_values("step", kind="stable")
        loads = np.stack([_column(load_rows, "load_left_n"), _column(load_rows, "load_right_n")], axis=1)
        name = f"{variant} s{seed} rollout {k}"
        _series(rec, f"{series_root('loads', goal, variant, seed)}/rollout{k}", load_rows["step"].to_numpy(np.int64),
                loads, [f"{name} left", f"{name} right"], [_shade(color, 0.6), _shade(color, 0.85)])


# ---------------------------------------------------------------------------------------------------------------------
# Writing: the whole run


def _checked(problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
             hand_poses: pd.DataFrame | None, tree: pd.DataFrame | None) -> tuple[pd.DataFrame, ...]:
    plans = PLANS.check(plans, "recording input")
    paths = PATHS.check(paths, "recording input")  # an empty one (no plan solved) may come without columns
    hand_poses = HAND_POSES.empty() if hand_poses is None else HAND_POSES.check(hand_poses, "recording input")
    tree = TREE.empty() if tree is None else TREE.check(tree, "recording input")
    goals = sorted({int(p["goal"]) for p in problems})
    if len(goals) != len(problems):
        raise ValueError("problems: goal indices must be distinct")
    unknown_goals = sorted({int(g) for g in plans["goal"]} - set(goals))
    if unknown_goals:
        raise ValueError(f"plans refer to goals {unknown_goals} that no problem describes")
    if plans["plan_id"].duplicated().any():
        raise ValueError("plans: plan_id must be unique")
    for name, table in (("paths", paths), ("hand_poses", hand_poses), ("tree", tree)):
        unknown_plans = sorted(set(table["plan_id"]) - set(plans["plan_id"]))
        if unknown_plans:
            raise ValueError(f"{name} refer to plans {unknown_plans[:5]} that the plans table lacks")
    return plans, paths, hand_poses, tree


def featured_plans(plans: pd.DataFrame, hand_poses: pd.DataFrame, tree: pd.DataFrame) -> set[str]:
    """The plans with detail: those with a tree or hand poses; without either table's rows, the lowest solved plan
    seed of each goal and variant."""
    ids = set(hand_poses["plan_id"]) | set(tree["plan_id"])
    if ids:
        return ids
    solved = plans[plans["status"] == "solved"]
    return set(solved.sort_values("plan_seed", kind="stable").groupby(["goal", "variant"])["plan_id"].first())


def _log_all(rec: rr.RecordingStream, problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
             hand_poses: pd.DataFrame, tree: pd.DataFrame) -> None:
    variants = list(dict.fromkeys(plans["variant"]))
    colors = {v: variant_color(i) for i, v in enumerate(variants)}
    featured = featured_plans(plans, hand_poses, tree)
    rec.log("/legend", rr.TextDocument(LEGEND, media_type=rr.MediaType.MARKDOWN), static=True, strict=True)
    rec.log("/hand", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True, strict=True)
    for problem in sorted(problems, key=lambda p: int(p["goal"])):
        _log_problem(rec, problem)
    by_plan = dict(tuple(paths.groupby("plan_id", sort=False)))
    poses_by = dict(tuple(hand_poses.groupby("plan_id", sort=False)))
    tree_by = dict(tuple(tree.groupby("plan_id", sort=False)))
    hands: dict[int, int] = {}
    n_hands = hand_poses.drop_duplicates(["plan_id", "rollout"]).groupby("goal").size()
    for plan in plans.itertuples(index=False):
        rows = by_plan.get(plan.plan_id)
        if plan.status != "solved" or rows is None:
            continue
        kind = rows["kind"]
        rollouts = rows[kind == "rollout"]
        color = colors[str(plan.variant)]
        _log_plan(rec, plan, rows[kind == "plan"], rollouts, color, plan.plan_id in featured)
        _log_rollouts(rec, plan, rollouts)
        if plan.plan_id in tree_by:
            _log_tree(rec, plan, tree_by[plan.plan_id])
        for k, pose_rows in poses_by.get(plan.plan_id, pd.DataFrame(columns=["rollout"])).groupby("rollout",
                                                                                                   sort=True):
            r_rows = rollouts[rollouts["rollout"] == k]
            outcome = str(r_rows["outcome"].iloc[0]) if len(r_rows) else ""
            goal = int(plan.goal)
            _log_hand(rec, plan, int(k), pose_rows, outcome, hand_offset(hands.get(goal, 0), int(n_hands[goal])),
                      r_rows, color)
            hands[goal] = hands.get(goal, 0) + 1


def _blueprint_for(problems: list[dict[str, Any]], plans: pd.DataFrame, hand_poses: pd.DataFrame,
                   tree: pd.DataFrame) -> rrb.Blueprint:
    featured = featured_plans(plans, hand_poses, tree)
    chosen = plans[plans["plan_id"].isin(featured)].sort_values(["goal", "plan_seed"], kind="stable")
    by_goal: dict[int, list[tuple[str, int]]] = {}
    for row in chosen.itertuples(index=False):
        by_goal.setdefault(int(row.goal), []).append((str(row.variant), int(row.plan_seed)))
    n_hands = hand_poses.drop_duplicates(["plan_id", "rollout"]).groupby("goal").size()
    return default_blueprint(sorted({int(p["goal"]) for p in problems}), list(dict.fromkeys(plans["variant"])),
                             by_goal, {int(g): int(n) for g, n in n_hands.items()})


def write_recording(path: str | Path, problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
                    hand_poses: pd.DataFrame | None = None, tree: pd.DataFrame | None = None,
                    application_id: str = "bench-critic", recording_id: str | None = None) -> Path:
    """Write the run's Rerun recording to ``path`` atomically and return ``path``.

    ``problems`` holds one dict per planning problem, ``plans`` one row per plan and ``paths`` one row per step of a
    planned or rolled-out path; ``hand_poses`` and ``tree`` (optional: runs stored before them lack them) the poses
    of the rollouts with detail and the trees of the plans with detail (see the module docstring for the layout),
    each checked against its schema in :mod:`bench_critic.tracking.schemas`. Bad input raises ``ValueError`` and
    leaves ``path`` untouched; so does any other failure.
    """

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(application_id, recording_id=recording_id, default_enabled=True)
        if not rec.is_enabled():
            raise RuntimeError("Rerun logging is disabled (is RERUN=off set?); not writing an empty recording")
        rec.save(tmp)
        try:
            # Thread-local strict mode: Rerun otherwise turns bad input into warnings and logs nothing.
            with catch_and_log_exceptions("bench_critic.tracking.recording", strict=True):
                checked = _checked(problems, plans, paths, hand_poses, tree)
                p_, _, poses_, tree_ = checked
                rec.send_blueprint(_blueprint_for(problems, p_, poses_, tree_), make_active=True, make_default=True)
                _log_all(rec, problems, *checked)
            rec.flush()
        finally:
            rec.disconnect()  # writes the footer and closes the file, also on failure (the file is then removed)

    return atomic_write(path, write)


# ---------------------------------------------------------------------------------------------------------------------
# Reading back


def recording_summary(path: str | Path) -> dict[str, Any]:
    """Read a recording back with the SDK's reader.

    Returns ``{"entity_paths": sorted entity paths as Rerun writes them ("/world/g0/..."), "rollouts": the number of
    rollouts drawn (lines on the ``.../lines`` entities), "plans": the number of distinct ``.../plan`` entities,
    "step_points": the number of 2-D positions of plans and rollouts logged on the ``step`` timeline, "ends": the
    number of end markers, "hands": the number of 3-D hands, "hand_steps": the poses logged for them (finger sets on
    the ``step`` timeline), "blueprints": the number of blueprint stores in the file}``. Raises
    :class:`RecordingError` naming the file when it cannot be read (missing, truncated, no footer, no recording in
    it).
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"no Rerun recording at {path}")
    try:
        reader = RrdReader(path)
        blueprints = len(reader.blueprints())
        entities = reader.store().schema().entity_paths()
        strips = _instances(reader, is_static=True, component="LineStrips2D:strips", entity=_LINES_RE)
        points = _instances(reader, is_static=False, component="Points2D:positions", entity=_PATH_POINTS_RE)
        ends = _instances(reader, is_static=False, component="Points2D:positions", entity=_ENDS_RE)
        fingers = _instances(reader, is_static=False, component="Capsules3D:translations", entity=_FINGERS_RE)
    except Exception as e:  # the reader raises RuntimeError / ValueError with its own wording
        raise RecordingError(f"could not read Rerun recording {path}: {e}") from e
    entities = sorted(set(entities))
    return {
        "entity_paths": entities,
        "rollouts": strips,
        "plans": sum(1 for e in entities if _PLAN_RE.search(e)),
        "step_points": points,
        "ends": ends,
        "hands": sum(1 for e in entities if _FINGERS_RE.search(e)),
        "hand_steps": fingers // 4,
        "blueprints": blueprints,
    }


def blueprint_views(path: str | Path) -> list[dict[str, Any]]:
    """The views of the recording's (first) blueprint, each as ``{"entity": its blueprint entity, "class": "2D",
    "3D", "TimeSeries" or "TextDocument", "name", "origin", "contents": its contents query (a list of entity path
    expressions)}``; :class:`RecordingError` naming the file when it holds no blueprint."""
    path = Path(path)
    try:
        reader = RrdReader(path)
        stores = reader.blueprints()
        if not stores:
            raise ValueError("no blueprint in it")

        def column(component: str) -> dict[str, Any]:
            return {c.entity_path: c.to_record_batch().column(component)[0].as_py()
                    for c in reader.stream(store=stores[0]).filter(is_static=False, components=component)}

        classes = column("ViewBlueprint:class_identifier")
        names = column("ViewBlueprint:display_name")
        origins = column("ViewBlueprint:space_origin")
        queries = {e.removesuffix("/ViewContents"): q for e, q in column("ViewContents:query").items()}
    except Exception as e:  # the reader raises RuntimeError / ValueError with its own wording
        raise RecordingError(f"could not read the blueprint of Rerun recording {path}: {e}") from e
    return [{"entity": view, "class": cls[0], "name": (names.get(view) or [None])[0],
             "origin": (origins.get(view) or [None])[0], "contents": list(queries.get(view) or [])}
            for view, cls in sorted(classes.items())]


def _instances(reader: RrdReader, is_static: bool, component: str, entity: re.Pattern[str] | None = None) -> int:
    """How many instances of ``component`` the recording's static or temporal chunks hold (on entities matching
    ``entity``); a static chunk holds its entity's one value."""
    total = 0
    for chunk in reader.stream().filter(is_static=is_static, components=component):
        if entity is None or entity.search(chunk.entity_path):
            column = chunk.to_record_batch().column(component)
            total += int(np.asarray(column.value_lengths().fill_null(0)).sum())
    return total


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (the same release as the SDK), else ``rerun`` on ``PATH``."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun") or "rerun"


def replay_command(path: str | Path) -> list[str]:
    """The command that opens the recording in the Rerun viewer."""
    return [rerun_executable(), str(path)]
