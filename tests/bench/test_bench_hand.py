"""Speed of the hand and of collection (``tox -e bench``). Figures go to the README, never into asserts."""

import time

import numpy as np
import pybullet as p
import pytest

from bench_critic.data.store import Collector
from bench_critic.executors import make_executor
from bench_critic.hand.config import HandConfig
from bench_critic.hand.hand import CompliantHand, Failure
from bench_critic.hand.spec import HANDS

pytestmark = pytest.mark.benchmark
STEPS = 200


def _hand_steps(hand, actions):
    hand.reset(0)  # outside the per-step figure: see test_reset_seconds
    start = time.perf_counter()
    for u in actions:
        _, failure = hand.step(u)
        assert failure is Failure.NONE
    return time.perf_counter() - start


def _record_torques(hand, actions, monkeypatch):
    """The torques hand.step sends at every physics step of ``actions`` (recorded once, untimed)."""
    recorded = []
    original = p.setJointMotorControlArray

    def recorder(*args, **kwargs):
        recorded.append(tuple(kwargs["forces"]))
        return original(*args, **kwargs)

    hand.reset(0)
    with monkeypatch.context() as m:
        m.setattr(p, "setJointMotorControlArray", recorder)
        for u in actions:
            hand.step(u)
    return recorded


def _bare_loop(hand, torques):
    """The same model, substeps and motion with nothing but physics: replay the recorded torques
    (Bullet clears applied torques every step, so they are re-sent) and stepSimulation."""
    cid, b = hand._client._client, hand._bodies
    joints = list(b.finger_joints) + ([b.pad_joint] if b.pad_joint is not None else [])
    set_control, step_sim, torque_ctrl = p.setJointMotorControlArray, p.stepSimulation, p.TORQUE_CONTROL
    for tau in torques:
        set_control(b.hand, joints, torque_ctrl, forces=tau, physicsClientId=cid)
        step_sim(cid)  # the call form hand._run uses (positional: no keyword parsing), so neither loop is handicapped


@pytest.mark.parametrize("model", sorted(HANDS))
def test_hand_transitions_per_second_vs_bare_stepsimulation(benchmark, monkeypatch, model):
    hand = CompliantHand(HandConfig.for_model(model), seed=0)
    # A slow roll to and fro that keeps the grasp for all STEPS (no reset inside the timing).
    t = np.arange(STEPS)
    actions = np.stack([0.6 * np.sin(t / 25), -0.6 * np.sin(t / 25) + 0.1 * np.cos(t / 40)], axis=1)
    torques = _record_torques(hand, actions, monkeypatch)
    assert len(torques) == STEPS * hand.config.control.substeps
    end_state = hand.state
    step_times, bare_times = [], []

    def bare_round():
        hand.reset(0)
        t = time.perf_counter()
        _bare_loop(hand, torques)
        bare_times.append(time.perf_counter() - t)
        # the replay reproduces the same motion, so both loops did the same physics
        np.testing.assert_allclose(hand._object_xy(), end_state[:2], atol=1e-6)

    # A bare round before each timed round of hand.step (pedantic's untimed setup): the two loops alternate, so a
    # change of load on a shared machine weighs on both sides of the ratio alike.
    benchmark.pedantic(lambda: step_times.append(_hand_steps(hand, actions)), setup=bare_round, rounds=5,
                       iterations=1)
    wrapped = STEPS / float(np.median(step_times))
    bare = STEPS / float(np.median(bare_times))
    benchmark.extra_info.update(hand=model, transitions_per_s=round(wrapped, 1), bare_transitions_per_s=round(bare, 1),
                                ratio_to_bare=round(wrapped / bare, 3))
    print(f"\n{model} hand.step: {wrapped:.0f} transitions/s; bare stepSimulation loop: {bare:.0f}/s; "
          f"ratio {wrapped / bare:.3f}")
    hand.close()


def test_reset_seconds(benchmark):
    hand = CompliantHand(HandConfig(), seed=0)
    seeds = iter(range(10_000))
    benchmark.pedantic(lambda: hand.reset(next(seeds)), rounds=10, iterations=1)
    hand.close()


@pytest.mark.parametrize("workers", [1, 2])
def test_collection_throughput(benchmark, quick_scenario, tmp_path_factory, workers):
    sc = quick_scenario.model_copy(update={"data": quick_scenario.data.model_copy(update={"episodes": 8})})
    result = {}

    def collect():
        executor = make_executor("local", workers)
        try:
            col = Collector(sc, tmp_path_factory.mktemp(f"w{workers}"), executor)
            col.collect()
        finally:
            executor.close()
        result.update(col.stats)

    benchmark.pedantic(collect, rounds=2, iterations=1)
    rate = result["transitions_run"] / result["seconds"]
    benchmark.extra_info.update(workers=workers, transitions_per_s=round(rate, 1))
    print(f"\ncollection with {workers} worker(s): {rate:.0f} transitions/s (episodes incl. reset)")
