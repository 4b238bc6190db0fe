"""A run's Rerun recording (``recording.rrd``): written from the stored tables, read back for tests and summaries.

This is the only module in the project that imports :mod:`rerun` (rerun-sdk 0.41.0; an ``.rrd`` is only readable by
the release that wrote it). Everything is logged to a dedicated :class:`rerun.RecordingStream` (never the global one)
whose only sink is a file, so parallel writers and tests never share state and no viewer is spawned.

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
    /world/g{goal}/{variant}/{seed}/plan              static LineStrips2D: the planned path (black); and on the
                                                      ``step`` timeline Points2D: the planned object position
    /world/g{goal}/{variant}/{seed}/rollouts/{k}      on the ``step`` timeline: Points2D, the object's position, and
                                                      LineStrips2D, its trail so far (thinned, TRAIL_MAX_POINTS);
                                                      coloured by outcome
    /world/g{goal}/{variant}/{seed}/rollouts/{k}/full static LineStrips2D: the whole rollout, same colour, faded
    /critic/g{goal}/{variant}/{seed}                  Scalars on the ``step`` timeline: the critic's predicted error
                                                      along the plan (steps where it is NaN are left out)
    /legend                                           static TextDocument (markdown): what the colours mean

Outcome colours: success blue, collision red, drop / overload / limit orange, missed_goal purple (any other outcome
dark grey). Only solved plans with a planned path get a ``plan`` entity; unsolved plans log nothing.

Entity path parts: ``g{goal}``, the plan seed and the rollout index are integers. A variant name is one part, escaped
by Rerun's own :func:`rerun.escape_entity_path_part`: ASCII letters, digits, ``-``, ``_`` and ``.`` (and non-ASCII
letters) are kept as they are, so ``H-CRITIC`` and ``MC-DROPOUT`` stay readable; anything else (``/``, a space, ...)
is backslash-escaped, which is lossless. Use :func:`plan_entity`, :func:`rollout_entity` and :func:`critic_entity`
rather than building paths by hand.

Default blueprint (sent into the file with ``make_active`` and ``make_default``, so the viewer opens on it even when it
remembers another layout for the application id): one 2-D spatial view per goal (origin ``/world``, contents
``/world/g{goal}/**``, so the y-flip at ``/world/g{goal}`` applies; several goals become tabs) beside a time-series
view of ``/critic`` above the legend; the time panel is set to the ``step`` timeline.

The file is written atomically (:func:`bench_critic.tracking.atomic.atomic_write`): logged into a temporary file
beside ``path``, the stream is disconnected (which writes the RRD footer and closes the file), then fsynced and
renamed, so a killed or failing run never leaves a ``recording.rrd`` that passes for complete.
:func:`recording_summary` reads the file back with the SDK's reader (:class:`rerun.chunk.RrdReader`), which needs the
footer that only a completed write leaves.
"""

from __future__ import annotations

import math
import re
import shutil
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader
from rerun.error_utils import catch_and_log_exceptions

from bench_critic.tracking.atomic import atomic_write

TIMELINE = "step"
"""The sequence timeline that plans, rollouts and the critic are logged on."""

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
"""Opacity (0-255) of a rollout's static full line, so the trail on the ``step`` timeline stands out."""
TRAIL_MAX_POINTS = 32
"""A rollout's trail keeps every ``ceil(steps / TRAIL_MAX_POINTS)``-th position (plus the current one), so a rollout
of n steps costs at most about ``n * (TRAIL_MAX_POINTS + 1)`` trail points rather than ``n**2 / 2``."""

CIRCLE_SEGMENTS = 64

# Line radii and point radii in mm; draw order: higher is drawn on top.
_LINE_RADIUS = 0.3
_POINT_RADIUS = 1.2
_DRAW_ORDER = {"workspace": 0.0, "obstacles": 5.0, "goal": 10.0, "full": 15.0, "plan": 20.0, "trail": 25.0,
               "point": 30.0}

PLAN_COLUMNS = ("plan_id", "variant", "goal", "plan_seed", "status")
PATH_COLUMNS = ("plan_id", "kind", "rollout", "step", "x_mm", "y_mm", "critic", "outcome")

_ROLLOUT_RE = re.compile(r"/rollouts/[^/]+$")
_PLAN_RE = re.compile(r"/plan$")

LEGEND = """\
# bench-critic recording

Positions in mm in the plane of the fingers (x right, y up); scrub the `step` timeline.

* **black** line: a variant's planned path; black dot: the planned object position at `step`
* rollouts (dot: object position, line: trail so far, faded line: the whole rollout):
  **blue** success, **red** collision, **orange** drop / overload / limit, **purple** missed goal
* **grey**: obstacles; **pale yellow**: occupied workspace cells; **magenta**: goal and success circles;
  **green**: start
* `critic`: the critic's predicted error along each plan
"""


class RecordingError(RuntimeError):
    """A recording could not be read back (missing, truncated, or not an RRD file)."""


# ---------------------------------------------------------------------------------------------------------------------
# Entity paths


def _part(name: object) -> str:
    """One entity path part: ``name`` as text, escaped by Rerun's rule (see the module docstring)."""
    text = str(name)
    if not text:
        raise ValueError("an entity path part cannot be empty")
    return rr.escape_entity_path_part(text)


def goal_entity(goal: int) -> str:
    """``/world/g{goal}``: the space of one planning problem."""
    return f"/world/g{int(goal)}"


def plan_root(goal: int, variant: str, plan_seed: int) -> str:
    """``/world/g{goal}/{variant}/{plan_seed}``: everything about one plan."""
    return f"{goal_entity(goal)}/{_part(variant)}/{int(plan_seed)}"


def plan_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The entity of a plan's planned path."""
    return f"{plan_root(goal, variant, plan_seed)}/plan"


def rollout_entity(goal: int, variant: str, plan_seed: int, rollout: int) -> str:
    """The entity of rollout ``rollout`` of a plan (its moving position and trail; ``/full`` below it)."""
    return f"{plan_root(goal, variant, plan_seed)}/rollouts/{int(rollout)}"


def critic_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The time series of the critic's predicted error along a plan."""
    return f"/critic/g{int(goal)}/{_part(variant)}/{int(plan_seed)}"


# ---------------------------------------------------------------------------------------------------------------------
# Geometry helpers


def _xy(points: Any, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.isfinite(arr).all():
        raise ValueError(f"{what}: expected finite [x, y] pairs, got shape {arr.shape}")
    return arr


def circle_loop(center: Sequence[float], radius: float, segments: int = CIRCLE_SEGMENTS) -> np.ndarray:
    """A closed loop of ``segments`` chords (``segments + 1`` points, first == last) approximating a circle."""
    if not (radius >= 0 and math.isfinite(radius)):
        raise ValueError(f"circle radius must be finite and >= 0, got {radius}")
    c = _xy([center], "circle centre")[0]
    theta = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    loop = np.stack([c[0] + radius * np.cos(theta), c[1] + radius * np.sin(theta)], axis=1)
    loop[-1] = loop[0]
    return loop


def _closed(vertices: Any, what: str) -> np.ndarray:
    v = _xy(vertices, what)
    if len(v) < 3:
        raise ValueError(f"{what}: a polygon needs at least 3 vertices, got {len(v)}")
    return np.vstack([v, v[:1]])


def obstacle_loops(obstacles: Iterable[dict[str, Any]]) -> list[np.ndarray]:
    """Closed loops outlining each obstacle (``circle`` or ``polygon``)."""
    loops = []
    for i, ob in enumerate(obstacles):
        kind = ob.get("type")
        if kind == "circle":
            loops.append(circle_loop(ob["center"], float(ob["radius"])))
        elif kind == "polygon":
            loops.append(_closed(ob["vertices"], f"obstacle {i}"))
        else:
            raise ValueError(f"obstacle {i}: unknown type {kind!r} (expected 'circle' or 'polygon')")
    return loops


def occupied_cell_centres(workspace: dict[str, Any]) -> tuple[np.ndarray, float]:
    """Centres of the workspace cells whose mask is non-zero, and the cell size (mm).

    ``mask[i][j]`` is the cell whose lower-left corner is ``(x0 + j * cell_mm, y0 + i * cell_mm)``.
    """
    cell = float(workspace["cell_mm"])
    mask = np.asarray(workspace["mask"])
    if mask.ndim != 2 or not (cell > 0):
        raise ValueError(f"workspace: expected a 2-D mask and cell_mm > 0, got shape {mask.shape}, cell_mm {cell}")
    rows, cols = np.nonzero(mask)
    centres = np.stack([float(workspace["x0"]) + (cols + 0.5) * cell, float(workspace["y0"]) + (rows + 0.5) * cell],
                       axis=1)
    return centres.astype(np.float64).reshape(-1, 2), cell


def outcome_color(outcome: str) -> Color:
    """The colour a rollout with ``outcome`` is drawn in."""
    return OUTCOME_COLORS.get(outcome, UNKNOWN_OUTCOME_COLOR)


def _faded(color: Color, alpha: int) -> tuple[int, int, int, int]:
    return (color[0], color[1], color[2], alpha)


def trail_strips(xy: np.ndarray, max_points: int = TRAIL_MAX_POINTS) -> list[np.ndarray]:
    """The trail so far at each step: positions ``0, s, 2s, ...`` up to the step, and the step's own position.

    The stride ``s = ceil(len(xy) / max_points)`` is fixed per path, so a trail's vertices stay put as it grows.
    """
    stride = max(1, math.ceil(len(xy) / max_points))
    strips = []
    for t in range(len(xy)):
        strip = xy[: t + 1 : stride]
        if t % stride:
            strip = np.vstack([strip, xy[t : t + 1]])
        strips.append(strip)
    return strips


# ---------------------------------------------------------------------------------------------------------------------
# Writing


def default_blueprint(goals: Sequence[int]) -> rrb.Blueprint:
    """The layout the viewer opens on: a 2-D view per goal, the critic's time series and the legend."""
    spatial = [rrb.Spatial2DView(origin="/world", contents=f"{goal_entity(g)}/**", name=f"goal {int(g)}")
               for g in goals]
    if not spatial:
        worlds: rrb.Container | rrb.View = rrb.Spatial2DView(origin="/world", name="world")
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


def _check_columns(table: pd.DataFrame, needed: Sequence[str], name: str) -> None:
    missing = [c for c in needed if c not in table.columns]
    if missing:
        raise ValueError(f"{name} table lacks columns {missing}")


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
            rr.Points2D(_xy([center], "goal_center"), radii=_POINT_RADIUS, colors=GOAL_COLOR,
                        draw_order=_DRAW_ORDER["goal"]),
            static=True, strict=True)
    rec.log(f"{root}/success",
            rr.LineStrips2D([circle_loop(center, float(problem["success_radius"]))], radii=_LINE_RADIUS / 2,
                            colors=SUCCESS_COLOR, labels="success radius", show_labels=False,
                            draw_order=_DRAW_ORDER["goal"]),
            static=True, strict=True)
    rec.log(f"{root}/start", rr.Points2D(_xy([problem["start"]], "start"), radii=_POINT_RADIUS * 1.5,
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
            rr.Points2D.from_fields(radii=_POINT_RADIUS, colors=PLAN_COLOR, draw_order=_DRAW_ORDER["point"]),
            static=True, strict=True)
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.Points2D.columns(positions=xy), strict=True)

    critic = rows.sort_values("step", kind="stable")
    values = critic["critic"].to_numpy(dtype=np.float64)
    ok = np.isfinite(values)
    if ok.any():
        series = critic_entity(goal, variant, seed)
        rec.log(series, rr.SeriesLines(names=f"{variant} s{seed}"), static=True, strict=True)
        rec.send_columns(series, indexes=[rr.TimeColumn(TIMELINE, sequence=critic["step"].to_numpy(np.int64)[ok])],
                         columns=rr.Scalars.columns(scalars=values[ok]), strict=True)


def _log_rollout(rec: rr.RecordingStream, plan: Any, k: int, rows: pd.DataFrame) -> None:
    outcomes = sorted({str(o) for o in rows["outcome"].fillna("")})
    if len(outcomes) != 1:
        raise ValueError(f"plan {plan.plan_id!r} rollout {k}: rows disagree on the outcome ({outcomes})")
    color = outcome_color(outcomes[0])
    steps, xy = _positions(rows)
    if len(steps) == 0:
        return
    entity = rollout_entity(int(plan.goal), str(plan.variant), int(plan.plan_seed), k)
    label = f"{plan.plan_id} rollout {k}: {outcomes[0]}"
    rec.log(entity,
            rr.Points2D.from_fields(radii=_POINT_RADIUS, colors=color, labels=label, show_labels=False,
                                    draw_order=_DRAW_ORDER["point"]),
            rr.LineStrips2D.from_fields(radii=_LINE_RADIUS, colors=color, labels=label, show_labels=False,
                                        draw_order=_DRAW_ORDER["trail"]),
            static=True, strict=True)
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=[*rr.Points2D.columns(positions=xy),
                              *rr.LineStrips2D.columns(strips=trail_strips(xy))],
                     strict=True)
    rec.log(f"{entity}/full",
            rr.LineStrips2D([xy], radii=_LINE_RADIUS / 2, colors=_faded(color, FULL_ROLLOUT_ALPHA), labels=label,
                            show_labels=False, draw_order=_DRAW_ORDER["full"]),
            static=True, strict=True)


def _log_all(rec: rr.RecordingStream, problems: list[dict[str, Any]], plans: pd.DataFrame,
             paths: pd.DataFrame) -> None:
    if paths.empty:  # no plan was solved: an empty table may have been built without its columns
        paths = paths.reindex(columns=PATH_COLUMNS)
    _check_columns(plans, PLAN_COLUMNS, "plans")
    _check_columns(paths, PATH_COLUMNS, "paths")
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
        rollouts = rows[kind == "rollout"]
        for k, r_rows in rollouts.groupby("rollout", sort=True):
            _log_rollout(rec, plan, int(k), r_rows)


def write_recording(path: str | Path, problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
                    application_id: str = "bench-critic", recording_id: str | None = None) -> Path:
    """Write the run's Rerun recording to ``path`` atomically and return ``path``.

    ``problems`` holds one dict per planning problem, ``plans`` one row per plan and ``paths`` one row per step of a
    planned or rolled-out path (see the module docstring for the layout). Bad input raises ``ValueError`` and leaves
    ``path`` untouched; so does any other failure.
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
    distinct ``.../rollouts/{k}`` entities, "plans": the number of distinct ``.../plan`` entities, "blueprints": the
    number of blueprint stores in the file}``. Raises :class:`RecordingError` naming the file when it cannot be read
    (missing, truncated, no footer, no recording in it).
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"no Rerun recording at {path}")
    try:
        reader = RrdReader(path)
        blueprints = len(reader.blueprints())
        entities = reader.store().schema().entity_paths()
    except Exception as e:  # the reader raises RuntimeError / ValueError with its own wording
        raise RecordingError(f"could not read Rerun recording {path}: {e}") from e
    entities = sorted(set(entities))
    return {
        "entity_paths": entities,
        "rollouts": sum(1 for e in entities if _ROLLOUT_RE.search(e)),
        "plans": sum(1 for e in entities if _PLAN_RE.search(e)),
        "blueprints": blueprints,
    }


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (the same release as the SDK), else ``rerun`` on ``PATH``."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun") or "rerun"


def replay_command(path: str | Path) -> list[str]:
    """The command that opens the recording in the Rerun viewer."""
    return [rerun_executable(), str(path)]
