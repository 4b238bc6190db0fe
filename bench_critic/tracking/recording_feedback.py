"""The recording's entities of execution with feedback and of the particle planner (a sibling of recording.py)::

    /world/g{goal}/{variant}/seed{s}/rollout{k}/replan  on ``step``: LineStrips2D, the plan of the rollout's latest
                                                        replan, logged at the step it was made (each replaces the
                                                        one before; rollouts with detail of a replanning run)
    /world/g{goal}/{variant}/seed{s}/particles          on ``step``: Points2D, the particle planner's particles at
                                                        each of the plan's segment ends, at that segment's last step
                                                        (the living ones; dead ones are not drawn)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import rerun as rr

from bench_critic.tracking.recording_layout import plan_root, rollout_entity
from bench_critic.tracking.recording_style import _DRAW_ORDER, _ROLLOUT_LINE_RADIUS, TIMELINE

REPLAN_COLOR = np.array([0, 150, 136], dtype=np.uint8)  # teal: a plan made on the way
PARTICLE_COLOR = np.array([120, 120, 120, 150], dtype=np.uint8)
_PARTICLE_RADIUS = -1.0


def replan_entity(goal: int, variant: str, plan_seed: int, rollout: int) -> str:
    """The plans a rollout's replans made, each appearing at the step it was made."""
    return f"{rollout_entity(goal, variant, plan_seed, rollout)}/replan"


def particles_entity(goal: int, variant: str, plan_seed: int) -> str:
    """A particle plan's particles at its segment ends."""
    return f"{plan_root(goal, variant, plan_seed)}/particles"


def log_replans(rec: rr.RecordingStream, plan: Any, replans: pd.DataFrame, paths: pd.DataFrame) -> None:
    """Each replan's plan of each rollout with detail (``paths``: the replan_paths rows of ``plan``), on the ``step``
    timeline at the step the rollout had executed when it was made (``replans``: its rows of the replans table)."""
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    at = {(int(r.rollout), int(r.replan)): int(r.step) for r in replans.itertuples(index=False)}
    for (k, j), rows in paths.groupby(["rollout", "replan"], sort=True):
        if (int(k), int(j)) not in at:
            raise ValueError(f"plan {plan.plan_id!r} rollout {k}: replan_paths name replan {j}, which the replans "
                             "table lacks")
        xy = rows.sort_values("step", kind="stable")[["x_mm", "y_mm"]].to_numpy(np.float64)
        rec.set_time(TIMELINE, sequence=at[(int(k), int(j))])
        rec.log(replan_entity(goal, variant, seed, int(k)),
                rr.LineStrips2D([xy], radii=_ROLLOUT_LINE_RADIUS, colors=REPLAN_COLOR, labels=f"replan {j}",
                                show_labels=False, draw_order=_DRAW_ORDER["plan"] - 1.0), strict=True)
    rec.reset_time()


def log_particles(rec: rr.RecordingStream, plan: Any, particles: pd.DataFrame) -> None:
    """The living particles at each segment end of a particle plan, at that segment's step."""
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    alive = particles[particles["alive"]].sort_values(["step", "particle"], kind="stable")
    if not len(alive):
        return
    steps, counts = np.unique(alive["step"].to_numpy(np.int64), return_counts=True)
    rec.send_columns(particles_entity(goal, variant, seed), indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.Points2D.columns(
                         positions=alive[["x_mm", "y_mm"]].to_numpy(np.float64),
                         colors=np.tile(PARTICLE_COLOR, (len(alive), 1)),
                         radii=np.full(len(alive), _PARTICLE_RADIUS, dtype=np.float32)).partition(counts),
                     strict=True)
