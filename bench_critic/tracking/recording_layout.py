"""Where and what the Rerun recording draws, without logging anything: entity paths and the shapes (mm).

Entity path parts: ``g{goal}`` and the plan seed are integers (a plan's rollouts share one entity). A variant name
is one part, escaped by Rerun's own :func:`rerun.escape_entity_path_part`: ASCII letters, digits, ``-``, ``_`` and
``.`` (and non-ASCII letters) are kept as they are, so ``H-CRITIC`` and ``MC-DROPOUT`` stay readable; anything else
(``/``, a space, ...) is backslash-escaped, which is lossless. Use :func:`plan_entity`, :func:`rollouts_entity` and
:func:`critic_entity` rather than building paths by hand. The full layout is in :mod:`bench_critic.tracking.recording`.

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
``n <= STEP_MAX_POINTS``), so what a path costs on the timeline does not grow with its length. A plan's rollouts
are logged together at every ``k``-th of the steps any of them has (same rule) and at each one's last step."""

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


def plan_root(goal: int, variant: str, plan_seed: int) -> str:
    """``/world/g{goal}/{variant}/{plan_seed}``: everything about one plan."""
    return f"{goal_entity(goal)}/{_part(variant)}/{int(plan_seed)}"


def plan_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The entity of a plan's planned path."""
    return f"{plan_root(goal, variant, plan_seed)}/plan"


def rollouts_entity(goal: int, variant: str, plan_seed: int) -> str:
    """The entity of all of a plan's rollouts: one static line and one point per step per rollout."""
    return f"{plan_root(goal, variant, plan_seed)}/rollouts"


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
