"""A run's Rerun recording (``recording.rrd``): written from the stored tables, read back for tests and summaries.

This module and its sibling :mod:`bench_critic.tracking.recording_layout` (entity paths and shapes) are the only ones
in the project that import :mod:`rerun` (rerun-sdk 0.41.0; an ``.rrd`` is only readable by the release that wrote it).
Everything is logged to a dedicated :class:`rerun.RecordingStream` (never the global one) whose only sink is a file,
so parallel writers and tests never share state and no viewer is spawned.

Entity layout (positions in millimetres in the plane of the fingers, x right, y up, exactly as in the tables)::

    /world/g{goal}                                    static Transform3D scale (1, -1, 1): Rerun's 2-D views draw
                                                      +y downwards, this makes the picture y-up; values stay in mm
    /world/g{goal}/workspace                          static Points2D: centres of the occupied workspace cells (pale
                                                      yellow, radius half a cell)
    /world/g{goal}/obstacles                          static LineStrips2D: closed loops, polygons and circles (grey)
    /world/g{goal}/goal                               static LineStrips2D circle of goal_radius + Points2D centre
                                                      (magenta)
    /world/g{goal}/success                            static LineStrips2D circle of success_radius (pale magenta)
    /world/g{goal}/start                              static Points2D (green)
    /world/g{goal}/{variant}/{seed}/plan              static LineStrips2D: the planned path, every step (black);
                                                      on the ``step`` timeline Points2D (positions, colour black):
                                                      the planned object position, thinned (below)
    /world/g{goal}/{variant}/{seed}/rollouts          all of the plan's rollouts, the i-th strip and the i-th point
                                                      of each step being the i-th rollout (in rollout order):
                                                      static LineStrips2D, each whole rollout, thinned to
                                                      STRIP_MAX_POINTS positions, faded, labelled "{plan_id} rollout
                                                      {k}: {outcome}"; on the ``step`` timeline Points2D (positions,
                                                      colours), each rollout's position (its last one once it has
                                                      ended), thinned (below); coloured by outcome
    /critic/g{goal}/{variant}/{seed}                  Scalars on the ``step`` timeline: the critic's predicted error
                                                      along the plan (steps where it is NaN are left out)
    /legend                                           static TextDocument (markdown): what the colours mean

Outcome colours: success blue, collision red, drop / overload / limit orange, missed_goal purple (any other outcome
dark grey). Only solved plans with a planned path get a ``plan`` entity; unsolved plans log nothing.

Nothing logs a trail: the 2-D views show every point logged on the ``step`` timeline from its start up to the time
cursor (their visible time range, below), so the points up to the cursor are the trail and the latest is where the
object is. What is logged per step is thinned (:func:`~bench_critic.tracking.recording_layout.thinned`): a plan of
n steps is logged at every k-th step, ``k = ceil(n / STEP_MAX_POINTS)``, and at its last step; a plan's rollouts
at every k-th of the steps any of them has (the same rule) and at each rollout's last step; between two logged steps
the dots stay where they were. So a rollout costs at most ``STEP_MAX_POINTS + 1 + rollouts`` points on the timeline
and ``STRIP_MAX_POINTS + 1`` in its line, whatever its length; the planned path's line and the critic's series are
not thinned. The rollouts of a plan share one entity because a recording's size is dominated by per-entity overhead
(each chunk carries its own Arrow schema and an entry in the footer: about 2.4 kB for a chunk of positions and
colours, ~0.7 kB more per further column; with an entity per rollout a default-profile run of 140 plans x 10
rollouts took about 9 MB, with this layout about 5.7 MB), well under :data:`COMMIT_LIMIT_BYTES`.

Entity paths, the shapes drawn (circles, obstacle loops, workspace cells) and the thinning come from
:mod:`bench_critic.tracking.recording_layout`, which logs nothing; how a variant name is escaped is described there.
Use :func:`plan_entity`, :func:`rollouts_entity` and :func:`critic_entity` rather than building paths by hand.

Default blueprint (sent into the file with ``make_active`` and ``make_default``, so the viewer opens on it even when it
remembers another layout for the application id): one 2-D spatial view per goal (origin ``/world``, contents
``/world/g{goal}/**``, so the y-flip at ``/world/g{goal}`` applies; several goals become tabs) beside a time-series
view of ``/critic`` above the legend; the time panel is set to the ``step`` timeline. Each 2-D view has the visible
time range ``step``: from the start of the timeline (``infinite``) to the cursor (``cursor_relative(0)``), see
:data:`TRAIL_TIME_RANGE`; and, as its defaults for Points2D, the radius ``_POINT_RADIUS`` (1.2 mm) and the points'
draw order (30), which the per-step points take (they log only positions and colours).

The file is written atomically (:func:`bench_critic.tracking.atomic.atomic_write`): logged into a temporary file
beside ``path``, the stream is disconnected (which writes the RRD footer and closes the file), then fsynced and
renamed, so a killed or failing run never leaves a ``recording.rrd`` that passes for complete.
:func:`recording_summary` reads the file back with the SDK's reader (:class:`rerun.chunk.RrdReader`), which needs the
footer that only a completed write leaves.
"""

from __future__ import annotations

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
    critic_entity,
    goal_entity,
    obstacle_loops,
    occupied_cell_centres,
    plan_entity,
    rollouts_entity,
    thinned,
    xy_pairs,
)
from bench_critic.tracking.schemas import PATHS, PLANS

TIMELINE = "step"
"""The sequence timeline that plans, rollouts and the critic are logged on."""

COMMIT_LIMIT_BYTES = 10 * 2**20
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
FULL_ROLLOUT_ALPHA = 90
"""Opacity (0-255) of a rollout's static full line, so the points on the ``step`` timeline stand out."""

# Line radii and point radii in mm; draw order: higher is drawn on top.
_LINE_RADIUS = 0.3
_POINT_RADIUS = 1.2
_DRAW_ORDER = {"workspace": 0.0, "obstacles": 5.0, "goal": 10.0, "full": 15.0, "plan": 20.0, "point": 30.0}

_ROLLOUTS_RE = re.compile(r"/rollouts$")
_PLAN_RE = re.compile(r"/plan$")

LEGEND = """\
# bench-critic recording

Positions in mm in the plane of the fingers (x right, y up); scrub the `step` timeline.

* **black** line: a variant's planned path; black dots: the planned object positions up to `step`
* rollouts (dots: the object's positions up to `step`, the last one where it is; faded line: the whole rollout):
  **blue** success, **red** collision, **orange** drop / overload / limit, **purple** missed goal
* **grey**: obstacles; **pale yellow**: occupied workspace cells; **magenta**: goal and success circles;
  **green**: start
* `critic`: the critic's predicted error along each plan
"""


class RecordingError(RuntimeError):
    """A recording could not be read back (missing, truncated, or not an RRD file)."""


# ---------------------------------------------------------------------------------------------------------------------
# Colours


def outcome_color(outcome: str) -> Color:
    """The colour a rollout with ``outcome`` is drawn in."""
    return OUTCOME_COLORS.get(outcome, UNKNOWN_OUTCOME_COLOR)


def _faded(color: Color, alpha: int) -> tuple[int, int, int, int]:
    return (color[0], color[1], color[2], alpha)


# ---------------------------------------------------------------------------------------------------------------------
# Writing


def _spatial_view(**kwargs: Any) -> rrb.Spatial2DView:
    """A 2-D view of ``/world`` that shows the ``step`` timeline up to the cursor (the trails) and gives per-step
    points their radius and draw order."""
    return rrb.Spatial2DView(origin="/world", time_ranges=TRAIL_TIME_RANGE,
                             defaults=[rr.Points2D.from_fields(radii=_POINT_RADIUS, draw_order=_DRAW_ORDER["point"])],
                             **kwargs)


def default_blueprint(goals: Sequence[int]) -> rrb.Blueprint:
    """The layout the viewer opens on: a 2-D view per goal, the critic's time series and the legend."""
    spatial = [_spatial_view(contents=f"{goal_entity(g)}/**", name=f"goal {int(g)}") for g in goals]
    if not spatial:
        worlds: rrb.Container | rrb.View = _spatial_view(name="world")
    elif len(spatial) == 1:
        worlds = spatial[0]
    else:
        worlds = rrb.Tabs(*spatial, name="goals")
    side = rrb.Vertical(
        rrb.TimeSeriesView(origin="/critic", name="critic: predicted error along the plan"),
        rrb.TextDocumentView(origin="/legend", name="legend"),
        row_shares=[3, 1],
    )
    return rrb.Blueprint(rrb.Horizontal(worlds, side, column_shares=[3, 2]), rrb.TimePanel(timeline=TIMELINE),
                         collapse_panels=False)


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


def _log_plan(rec: rr.RecordingStream, plan: Any, rows: pd.DataFrame) -> None:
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

    critic = rows.sort_values("step", kind="stable")
    values = critic["critic"].to_numpy(dtype=np.float64)
    ok = np.isfinite(values)
    if ok.any():
        series = critic_entity(goal, variant, seed)
        rec.log(series, rr.SeriesLines(names=f"{variant} s{seed}"), static=True, strict=True)
        rec.send_columns(series, indexes=[rr.TimeColumn(TIMELINE, sequence=critic["step"].to_numpy(np.int64)[ok])],
                         columns=rr.Scalars.columns(scalars=values[ok]), strict=True)


def _rollout_path(plan: Any, k: int, rows: pd.DataFrame) -> tuple[str, np.ndarray, np.ndarray] | None:
    """Rollout ``k``'s outcome, steps and positions; ``None`` if it has no finite position."""
    outcomes = sorted({str(o) for o in rows["outcome"].fillna("")})
    if len(outcomes) != 1:
        raise ValueError(f"plan {plan.plan_id!r} rollout {k}: rows disagree on the outcome ({outcomes})")
    steps, xy = _positions(rows)
    return (outcomes[0], steps, xy) if len(steps) else None


def _log_rollouts(rec: rr.RecordingStream, plan: Any, rows: pd.DataFrame) -> None:
    """All of a plan's rollouts on its ``rollouts`` entity: their whole lines (static) and their positions on the
    ``step`` timeline, strip ``i`` and point ``i`` of each step being the ``i``-th rollout (module docstring)."""
    found = {int(k): _rollout_path(plan, int(k), r_rows) for k, r_rows in rows.groupby("rollout", sort=True)}
    logged = {k: r for k, r in found.items() if r is not None}
    if not logged:
        return
    outcomes = [outcome for outcome, _, _ in logged.values()]
    steps = [s for _, s, _ in logged.values()]
    xys = [xy for _, _, xy in logged.values()]
    colors = [outcome_color(o)[:3] for o in outcomes]
    entity = rollouts_entity(int(plan.goal), str(plan.variant), int(plan.plan_seed))
    rec.log(entity,
            rr.LineStrips2D([xy[thinned(len(xy), STRIP_MAX_POINTS)] for xy in xys], radii=_LINE_RADIUS / 2,
                            colors=[_faded(c, FULL_ROLLOUT_ALPHA) for c in colors],
                            labels=[f"{plan.plan_id} rollout {k}: {o}" for k, o in zip(logged, outcomes, strict=True)],
                            show_labels=False, draw_order=_DRAW_ORDER["full"]),
            static=True, strict=True)
    every = np.unique(np.concatenate(steps))
    grid = np.union1d(every[thinned(len(every))], [s[-1] for s in steps])
    # Each rollout at each grid step: its latest position so far (its first before it starts, its last once ended).
    at = np.stack([xy[np.clip(np.searchsorted(s, grid, side="right") - 1, 0, None)]
                   for s, xy in zip(steps, xys, strict=True)], axis=1)  # (grid step, rollout, xy)
    columns = rr.Points2D.columns(positions=at.reshape(-1, 2),
                                  colors=np.tile(np.asarray(colors, dtype=np.uint8), (len(grid), 1)))
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, sequence=grid)],
                     columns=columns.partition(np.full(len(grid), len(xys))), strict=True)


def _log_all(rec: rr.RecordingStream, problems: list[dict[str, Any]], plans: pd.DataFrame,
             paths: pd.DataFrame) -> None:
    plans = PLANS.check(plans, "recording input")
    paths = PATHS.check(paths, "recording input")  # an empty one (no plan solved) may come without columns
    goals = sorted({int(p["goal"]) for p in problems})
    if len(goals) != len(problems):
        raise ValueError("problems: goal indices must be distinct")
    unknown_goals = sorted({int(g) for g in plans["goal"]} - set(goals))
    if unknown_goals:
        raise ValueError(f"plans refer to goals {unknown_goals} that no problem describes")
    if plans["plan_id"].duplicated().any():
        raise ValueError("plans: plan_id must be unique")
    unknown_plans = sorted(set(paths["plan_id"]) - set(plans["plan_id"]))
    if unknown_plans:
        raise ValueError(f"paths refer to plans {unknown_plans[:5]} that the plans table lacks")

    rec.log("/legend", rr.TextDocument(LEGEND, media_type=rr.MediaType.MARKDOWN), static=True, strict=True)
    for problem in sorted(problems, key=lambda p: int(p["goal"])):
        _log_problem(rec, problem)
    by_plan = dict(tuple(paths.groupby("plan_id", sort=False)))
    for plan in plans.itertuples(index=False):
        rows = by_plan.get(plan.plan_id)
        if plan.status != "solved" or rows is None:
            continue
        kind = rows["kind"]
        _log_plan(rec, plan, rows[kind == "plan"])
        _log_rollouts(rec, plan, rows[kind == "rollout"])


def write_recording(path: str | Path, problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
                    application_id: str = "bench-critic", recording_id: str | None = None) -> Path:
    """Write the run's Rerun recording to ``path`` atomically and return ``path``.

    ``problems`` holds one dict per planning problem, ``plans`` one row per plan and ``paths`` one row per step of a
    planned or rolled-out path (see the module docstring for the layout), checked against
    :data:`~bench_critic.tracking.schemas.PLANS` and :data:`~bench_critic.tracking.schemas.PATHS`. Bad input raises
    ``ValueError`` and leaves ``path`` untouched; so does any other failure.
    """

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(application_id, recording_id=recording_id, default_enabled=True)
        if not rec.is_enabled():
            raise RuntimeError("Rerun logging is disabled (is RERUN=off set?); not writing an empty recording")
        rec.save(tmp)
        try:
            # Thread-local strict mode: Rerun otherwise turns bad input into warnings and logs nothing.
            with catch_and_log_exceptions("bench_critic.tracking.recording", strict=True):
                rec.send_blueprint(default_blueprint(sorted({int(p["goal"]) for p in problems})),
                                   make_active=True, make_default=True)
                _log_all(rec, problems, plans, paths)
            rec.flush()
        finally:
            rec.disconnect()  # writes the footer and closes the file, also on failure (the file is then removed)

    return atomic_write(path, write)


# ---------------------------------------------------------------------------------------------------------------------
# Reading back


def recording_summary(path: str | Path) -> dict[str, Any]:
    """Read a recording back with the SDK's reader.

    Returns ``{"entity_paths": sorted entity paths as Rerun writes them ("/world/g0/..."), "rollouts": the number of
    rollouts drawn (strips on the ``.../rollouts`` entities), "plans": the number of distinct ``.../plan`` entities,
    "step_points": the number of 2-D positions logged on the ``step`` timeline, "blueprints": the number of blueprint
    stores in the file}``. Raises :class:`RecordingError` naming the file when it cannot be read (missing, truncated,
    no footer, no recording in it).
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"no Rerun recording at {path}")
    try:
        reader = RrdReader(path)
        blueprints = len(reader.blueprints())
        entities = reader.store().schema().entity_paths()
        strips = _instances(reader, is_static=True, component="LineStrips2D:strips", entity=_ROLLOUTS_RE)
        step_points = _instances(reader, is_static=False, component="Points2D:positions")
    except Exception as e:  # the reader raises RuntimeError / ValueError with its own wording
        raise RecordingError(f"could not read Rerun recording {path}: {e}") from e
    entities = sorted(set(entities))
    return {
        "entity_paths": entities,
        "rollouts": strips,
        "plans": sum(1 for e in entities if _PLAN_RE.search(e)),
        "step_points": step_points,
        "blueprints": blueprints,
    }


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
