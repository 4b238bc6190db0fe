"""Where and what the Rerun recording draws, without logging anything: entity paths and the shapes (mm).

Entity path parts: ``g{goal}``, the plan seed and the rollout index are integers. A variant name is one part, escaped
by Rerun's own :func:`rerun.escape_entity_path_part`: ASCII letters, digits, ``-``, ``_`` and ``.`` (and non-ASCII
letters) are kept as they are, so ``H-CRITIC`` and ``MC-DROPOUT`` stay readable; anything else (``/``, a space, ...)
is backslash-escaped, which is lossless. Use :func:`plan_entity`, :func:`rollout_entity` and :func:`critic_entity`
rather than building paths by hand. The full layout is in :mod:`bench_critic.tracking.recording`.

The shapes are plain numpy arrays of [x, y] positions in mm: circles and obstacles as closed loops, the workspace as
the centres of its occupied cells (:func:`bench_critic.planning.problem.workspace_cell_centres`, the planner's own
computation), a rollout's trail as thinned strips.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from rerun import escape_entity_path_part

from bench_critic.planning.problem import workspace_cell_centres

TRAIL_MAX_POINTS = 32
"""A rollout's trail keeps every ``ceil(steps / TRAIL_MAX_POINTS)``-th position (plus the current one), so a rollout
of n steps costs at most about ``n * (TRAIL_MAX_POINTS + 1)`` trail points rather than ``n**2 / 2``."""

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
