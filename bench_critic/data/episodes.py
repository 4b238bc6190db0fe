"""One random-action episode on the hand, as a tidy table, and the quasi-static arcs of a hand."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from bench_critic.data.config import DataConfig
from bench_critic.data.policy import random_actions
from bench_critic.hand.config import HandConfig
from bench_critic.hand.hand import CompliantHand, Failure
from bench_critic.hand.observation import observe
from bench_critic.hand.spec import TWO_FINGER_SPEC
from bench_critic.seeding import stream

# The columns follow the spec that every registered hand shares (bench_critic/hand/spec.py).
STATE_NAMES = TWO_FINGER_SPEC.state_names
ACTION_NAMES = TWO_FINGER_SPEC.action_names
NEXT_NAMES = tuple(f"next_{n}" for n in STATE_NAMES)
COLUMNS = ("episode", "step", *STATE_NAMES, *ACTION_NAMES, *NEXT_NAMES, "failure", "fail_label")
FAILURE_KINDS = tuple(f.value for f in Failure)


@dataclass(frozen=True)
class EpisodeTask:
    """Everything a worker needs to produce episode ``index`` (picklable, self-contained)."""

    hand: HandConfig
    data: DataConfig
    seed: int
    index: int


def hand_seed(seed: int) -> np.random.SeedSequence:
    """The manufacturing-variation stream of the scenario's hand (one hand for all of its data)."""
    return stream(seed, "hand")


def run_episode(task: EpisodeTask) -> pd.DataFrame:
    """Reset the hand with episode ``index``'s seed, apply its random actions until failure or the cap.

    Episode i always draws from the streams ("data", i, 0) for the reset and ("data", i, 1) for the
    actions, so its content does not depend on which worker runs it or what ran before. With the hand's
    ``observation`` model on, the table's states are the observed ones (drawn from ("data", i, 2)), as a
    recording of the real hand holds camera readings; the failure and its labels are the hand's, from the
    true trajectory.
    """
    actions = random_actions(task.data.policy, task.data.max_steps,
                             np.random.default_rng(stream(task.seed, "data", task.index, 1)))
    with CompliantHand(task.hand, hand_seed(task.seed)) as hand:
        hand.reset(stream(task.seed, "data", task.index, 0))
        traj = hand.rollout(actions)
    states = traj.states
    if task.hand.observation is not None and task.hand.observation.enabled:
        states = observe(states, task.hand.observation, np.random.default_rng(stream(task.seed, "data", task.index, 2)))
    return episode_table(task.index, states, traj.actions, traj.failure, task.data.failure_label_before)


def episode_table(index: int, states: np.ndarray, actions: np.ndarray, failure: Failure,
                  label_before: int) -> pd.DataFrame:
    """The tidy table of one episode: one row per transition."""
    n = len(actions)
    failures = np.full(n, Failure.NONE.value, dtype=object)
    labels = np.zeros(n, dtype=bool)
    if failure is not Failure.NONE and n > 0:
        failures[-1] = failure.value
        labels[max(0, n - 1 - label_before):] = True
    frame = {"episode": np.full(n, index, dtype=np.int32), "step": np.arange(n, dtype=np.int32)}
    for i, name in enumerate(STATE_NAMES):
        frame[name] = states[:-1, i]
    for i, name in enumerate(ACTION_NAMES):
        frame[name] = actions[:, i]
    for i, name in enumerate(NEXT_NAMES):
        frame[name] = states[1:, i]
    frame["failure"] = pd.Categorical(failures, categories=FAILURE_KINDS)
    frame["fail_label"] = labels
    return pd.DataFrame(frame, columns=list(COLUMNS))


def quasi_static_arcs(hand_config: HandConfig, seed: int, preload_steps=(0, 20, 40),
                      max_steps: int = 400) -> pd.DataFrame:
    """The arcs of one-in/one-out actuation after closing both for each of ``preload_steps`` steps.

    Returns a table (preload, direction, step, x_mm, y_mm, failure) with both directions of each arc.
    """
    rows = []
    with CompliantHand(hand_config, hand_seed(seed)) as hand:
        for preload in preload_steps:
            for direction, action in (("left", (-1.0, 1.0)), ("right", (1.0, -1.0))):
                hand.reset(stream(seed, "arcs", preload))
                if preload:
                    pre = hand.rollout(np.tile((1.0, 1.0), (preload, 1)))
                    if pre.failure is not Failure.NONE:
                        continue
                traj = hand.rollout(np.tile(action, (max_steps, 1)))
                for k, s in enumerate(traj.states):
                    rows.append((preload, direction, k, s[0], s[1], traj.failure.value))
    return pd.DataFrame(rows, columns=["preload", "direction", "step", "x_mm", "y_mm", "failure"])
