"""The built-in execution modes (registered by reference in evaluation/modes.py): open loop and replanning.

``open_loop`` is :func:`~bench_critic.evaluation.rollouts.roll_out`, unchanged. ``replan`` runs each rollout as one
physical trial: the hand is reset once, with the rollout's variation seed (``stream(seed, "rollout", *index, k)``,
as open loop), and every segment continues from where the previous one left it (``CompliantHand.rollout`` steps on
from the current state). Segment by segment (:func:`replanning_rollout`):

1. execute the first ``k`` steps of the current plan (all of it once no replan is left; no more than the steps
   ``max_steps`` leaves);
2. observe the hand's state: the true one, or with the hand's observation model on, the observed one (one reading
   stream per rollout, ``stream(seed, "rollout_observation", *index, k)``, continued across segments);
3. stop at a collision, a failure of the hand, the goal reached (within the success radius: ``outcome_of``'s
   rule), ``max_steps`` executed or no replan left;
4. else plan again from the observed state to the same goal, after the actions executed so far (a history critic sees
   them), warm-started (``warm_start``) with the rest of the plan it replaces, with the variant's planner, cost, critic,
   classifier and model (the trial's ``replanner``) and ``iterations`` node expansions, seeded by ``stream(seed,
   "replan", *index, k, j)`` for replan ``j`` = 1, 2, ...; a replan that finds no plan ends the rollout.

The rollout's positions and states are the whole trial's; its tracking error is measured against the executed
concatenation of its plans' segments (each plan's predicted states over the steps it was executed), and it keeps
a :class:`~bench_critic.evaluation.rollouts.Replan` record of every replan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from bench_critic.data.episodes import hand_seed
from bench_critic.evaluation.modes import OpenLoopConfig, ReplanConfig
from bench_critic.evaluation.rollouts import Replan, Rollout, outcome_of, reached, roll_out, tracking_rmse
from bench_critic.hand.config import HandConfig
from bench_critic.hand.hand import CompliantHand, Failure, Trajectory
from bench_critic.hand.observation import observe
from bench_critic.planning.geometry import obstacle_clearance
from bench_critic.planning.planner import Plan
from bench_critic.planning.problem import Problem
from bench_critic.seeding import stream

Replanner = Callable[..., Plan]
"""``(problem from the observed state, seed, iterations or None[, warm=segments]) -> Plan``: the variant's planner,
built anew; ``warm`` (with ``warm_start``) the rest of the plan it replaces, (segment actions, durations)."""
Observer = Callable[[np.ndarray, np.ndarray | None], np.ndarray]
"""``(true states of a segment, the observed state it continues from or None) -> observed states``."""


class System(Protocol):
    """What a replanning rollout drives: the hand, or a toy with the same ``rollout``, stepping on from where it is."""

    def rollout(self, actions: np.ndarray, poses: bool = False) -> Trajectory: ...


@dataclass(frozen=True)
class Trial:
    """One plan to execute ``count`` times on the scenario's hand (hand seed from ``seed``), its rollouts seeded by
    ``stream_index``; the first ``poses`` record the hand's pose. ``replanner`` plans again (modes that replan)."""

    hand: HandConfig
    seed: int
    plan: Plan
    problem: Problem
    count: int
    stream_index: tuple[int, ...]
    poses: int = 0
    replanner: Replanner | None = None


def open_loop(config: OpenLoopConfig, trial: Trial) -> list[Rollout]:
    """The plan's actions played without feedback: exactly :func:`roll_out`."""
    return roll_out(trial.hand, trial.seed, trial.plan.actions, trial.plan.states, trial.problem, trial.count,
                    trial.stream_index, poses=trial.poses)


def replan(config: ReplanConfig, trial: Trial) -> list[Rollout]:
    """``count`` replanning rollouts of the trial's plan on the hand (the module docstring)."""
    if trial.replanner is None:
        raise ValueError("the replan execution mode needs the variant's planner (Trial.replanner)")
    cfg = trial.hand.observation
    obs = cfg if cfg is not None and cfg.enabled else None
    out = []
    with CompliantHand(trial.hand, hand_seed(trial.seed)) as hand:
        for k in range(trial.count):
            hand.reset(stream(trial.seed, "rollout", *trial.stream_index, k))
            observer = None
            if obs is not None:
                rng = np.random.default_rng(stream(trial.seed, "rollout_observation", *trial.stream_index, k))
                observer = _observer(obs, rng)
            record = k < trial.poses
            r = replanning_rollout(hand, trial.plan, trial.problem, config, trial.replanner,
                                   _seeds(trial.seed, (*trial.stream_index, k)), observer, k, record)
            out.append(replace(r, geometry=hand.geometry()) if record else r)
    return out


def _observer(config: Any, rng: np.random.Generator) -> Observer:
    return lambda states, last: observe(states, config, rng, continues=last)


def _seeds(seed: int, index: tuple[int, ...]) -> Callable[[int], np.random.SeedSequence]:
    return lambda j: stream(seed, "replan", *index, j)


def remaining_segments(plan: Plan, executed: int) -> tuple[np.ndarray, np.ndarray]:
    """The segments of ``plan`` left after its first ``executed`` steps (actions (S, 2), durations (S,)): the one
    under way cut to the steps it has left."""
    ends = np.cumsum(plan.segment_durations)
    i = int(np.searchsorted(ends, executed, side="right"))
    durations = np.asarray(plan.segment_durations[i:], dtype=np.int64).copy()
    if len(durations):
        durations[0] = ends[i] - executed
    return np.asarray(plan.segment_actions[i:], dtype=float).reshape(-1, 2), durations


def replanning_rollout(system: System, plan: Plan, problem: Problem, config: ReplanConfig, replanner: Replanner,
                       seeds: Callable[[int], np.random.SeedSequence], observer: Observer | None = None,
                       index: int = 0, poses: bool = False) -> Rollout:
    """One replanning rollout of the solved ``plan`` on ``system`` from where it is now (the module docstring);
    replan ``j`` is seeded by ``seeds(j)``."""
    current, left, steps, last = plan, config.max_replans, 0, None
    seen_parts, planned_parts, pose_parts, action_parts = [], [], [], []
    replans: list[Replan] = []
    while True:
        n = len(current.actions) if left == 0 else min(config.k, len(current.actions))
        traj = system.rollout(current.actions[:min(n, config.max_steps - steps)], poses=poses)
        seen = traj.states.copy() if observer is None else observer(traj.states, last)
        new = slice(0 if last is None else 1, None)  # a later segment's first state is the last one's end
        seen_parts.append(seen[new])
        planned_parts.append(current.states[:n + 1][new])
        if poses:
            pose_parts.append(traj.poses[new])
        action_parts.append(traj.actions)
        steps, last = steps + len(traj.actions), seen[-1]
        if replans:
            replans[-1] = replace(replans[-1], executed_steps=len(traj.actions))
        if (traj.failure is not Failure.NONE or (obstacle_clearance(problem.obstacles, seen[:, :2]) < 0).any()
                or reached(last[:2], problem) or steps >= config.max_steps or left == 0):
            break
        left -= 1
        j = len(replans) + 1
        posed = problem.from_state(last, np.concatenate(action_parts))
        warm = {"warm": remaining_segments(current, len(traj.actions))} if config.warm_start else {}
        nxt = replanner(posed, seeds(j), config.iterations, **warm)
        replans.append(Replan(j, steps, last.copy(), nxt.status, len(nxt.actions), 0, float(nxt.stats.plan_time_s),
                              int(nxt.stats.iterations), float(nxt.cost), float(nxt.path_length_mm),
                              nxt.states[:, :2].copy() if poses and nxt.solved else None))
        if not nxt.solved:
            break
        current = nxt
    states = np.concatenate(seen_parts)
    xy, tracked = states[:, :2], np.concatenate(planned_parts)
    return Rollout(index, outcome_of(xy, traj.failure, problem), xy, states, tracking_rmse(xy, tracked),
                   float(problem.goal_distance(xy[-1])), np.concatenate(pose_parts) if poses else None, None,
                   tuple(replans), tracked)
