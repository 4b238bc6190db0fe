"""The tables a planning run stores beside its plans, rollouts and paths when its execution or planner asks for
them: ``replans`` and ``replan_paths`` (an execution mode that replans) and ``particles`` (a variant that plans over
particles). Each is a schema of tracking/schemas.py; runs without them store none (so their tables, hashes and
reports stay as they were)."""

from __future__ import annotations

import numpy as np

from bench_critic.evaluation.rollouts import Rollout
from bench_critic.planning.planner import Plan
from bench_critic.scenario import Scenario
from bench_critic.tracking.schemas import HAND_POSES, PARTICLES, REPLAN_PATHS, REPLANS, TREE, TableSchema

RECORDED = (HAND_POSES, TREE, REPLANS, REPLAN_PATHS, PARTICLES)
"""The optional tables the recording draws, where a run stores them (``write_recording``'s keyword arguments)."""
LARGE = (PARTICLES.name, REPLAN_PATHS.name)
"""Extra tables stored as parquet only (no CSV copy): a row per particle or per replanned step."""


def uses_particles(sc: Scenario) -> bool:
    """Whether any variant of the scenario plans over particles (``planner.particles``)."""
    cfg = sc.planning
    return any(getattr(cfg.planner_for(v.name), "particles", None) is not None for v in cfg.variants)


def extra_schemas(sc: Scenario) -> tuple[TableSchema, ...]:
    """The tables the scenario's planning run stores beyond the always-present ones."""
    replanning = sc.planning.replans
    return (*((REPLANS, REPLAN_PATHS) if replanning else ()), *((PARTICLES,) if uses_particles(sc) else ()))


def extra_rows(sc: Scenario, ids: dict, plan: Plan, rollouts: list[Rollout]) -> dict[str, list[dict]]:
    """The rows of the cell's extra tables (``extra_schemas``): each rollout's replans, the plans of the replans
    that recorded one (rollouts with detail), and the plan's particles."""
    out: dict[str, list[dict]] = {s.name: [] for s in extra_schemas(sc)}
    if REPLANS.name in out:
        for r in rollouts:
            out[REPLANS.name] += [{**ids, "rollout": r.index, **replan.row()} for replan in r.replans]
            out[REPLAN_PATHS.name] += [{**ids, "rollout": r.index, "replan": replan.index, "step": t,
                                        "x_mm": float(x), "y_mm": float(y)}
                                       for replan in r.replans if replan.path is not None
                                       for t, (x, y) in enumerate(replan.path)]
    if PARTICLES.name in out and plan.particles is not None:
        steps = np.concatenate([[0], np.cumsum(plan.segment_durations)])
        xy = plan.particles[..., :2]
        alive = np.isfinite(xy).all(axis=2)
        out[PARTICLES.name] = [{**ids, "segment": s, "step": int(steps[s]), "particle": i, "x_mm": float(xy[s, i, 0]),
                                "y_mm": float(xy[s, i, 1]), "alive": bool(alive[s, i])}
                               for s in range(len(xy)) for i in range(xy.shape[1])]
    return out

