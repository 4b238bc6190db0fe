"""Where and what the Rerun recording draws, without logging anything: entity paths and the shapes (mm).

Entity path parts: ``g{goal}``, ``seed{plan seed}`` and ``rollout{k}`` carry integers. A variant name
is one part, escaped by Rerun's own :func:`rerun.escape_entity_path_part`: ASCII letters, digits, ``-``, ``_`` and
``.`` (and non-ASCII letters) are kept as they are, so ``H-CRITIC`` and ``MC-DROPOUT`` stay readable; anything else
(``/``, a space, ...) is backslash-escaped, which is lossless. Use the functions below rather than building paths
by hand. The full layout is in :mod:`bench_critic.tracking.recording`. The hand's kinematics for the 3-D view
(:func:`finger_capsules`) are here too: plain numpy.

The shapes are plain numpy arrays of [x, y] positions in mm: circles and obstacles as closed loops, the workspace as
the centres of its occupied cells (:func:`bench_critic.planning.problem.workspace_cell_centres`, the planner's own
computation). :func:`thinned` picks which steps of a path are logged per step (every k-th step, so a path costs at
most :data:`STEP_MAX_POINTS` + 1 points on the ``step`` timeline, whatever its length).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from rerun import escape_entity_path_part

from bench_critic.planning.problem import workspace_cell_centres

STEP_MAX_POINTS = 64
"""A planned or rolled-out path of n steps is logged on the ``step`` timeline at every ``k``-th step,
``k = ceil(n / STEP_MAX_POINTS)``, and at its last step: at most ``STEP_MAX_POINTS + 1`` positions (all of them when
``n <= STEP_MAX_POINTS``), so what a path costs on the timeline does not grow with its length. Each rollout is
thinned the same way, on its own steps."""

STRIP_MAX_POINTS = 128
"""A rollout's static full line keeps every ``ceil(n / STRIP_MAX_POINTS)``-th position and its last one (the same
rule as :data:`STEP_MAX_POINTS`, with more points: it is the rollout's shape)."""

CIRCLE_SEGMENTS = 64


# ---------------------------------------------------------------------------------------------------------------------
# Entity paths


def _part(name: object) -> str:
    """One entity path part: ``name`` as text, escaped by Rerun's rule (see the module docstring)."""
    text = str(name)
    if not text:
        raise ValueError("an entity path part cannot be empty")
    return escape_entity_path_part(text)


def goal_entity(goal: int) -> str:
    """``/world/g{goal}``: the space of one planning problem."""
    return f"/world/g{int(goal)}"


def variant_root(goal: int, variant: str) -> str:
    """``/world/g{goal}/{variant}``: everything a variant's plans draw in the plane."""
    return f"{goal_entity(goal)}/{_part(variant)}"


def plan_root(goal: int, variant: str, plan_seed: int) -> str:
    """``/world/g{goal}/{variant}/seed{plan_seed}``: everything drawn in the plane about one plan."""
    return f"{variant_root(goal, variant)}/seed{int(plan_seed)}"


def plan_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The entity of a plan's planned path."""
    return f"{plan_root(goal, variant, plan_seed)}/plan"


def rollout_entity(goal: int, variant: str, plan_seed: int, rollout: int) -> str:
    """The entity of one rollout of a plan: its position per step."""
    return f"{plan_root(goal, variant, plan_seed)}/rollout{int(rollout)}"


def lines_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The whole lines of all of a plan's rollouts (one labelled strip per rollout, in rollout order)."""
    return f"{plan_root(goal, variant, plan_seed)}/lines"


def ends_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The markers of where and how each of a plan's rollouts ended, each at its last step."""
    return f"{plan_root(goal, variant, plan_seed)}/ends"


def tree_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The planner's search tree of a plan (plans with detail)."""
    return f"{plan_root(goal, variant, plan_seed)}/tree"


def series_goal(kind: str, goal: int) -> str:
    """``/{kind}/g{goal}``: one goal's time series of one kind (:data:`SERIES_KINDS`)."""
    if kind not in SERIES_KINDS:
        raise ValueError(f"unknown series kind {kind!r} (expected one of {SERIES_KINDS})")
    return f"/{kind}/g{int(goal)}"


def series_root(kind: str, goal: int, variant: str, plan_seed: int) -> str:
    """``/{kind}/g{goal}/{variant}/seed{plan_seed}``: a plan's time series of one kind (:data:`SERIES_KINDS`)."""
    return f"{series_goal(kind, goal)}/{_part(variant)}/seed{int(plan_seed)}"


SERIES_KINDS = ("errors", "loads", "actions", "planner")
"""The time-series roots: the critic's predicted error and the rollouts' actual error along a plan, the tendon
loads (planned and measured), the plan's actions, and the planner's best cost over iterations."""


def hand_goal(goal: int) -> str:
    """``/hand/g{goal}``: the 3-D hands of one goal."""
    return f"/hand/g{int(goal)}"


def hand_entity(goal: int, variant: str, plan_seed: int, rollout: int) -> str:
    """The 3-D hand of one rollout with a recorded pose."""
    return f"{hand_goal(goal)}/{_part(variant)}/seed{int(plan_seed)}/rollout{int(rollout)}"


# ---------------------------------------------------------------------------------------------------------------------
# Shapes


def xy_pairs(points: Any, what: str) -> np.ndarray:
    """``points`` as an (n, 2) float array; ``ValueError`` naming ``what`` unless they are finite [x, y] pairs."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.isfinite(arr).all():
        raise ValueError(f"{what}: expected finite [x, y] pairs, got shape {arr.shape}")
    return arr


def circle_loop(center: Sequence[float], radius: float, segments: int = CIRCLE_SEGMENTS) -> np.ndarray:
    """A closed loop of ``segments`` chords (``segments + 1`` points, first == last) approximating a circle."""
    if not (radius >= 0 and math.isfinite(radius)):
        raise ValueError(f"circle radius must be finite and >= 0, got {radius}")
    c = xy_pairs([center], "circle centre")[0]
    theta = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    loop = np.stack([c[0] + radius * np.cos(theta), c[1] + radius * np.sin(theta)], axis=1)
    loop[-1] = loop[0]
    return loop


def _closed(vertices: Any, what: str) -> np.ndarray:
    v = xy_pairs(vertices, what)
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
    """Centres of the workspace cells whose mask is non-zero, and the cell size (mm), of a workspace spec
    (``cell_mm``, ``x0``, ``y0``, ``mask``; ``mask[i][j]`` is the cell whose lower-left corner is
    ``(x0 + j * cell_mm, y0 + i * cell_mm)``)."""
    return workspace_cell_centres(workspace), float(workspace["cell_mm"])


def workspace_mask(workspace: dict[str, Any]) -> tuple[np.ndarray, float, float, float]:
    """The occupancy mask of a workspace spec as booleans (row ``i`` the cells at ``y0 + i * cell_mm``: drawn as an
    image whose pixel ``(i, j)`` spans that cell), its ``x0``, ``y0`` and ``cell_mm``."""
    _, cell = occupied_cell_centres(workspace)  # checks the spec, as the planner does
    return np.asarray(workspace["mask"]) != 0, float(workspace["x0"]), float(workspace["y0"]), cell


def thinned(n: int, max_points: int = STEP_MAX_POINTS) -> np.ndarray:
    """Indices ``0, k, 2k, ...`` and ``n - 1`` of a path of ``n`` positions, ``k = ceil(n / max_points)``: at most
    ``max_points + 1`` indices, evenly spaced, the first and the last always kept; all of them when
    ``n <= max_points``."""
    if max_points < 1:
        raise ValueError(f"max_points must be >= 1, got {max_points}")
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    stride = max(1, math.ceil(n / max_points))
    keep = np.arange(0, n, stride, dtype=np.int64)
    return keep if keep[-1] == n - 1 else np.append(keep, n - 1)


# ---------------------------------------------------------------------------------------------------------------------
# The hand in 3-D (mm, the hand's own frame: palm at the origin, fingers hanging along -y, x-y the finger plane)

FINGER_LINKS = ("left proximal", "left distal", "right proximal", "right distal")


def _axis_quaternion(phi: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) that turn +z (a capsule's axis) into the in-plane direction (sin phi, -cos phi, 0):
    a quarter turn about x (+z to -y), then ``phi`` about z."""
    s45 = c45 = math.sqrt(0.5)
    sz, cz = np.sin(phi / 2.0), np.cos(phi / 2.0)
    return np.stack([cz * s45, sz * s45, sz * c45, cz * c45], axis=-1)


def finger_capsules(q: np.ndarray, pivot_x: np.ndarray, l1: np.ndarray, l2: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four finger links (:data:`FINGER_LINKS`) at joint angles ``q`` (T, 4: left proximal, left distal, right
    proximal, right distal; rad, positive closes) as capsules: their start points (T, 4, 3), the quaternions (T, 4, 4)
    turning +z into each link's direction, and their lengths (T, 4), for pivots at (-/+ ``pivot_x``, 0) and link
    lengths ``l1`` / ``l2`` (mm, one per step). The distal ends are the fingertips of ``CompliantHand._tips``."""
    q = np.asarray(q, dtype=np.float64)
    pivot_x, l1, l2 = (np.broadcast_to(np.asarray(v, dtype=np.float64), q.shape[:1]) for v in (pivot_x, l1, l2))
    # Each link's direction angle phi: the left finger turns about +z, the right about -z (hand/build.py).
    phi = np.stack([q[:, 0], q[:, 0] + q[:, 1], -q[:, 2], -(q[:, 2] + q[:, 3])], axis=1)
    lengths = np.stack([l1, l2, l1, l2], axis=1)
    direction = np.stack([np.sin(phi), -np.cos(phi), np.zeros_like(phi)], axis=-1)
    starts = np.zeros(q.shape[:1] + (4, 3))
    starts[:, 0, 0], starts[:, 2, 0] = -pivot_x, pivot_x
    starts[:, 1] = starts[:, 0] + lengths[:, 0, None] * direction[:, 0]
    starts[:, 3] = starts[:, 2] + lengths[:, 2, None] * direction[:, 2]
    return starts, _axis_quaternion(phi), lengths
