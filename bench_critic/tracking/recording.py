"""A run's Rerun recording (``recording.rrd``): written from the stored tables, read back for tests and summaries.

This module and its siblings ``recording_layout`` (entity paths, shapes, the hand's kinematics),
``recording_style`` (colours, radii, the legend), ``recording_blueprint`` (the default blueprint),
``recording_tabs`` (what it shows, from the tables), ``recording_hand`` (the 3-D hand and the series) and
``recording_read`` (reading a file back) are the only ones in
the project that import :mod:`rerun` (rerun-sdk 0.41.0; an ``.rrd`` is only readable by the release that wrote
it). Everything is logged to a dedicated :class:`rerun.RecordingStream` (never the
global one) whose only sink is a file, so parallel writers and tests never share state and no viewer is spawned.

Entity layout (positions in millimetres in the plane of the fingers, x right, y up, exactly as in the tables)::

    /world/g{goal}                                    static Transform3D scale (1, -1, 1): Rerun's 2-D views draw
                                                      +y downwards, this makes the picture y-up; values stay in mm
    /world/g{goal}/workspace                          static Image (RGB) of the workspace's occupancy mask, pixel
                                                      (i, j) its cell (i, j) (Transform3D: x0, y0, cell size)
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
                                                      coloured by its cost-to-come (viridis, low = dark); hidden
                                                      by the default blueprint
    /world/g{goal}/{variant}/seed{s}/rollout{k}/replan, .../particles: a replanning rollout's plans and a particle
                                                      plan's particles, on ``step`` (tracking/recording_feedback.py)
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
    /legend                                           static TextDocument (markdown): what the colours mean, the
                                                      variants' colours in the series

Outcome colours: success blue, collision red, drop / overload / limit orange, missed_goal purple (any other outcome
dark grey). Lines and markers in the plane have radii in UI points (the same on screen at any zoom). Only solved
plans with a planned path get entities; unsolved plans log nothing. Variants get fixed colours
(:data:`VARIANT_COLORS`, in plan-table order) in the time series.

*Plans with detail* are those the tables hold a tree or hand poses for (the scenario's ``planning.detail_plans``
first plan seeds of each goal and variant, their first ``planning.detail_rollouts`` rollouts with poses); a run
stored before those tables existed features its lowest solved plan seed per goal and variant instead (its series,
without a hand or a tree).

Nothing logs a trail: the 2-D views show every point logged on the ``step`` timeline from its start up to the time
cursor (their visible time range), so the points up to the cursor are the trail and the latest is where the object
is. What is logged per step in the plane is thinned (:func:`~bench_critic.tracking.recording_layout.thinned`):
a path of n steps is logged at every k-th step, ``k = ceil(n / STEP_MAX_POINTS)``, and at its last step. The hand,
the series and the planned path's line are not thinned.

Default blueprint (sent with ``make_active`` and ``make_default``; :mod:`~bench_critic.tracking.recording_blueprint`
from what :func:`goal_tabs` reads off the tables): one tab per goal, each holding a grid of 2-D views, one per
variant (contents: the goal's workspace, obstacles, goal, start and ``/world/g{goal}/{variant}/**``, all with the
visible time range ``step`` from ``infinite`` to ``cursor_relative(0)``, :data:`TRAIL_TIME_RANGE`, and one frame:
the shown plans' paths, the goal, the start and nearby obstacles). Each shows one plan, the variant's lowest plan
with detail (else its lowest solved seed), and its rollouts; its other plans (``.../seed{s}``) and every tree are
hidden there (``EntityBehavior(visible=False)`` overrides: listed, greyed, in the viewer's blueprint panel, one click
to show).
The grid's last cell is the 3-D view, its eye on the first hand (the other hands hidden). Below: the loads, the actions
and the predicted against the actual error of that hand's plan (the other plans with detail hidden in the same
views), legends off, and the legend document; a last tab holds the planner's best cost over iterations (legend in
its top right corner; switch the time panel to ``iteration``). The time panel is set to the ``step`` timeline and
collapsed to its bar, as is the selection panel.

The file is written atomically (:func:`bench_critic.tracking.atomic.atomic_write`): logged into a temporary file
beside ``path``, the stream is disconnected (which writes the RRD footer and closes the file), then fsynced and
renamed, so a killed or failing run never leaves a ``recording.rrd`` that passes for complete.
:func:`recording_summary` reads the file back with the SDK's reader (:class:`rerun.chunk.RrdReader`), which needs the
footer that only a completed write leaves.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr
from rerun.error_utils import catch_and_log_exceptions

from bench_critic.tracking.atomic import atomic_write
from bench_critic.tracking.recording_blueprint import (
    TRAIL_TIME_RANGE,
    GoalTab,
    default_blueprint,
    hand_eye,
    hand_grid,
    hand_offset,
)
from bench_critic.tracking.recording_feedback import log_particles, log_replans
from bench_critic.tracking.recording_hand import _column, _log_hand, _series
from bench_critic.tracking.recording_layout import (
    STRIP_MAX_POINTS,
    circle_loop,
    ends_entity,
    goal_entity,
    lines_entity,
    obstacle_loops,
    plan_entity,
    rollout_entity,
    series_root,
    thinned,
    tree_entity,
    workspace_mask,
    xy_pairs,
)
from bench_critic.tracking.recording_read import (
    RecordingError,
    blueprint_views,
    recording_summary,
    replay_command,
    rerun_executable,
)
from bench_critic.tracking.recording_style import (
    _DRAW_ORDER,
    _END_RADIUS,
    _LINE_RADIUS,
    _PLAN_RADIUS,
    _POINT_RADIUS,
    _ROLLOUT_LINE_RADIUS,
    _START_RADIUS,
    _TREE_RADIUS,
    COMMIT_LIMIT_BYTES,
    FULL_ROLLOUT_ALPHA,
    GOAL_COLOR,
    ITERATION_TIMELINE,
    OBSTACLE_COLOR,
    OUTCOME_COLORS,
    PLAN_COLOR,
    START_COLOR,
    SUCCESS_COLOR,
    TIMELINE,
    TREE_ALPHA,
    VARIANT_COLORS,
    WORKSPACE_COLOR,
    Color,
    _faded,
    _shade,
    _viridis,
    legend_text,
    outcome_color,
    variant_color,
)
from bench_critic.tracking.recording_tabs import drawn_plans, featured_plans, goal_tabs
from bench_critic.tracking.schemas import HAND_POSES, PARTICLES, PATHS, PLANS, REPLAN_PATHS, REPLANS, TREE

__all__ = [  # the recording's public names, wherever in its modules they live
    "COMMIT_LIMIT_BYTES", "ITERATION_TIMELINE", "OUTCOME_COLORS", "TIMELINE", "TRAIL_TIME_RANGE", "VARIANT_COLORS",
    "Color", "GoalTab", "RecordingError", "blueprint_views", "default_blueprint", "featured_plans", "goal_tabs",
    "hand_eye", "hand_grid", "hand_offset", "outcome_color", "recording_summary", "replay_command", "rerun_executable",
    "variant_color", "write_recording",
]


# ---------------------------------------------------------------------------------------------------------------------
# Writing: the plane


def _log_problem(rec: rr.RecordingStream, problem: dict[str, Any]) -> None:
    goal = int(problem["goal"])
    root = goal_entity(goal)
    rec.log(root, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True, strict=True)
    mask, x0, y0, cell = workspace_mask(problem["workspace"])
    pixels = np.full((*mask.shape, 3), 255, dtype=np.uint8)  # free cells white, as the view's background
    pixels[mask] = WORKSPACE_COLOR[:3]
    rec.log(f"{root}/workspace", rr.Transform3D(translation=[x0, y0, 0.0], scale=[cell, cell, 1.0]),
            rr.Image(pixels, color_model="RGB", draw_order=_DRAW_ORDER["workspace"], magnification_filter="Nearest"),
            static=True, strict=True)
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
    rec.log(f"{root}/start", rr.Points2D(xy_pairs([problem["start"]], "start"), radii=_START_RADIUS,
                                         colors=START_COLOR, labels="start", draw_order=_DRAW_ORDER["point"]),
            static=True, strict=True)


def _positions(rows: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Steps and [x, y] positions of one path, sorted by step; rows with a non-finite position are left out."""
    rows = rows.sort_values("step", kind="stable")
    xy = rows[["x_mm", "y_mm"]].to_numpy(dtype=np.float64)
    keep = np.isfinite(xy).all(axis=1)
    return rows["step"].to_numpy(dtype=np.int64)[keep], xy[keep]


def _log_plan(rec: rr.RecordingStream, plan: Any, rows: pd.DataFrame, rollouts: pd.DataFrame, color: Color,
              detail: bool) -> None:
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    steps, xy = _positions(rows)
    if len(steps) == 0:
        return
    entity = plan_entity(goal, variant, seed)
    rec.log(entity,
            rr.LineStrips2D([xy], radii=_PLAN_RADIUS, colors=PLAN_COLOR, labels=str(plan.plan_id), show_labels=False,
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
            rr.LineStrips2D(lines, radii=_ROLLOUT_LINE_RADIUS, colors=line_colors, labels=labels, show_labels=False,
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
            rr.LineStrips2D(strips, radii=_TREE_RADIUS, colors=colors, draw_order=_DRAW_ORDER["tree"]),
            static=True, strict=True)


# ---------------------------------------------------------------------------------------------------------------------
# Writing: the whole run


def _feedback(plans: pd.DataFrame, tables: dict[str, pd.DataFrame | None]) -> dict[str, dict]:
    """The replans, replan_paths and particles tables (where given), checked and split by plan."""
    out = {}
    for schema in (REPLANS, REPLAN_PATHS, PARTICLES):
        table = tables.get(schema.name)
        table = schema.empty() if table is None else schema.check(table, "recording input")
        if unknown := sorted(set(table["plan_id"]) - set(plans["plan_id"]))[:5]:
            raise ValueError(f"{schema.name} refer to plans {unknown} that the plans table lacks")
        out[schema.name] = dict(tuple(table.groupby("plan_id", sort=False)))
    return out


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


def _log_all(rec: rr.RecordingStream, problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
             hand_poses: pd.DataFrame, tree: pd.DataFrame, featured: set[str], tabs: list[GoalTab],
             feedback: dict[str, dict]) -> None:
    variants = list(dict.fromkeys(plans["variant"]))
    colors = {v: variant_color(i) for i, v in enumerate(variants)}
    rec.log("/legend", rr.TextDocument(legend_text(variants), media_type=rr.MediaType.MARKDOWN), static=True,
            strict=True)
    rec.log("/hand", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True, strict=True)
    for problem in sorted(problems, key=lambda p: int(p["goal"])):
        _log_problem(rec, problem)
    by_plan = dict(tuple(paths.groupby("plan_id", sort=False)))
    poses_by = dict(tuple(hand_poses.groupby("plan_id", sort=False)))
    tree_by = dict(tuple(tree.groupby("plan_id", sort=False)))
    places = {(t.goal, *hand): hand_offset(i, len(t.hands)) for t in tabs for i, hand in enumerate(t.hands)}
    for plan in drawn_plans(plans, paths).itertuples(index=False):
        rows = by_plan[plan.plan_id]
        kind = rows["kind"]
        rollouts = rows[kind == "rollout"]
        color = colors[str(plan.variant)]
        _log_plan(rec, plan, rows[kind == "plan"], rollouts, color, plan.plan_id in featured)
        _log_rollouts(rec, plan, rollouts)
        if plan.plan_id in tree_by:
            _log_tree(rec, plan, tree_by[plan.plan_id])
        if plan.plan_id in feedback[REPLAN_PATHS.name]:
            log_replans(rec, plan, feedback[REPLANS.name][plan.plan_id], feedback[REPLAN_PATHS.name][plan.plan_id])
        if plan.plan_id in feedback[PARTICLES.name]:
            log_particles(rec, plan, feedback[PARTICLES.name][plan.plan_id])
        for k, pose_rows in poses_by.get(plan.plan_id, pd.DataFrame(columns=["rollout"])).groupby("rollout",
                                                                                                   sort=True):
            r_rows = rollouts[rollouts["rollout"] == k]
            outcome = str(r_rows["outcome"].iloc[0]) if len(r_rows) else ""
            place = places[(int(plan.goal), str(plan.variant), int(plan.plan_seed), int(k))]
            _log_hand(rec, plan, int(k), pose_rows, outcome, place, r_rows, color)


def write_recording(path: str | Path, problems: list[dict[str, Any]], plans: pd.DataFrame, paths: pd.DataFrame,
                    hand_poses: pd.DataFrame | None = None, tree: pd.DataFrame | None = None,
                    application_id: str = "bench-critic", recording_id: str | None = None,
                    **feedback: pd.DataFrame | None) -> Path:
    """Write the run's Rerun recording to ``path`` atomically and return ``path``.

    ``problems`` holds one dict per planning problem, ``plans`` one row per plan and ``paths`` one row per step of a
    planned or rolled-out path; ``hand_poses`` and ``tree`` (optional: runs stored before them lack them) the poses
    of the rollouts with detail and the trees of the plans with detail (see the module docstring for the layout),
    each checked against its schema in :mod:`bench_critic.tracking.schemas`; so are ``replans``, ``replan_paths``
    and ``particles`` (keyword arguments, where the run stores them). Bad input raises ``ValueError`` and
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
                plans_, paths_, poses_, tree_ = _checked(problems, plans, paths, hand_poses, tree)
                if unknown := sorted(set(feedback) - {REPLANS.name, REPLAN_PATHS.name, PARTICLES.name}):
                    raise ValueError(f"write_recording: unknown tables {unknown}")
                extra = _feedback(plans_, feedback)
                featured = featured_plans(plans_, poses_, tree_)
                tabs = goal_tabs(problems, plans_, paths_, poses_, tree_, featured)
                rec.send_blueprint(default_blueprint(tabs), make_active=True, make_default=True)
                _log_all(rec, problems, plans_, paths_, poses_, tree_, featured, tabs, extra)
            rec.flush()
        finally:
            rec.disconnect()  # writes the footer and closes the file, also on failure (the file is then removed)

    return atomic_write(path, write)
