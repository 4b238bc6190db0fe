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
class Rollout:
    index: int
    outcome: str
    positions: np.ndarray  # (T' + 1, 2) tracked object positions
    states: np.ndarray  # (T' + 1, d) the hand's full recorded states (positions and loads)
    rmse_mm: float
    final_distance_mm: float
    poses: np.ndarray | None = None  # (T' + 1, len(POSE_NAMES)) the hand's pose per state, where recorded
    geometry: np.ndarray | None = None  # (len(GEOMETRY_NAMES),) the sizes of this rollout's hand, where recorded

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
    radius = problem.success_radius or problem.goal_radius
    return "success" if problem.goal_distance(positions[-1]) <= radius else "missed_goal"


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
