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

WORKSPACE_COLOR: Color = (255, 244, 200)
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
VARIANT_COLOR_NAMES = ("blue", "orange", "green", "red", "purple", "brown", "pink", "grey", "olive", "cyan")
"""What :data:`VARIANT_COLORS` are called in the legend."""
FULL_ROLLOUT_ALPHA = 90
"""Opacity (0-255) of a rollout's static whole line, so its points up to the cursor (opaque) stand out on it."""
TREE_ALPHA = 110
"""Opacity of the planner's tree, drawn under the paths (hidden by default)."""
HAND_SPACING_MM = 200.0
"""The 3-D hands of a goal stand in a grid, this far apart along x (and 1.2 times as far along y)."""

# Radii: negative values are UI points (Rerun's convention: the same on screen at any zoom, so a 2-D panel framed on
# a few millimetres does not blow the markers up), positive ones mm. Draw order: higher is drawn on top.
_LINE_RADIUS = -1.0
_PLAN_RADIUS = -1.3
_ROLLOUT_LINE_RADIUS = -0.6
_TREE_RADIUS = -0.5
_POINT_RADIUS = -1.4
_START_RADIUS = -4.5
_END_RADIUS = -4.5
_DRAW_ORDER = {"workspace": 0.0, "obstacles": 5.0, "tree": 7.0, "goal": 10.0, "full": 15.0, "plan": 20.0,
               "point": 30.0, "end": 35.0}


LEGEND = """\
**2-D panels**, one per variant (mm, y up): **one plan** (the plan with detail) and its rollouts. **Black**: the
planned path; thin lines: its rollouts, coloured by outcome: **blue** success, **red** collision, **orange** drop /
overload / limit, **purple** missed goal; a big dot where each rollout ended (hover for what ended it). The dots up
to the time cursor are where the object was up to `step`. **Grey** obstacles, **magenta** goal and success circles,
**green** start, **pale yellow** the workspace.

**Hidden, one click away**: each variant's other plans and the planner's tree (its cost-to-come, dark = low): the
eye icons under the panel's `seed{s}` entities in the blueprint panel (left).

**hand (3-D)**: one rollout's hand (fingers, palm or pad, the object with a radius marking its rotation), posed at
every step from the joint angles and object pose measured while it ran; the other variants' hands are hidden in
the same view.

**Series** of that hand's plan (the other variants' are hidden in the same views; hover a line for its name):
tendon loads (N) planned by the model and measured in the rollout (darker); the plan's actions (normalized
actuator velocities); the critic's predicted error of each step's segment against the model's actual error over
it from where the rollouts were (mean over rollouts, darker), mm. Left in the variant's colour, right lighter.

**planner** tab: each plan's best cost at each improvement, on the `iteration` timeline (pick it in the time bar).
"""


def legend_text(variants: list[str]) -> str:
    """:data:`LEGEND` and the key of the variants' colours in the series."""
    key = ", ".join(f"{v} **{VARIANT_COLOR_NAMES[i % len(VARIANT_COLOR_NAMES)]}**" for i, v in enumerate(variants))
    return LEGEND + (f"\nVariant colours in the series: {key}.\n" if variants else "")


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
