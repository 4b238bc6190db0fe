"""The recording's look, without logging anything: timelines, the size limit, colours, radii, draw order, legend.

Shared by :mod:`bench_critic.tracking.recording` (which writes the file, and documents the layout) and its sibling
modules (``recording_blueprint``, ``recording_hand``, ``recording_read``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

TIMELINE = "step"
"""The sequence timeline that plans, rollouts, the hand and the series along a plan are logged on."""

ITERATION_TIMELINE = "iteration"
"""The sequence timeline of the planner's best cost (node expansions)."""

COMMIT_LIMIT_BYTES = 20 * 2**20
"""A planning result commits its recording when it is at most this big (bytes)."""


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
