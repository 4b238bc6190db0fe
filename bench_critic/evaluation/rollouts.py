"""Open-loop rollouts of a plan on the simulated hand: success, failure kind, tracking error.

Each rollout starts from a fresh grasp with its own variation seed (parameter jitter and actuation
noise, the hand's ``reset(seed)``) and plays the plan's actions step by step without feedback. Its
outcome is the first of: ``collision`` (the object's centre enters an obstacle -- the obstacles
themselves, without the planner's clearance), ``drop`` / ``overload`` / ``limit`` (the hand's failure),
``missed_goal`` (the path ends farther than the success radius from the goal centre), else ``success``.
The tracking error is the RMSE (mm) between the rollout's and the plan's object positions over the
steps both have (a rollout cut short by a failure is compared over its own steps). With the hand's
``observation`` model on, positions and states are the observed ones (rollout k's draws from
``stream(seed, "rollout_observation", *stream_index, k)``), so that collision, goal and tracking error are
measured as a camera would measure them; the failure is the hand's own, and the poses stay true.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench_critic.data.episodes import hand_seed
from bench_critic.hand.config import HandConfig
from bench_critic.hand.hand import CompliantHand, Failure
from bench_critic.hand.observation import observe
from bench_critic.planning.geometry import obstacle_clearance
from bench_critic.planning.problem import Problem
from bench_critic.seeding import stream


@dataclass(frozen=True)
class Replan:
    """One replan of a rollout (evaluation/execution.py): where and from what it planned, and what came of it."""

    index: int  # 1, 2, ... in the rollout (0 is the plan it started with)
    step: int  # the steps the rollout had executed when it was made
    start: np.ndarray  # (d,) the (observed) state it planned from
    status: str  # its plan's status (PLAN_STATUSES)
    planned_steps: int  # its plan's steps (0 without a plan)
    executed_steps: int  # of those, the steps the hand executed
    plan_time_s: float
    iterations: int
    cost: float
    path_length_mm: float
    path: np.ndarray | None = None  # (T + 1, 2) its plan's predicted positions, where the rollout records detail

    def row(self) -> dict:
        """The replan as a row of the ``replans`` table (tracking/schemas.py), without the plan's ids."""
        loads = self.start[2:4] if len(self.start) >= 4 else (float("nan"), float("nan"))
        return {"replan": self.index, "step": self.step, "start_x_mm": float(self.start[0]),
                "start_y_mm": float(self.start[1]), "start_load_left_n": float(loads[0]),
                "start_load_right_n": float(loads[1]), "status": self.status, "planned_steps": self.planned_steps,
                "executed_steps": self.executed_steps, "plan_time_s": self.plan_time_s,
                "iterations": self.iterations, "cost": self.cost, "path_length_mm": self.path_length_mm}


@dataclass(frozen=True)
class Rollout:
    index: int
    outcome: str
    positions: np.ndarray  # (T' + 1, 2) tracked object positions
    states: np.ndarray  # (T' + 1, d) the hand's full recorded states (positions and loads)
    rmse_mm: float
    final_distance_mm: float
    poses: np.ndarray | None = None  # (T' + 1, len(POSE_NAMES)) the hand's pose per state, where recorded
    geometry: np.ndarray | None = None  # (len(GEOMETRY_NAMES),) the sizes of this rollout's hand, where recorded
    replans: tuple[Replan, ...] = ()  # a replanning rollout's replans, in order
    planned: np.ndarray | None = None  # (T + 1, d) what it tracked when it replanned: each plan's executed steps

    @property
    def success(self) -> bool:
        return self.outcome == "success"


def tracking_rmse(tracked: np.ndarray, planned: np.ndarray) -> float:
    """Position RMSE (mm) over the steps both paths have."""
    n = min(len(tracked), len(planned))
    d = np.asarray(tracked)[:n, :2] - np.asarray(planned)[:n, :2]
    return float(np.sqrt((d**2).sum(axis=1).mean()))


def outcome_of(positions: np.ndarray, failure: Failure, problem: Problem) -> str:
    """The rollout's outcome (see the module docstring) from its tracked positions and the hand's failure."""
    hits = np.flatnonzero(obstacle_clearance(problem.obstacles, positions) < 0.0)
    if len(hits):
        return "collision"  # a failure can only happen at the last step, so a collision before comes first
    if failure is not Failure.NONE:
        return failure.value
    return "success" if reached(positions[-1], problem) else "missed_goal"


def reached(xy: np.ndarray, problem: Problem) -> bool:
    """Whether the position ``xy`` counts as reaching the goal: within its success radius of the goal centre."""
    return bool(problem.goal_distance(xy) <= (problem.success_radius or problem.goal_radius))


def roll_out(hand_config: HandConfig, seed: int, actions: np.ndarray, planned: np.ndarray, problem: Problem,
             count: int, stream_index: tuple[int, ...], poses: int = 0) -> list[Rollout]:
    """``count`` open-loop rollouts of ``actions`` on the scenario's hand (hand seed from ``seed``); rollout
    k resets with ``stream(seed, "rollout", *stream_index, k)``. The first ``poses`` rollouts also record the
    hand's pose at every step and its geometry (what the recording draws the hand from); recording them does not
    change the trajectory."""
    out = []
    obs = hand_config.observation if hand_config.observation is not None and hand_config.observation.enabled else None
    with CompliantHand(hand_config, hand_seed(seed)) as hand:
        for k in range(count):
            hand.reset(stream(seed, "rollout", *stream_index, k))
            record = k < poses
            traj = hand.rollout(actions, poses=record)
            states = traj.states if obs is None else observe(
                traj.states, obs, np.random.default_rng(stream(seed, "rollout_observation", *stream_index, k)))
            xy = states[:, :2]
            out.append(Rollout(k, outcome_of(xy, traj.failure, problem), xy, states,
                               tracking_rmse(xy, planned), float(problem.goal_distance(xy[-1])),
                               traj.poses, hand.geometry() if record else None))
    return out
