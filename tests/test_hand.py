import hashlib
from pathlib import Path

import numpy as np
import pytest

from bench_critic.data.policy import PolicyConfig, random_actions
from bench_critic.hand.config import HandConfig, VariationConfig
from bench_critic.hand.hand import CompliantHand, Failure
from bench_critic.hand.spec import HANDS

REFERENCE = Path(__file__).parent / "data" / "rigid_palm_v1_reference.npz"
# The padded hand's trajectory (seed 7, reset 11, 1,000 random actions of rng 3: it ends in a limit after 312 steps,
# one actuator clipped at its stop), recorded before the rollout loop was reworked for speed (issue 22): the SHA-256
# of its states' bytes and its last state, exactly.
PADDED_STATES_SHA256 = "25a70fe46260cf9fc20c42ed1b10d5898bb260cbeddb814a71c6e6e66af0ef8a"
PADDED_LAST_STATE = ["-0x1.e2c11127b42aap+4", "-0x1.6cbd6798db9f4p+6", "0x1.361aaa7736022p+0", "0x1.9720e85ccf493p+2"]
# Per design: the narrowest one-in/one-out arc width (mm) its geometry must give.
MIN_ARC_WIDTH = {"padded": 55.0, "rigid-palm": 30.0}


@pytest.fixture(scope="module", params=sorted(HANDS))
def hand(request):
    with CompliantHand(HandConfig.for_model(request.param), seed=0) as h:
        yield h


def roll(hand, action, n, seed=1):
    hand.reset(seed)
    return hand.rollout(np.tile(action, (n, 1)))


def test_grasp_forms_a_stable_hold(hand):
    s = hand.reset(1)
    assert s.shape == (hand.spec.state_dim,)
    start_y = hand.config.grasp.object_start_mm[1]
    assert abs(s[1] - start_y) < 10 and abs(s[0]) < 1.0  # held between the fingertips, centred
    assert 3.0 < s[2] < 7.0 and abs(s[2] - s[3]) < 0.5  # symmetric tendon loads near the grasp load


def test_zero_action_holds_the_grasp_still(hand):
    traj = roll(hand, (0.0, 0.0), 100)
    assert traj.failure is Failure.NONE and len(traj.actions) == 100
    drift = np.abs(traj.states - traj.states[0]).max(axis=0)
    assert drift[0] < 0.05 and drift[1] < 0.05  # mm
    assert drift[2] < 0.05 and drift[3] < 0.05  # N


def test_one_in_one_out_rolls_the_object_along_a_curved_arc(hand):
    right = roll(hand, (1.0, -1.0), 300).states
    left = roll(hand, (-1.0, 1.0), 300).states
    width = right[:, 0].max() - left[:, 0].min()
    assert width > MIN_ARC_WIDTH[hand.config.model]  # tens of mm wide
    assert right[:, 0].max() > 12 and left[:, 0].min() < -12  # both ways, about symmetric
    assert abs(right[:, 0].max() + left[:, 0].min()) < 3.0
    # curved, not straight: the ends of the arc sit well above its bottom
    bottom = min(right[:, 1].min(), left[:, 1].min())
    assert right[-1, 1] - bottom > 10 and left[-1, 1] - bottom > 10
    # the load shifts to the closing finger
    assert right[-1, 2] > right[-1, 3] + 2 and left[-1, 3] > left[-1, 2] + 2


def test_closing_both_moves_toward_the_palm_then_overloads(hand):
    traj = roll(hand, (1.0, 1.0), 400)
    assert traj.failure is Failure.OVERLOAD
    s = traj.states
    assert s[:, 1].max() - s[0, 1] > 5.0  # towards the palm (+y)
    assert s[-1, 2] > 15.0 - 0.5 and s[-1, 3] > 15.0 - 0.5
    assert np.mean(np.diff(s[:, 2] + s[:, 3]) > 0) > 0.8  # the loads build up step by step


def test_opening_both_drops_the_object(hand):
    traj = roll(hand, (-1.0, -1.0), 400)
    assert traj.failure is Failure.DROP
    assert len(traj.actions) < 100
    assert traj.states[-1, 1] < traj.states[0, 1] - 3  # it fell


def test_two_hands_with_the_same_seed_step_in_lockstep():
    actions = random_actions(PolicyConfig(), 150, np.random.default_rng(3))
    with CompliantHand(HandConfig(), seed=7) as a, CompliantHand(HandConfig(), seed=7) as b:
        assert np.array_equal(a.reset(11), b.reset(11))
        for u in actions:
            sa, fa = a.step(u)
            sb, fb = b.step(u)
            assert np.array_equal(sa, sb) and fa is fb
            if fa is not Failure.NONE:
                break


def test_reset_forgets_the_previous_episode():
    actions = random_actions(PolicyConfig(), 80, np.random.default_rng(5))
    with CompliantHand(HandConfig(), seed=7) as a, CompliantHand(HandConfig(), seed=7) as b:
        a.reset(1)
        a.rollout(actions)
        a.reset(2)
        b.reset(2)
        assert np.array_equal(a.rollout(actions).states, b.rollout(actions).states)


def test_different_variation_seeds_give_different_trajectories():
    actions = np.tile((0.6, -0.4), (60, 1))
    with CompliantHand(HandConfig(), seed=1) as a, CompliantHand(HandConfig(), seed=2) as b:
        assert a.hand_params != b.hand_params
        a.reset(5)
        b.reset(5)
        ta, tb = a.rollout(actions), b.rollout(actions)
        n = min(len(ta.states), len(tb.states))
        assert np.abs(ta.states[:n] - tb.states[:n]).max() > 0.1
        # rollout-to-rollout: the same hand with two reset seeds differs as well
        a.reset(6)
        tc = a.rollout(actions)
        n = min(len(ta.states), len(tc.states))
        assert np.abs(ta.states[:n] - tc.states[:n]).max() > 0.01


def test_variation_off_makes_reset_seeds_irrelevant():
    cfg = HandConfig(variation=VariationConfig(enabled=False))
    actions = np.tile((0.5, -0.5), (40, 1))
    with CompliantHand(cfg, seed=1) as a, CompliantHand(cfg, seed=2) as b:
        a.reset(1)
        b.reset(99)
        assert np.array_equal(a.rollout(actions).states, b.rollout(actions).states)


def test_repeated_rollouts_spread_about_a_millimetre_after_hundreds_of_steps(hand):
    spreads = []
    for k in range(12):
        actions = random_actions(PolicyConfig(), 300, np.random.default_rng(100 + k))
        runs = []
        for seed in range(5):
            hand.reset(1000 + seed)
            t = hand.rollout(actions)
            if len(t.actions) == 300:
                runs.append(t.states[:, :2])
        if len(runs) >= 3:
            end = np.stack(runs)[:, 300]
            spreads.append(np.median(np.linalg.norm(end - end.mean(axis=0), axis=1)))
        if len(spreads) >= 4:
            break
    assert len(spreads) >= 2, "too few sequences survived 300 steps to measure the spread"
    assert 0.2 < np.median(spreads) < 5.0


@pytest.mark.parametrize("bad, match", [
    ((0.5,), "shape"),
    ((0.5, 0.2, 0.1), "shape"),
    ((np.nan, 0.0), "finite"),
    ((np.inf, 0.0), "finite"),
    ((1.2, 0.0), r"\[-1, 1\]"),
    ((0.0, -1.0001), r"\[-1, 1\]"),
])
def test_bad_actions_are_rejected_not_clipped(hand, bad, match):
    hand.reset(1)
    before = hand.state, hand.actuators, hand.joint_angles()
    with pytest.raises(ValueError, match=match):
        hand.step(bad)
    after = hand.state, hand.actuators, hand.joint_angles()
    assert all(np.array_equal(x, y) for x, y in zip(before, after, strict=True))


def test_a_bad_row_in_a_rollout_is_refused_before_anything_moves(hand):
    hand.reset(1)
    actions = np.tile((0.5, -0.5), (20, 1))
    actions[12] = (0.5, 1.5)
    before = hand.state, hand.actuators, hand.joint_angles()
    with pytest.raises(ValueError, match=r"actions\[12\]"):
        hand.rollout(actions)
    after = hand.state, hand.actuators, hand.joint_angles()
    assert all(np.array_equal(x, y) for x, y in zip(before, after, strict=True))


def test_one_seed_object_gives_the_same_reset_twice(hand):
    seq = np.random.SeedSequence(42)
    actions = np.tile((0.5, -0.5), (30, 1))
    hand.reset(seq)
    first = hand.rollout(actions).states
    hand.reset(seq)
    assert np.array_equal(hand.rollout(actions).states, first)


def test_step_after_a_failure_or_before_reset_is_an_error():
    with CompliantHand(HandConfig(), seed=0) as h:
        with pytest.raises(RuntimeError, match="reset"):
            h.step((0.0, 0.0))
        h.reset(1)
        traj = h.rollout(np.tile((-1.0, -1.0), (200, 1)))
        assert traj.failure is not Failure.NONE
        with pytest.raises(RuntimeError, match="failure"):
            h.step((0.0, 0.0))


def test_the_rigid_palm_hand_reproduces_its_first_version_bit_for_bit():
    """Recorded with the first hand (HAND_MODEL_VERSION 1, commit 3068019) before the second was added."""
    ref = np.load(REFERENCE)
    actions = random_actions(PolicyConfig(), 200, np.random.default_rng(3))
    with CompliantHand(HandConfig.for_model("rigid-palm"), seed=7) as h:
        h.reset(11)
        traj = h.rollout(actions)
    assert traj.failure.value == str(ref["failure"])
    assert np.array_equal(traj.states, ref["states"])


def test_the_padded_hand_reproduces_its_recorded_trajectory_bit_for_bit():
    actions = random_actions(PolicyConfig(), 1000, np.random.default_rng(3))
    with CompliantHand(HandConfig.for_model("padded"), seed=7) as h:
        h.reset(11)
        traj = h.rollout(actions)
        assert h.actuators.tolist() == [0.0, 1.0909540563822986]
    assert (traj.failure, len(traj.actions), traj.states.shape) == (Failure.LIMIT, 312, (313, 4))
    assert [v.hex() for v in traj.states[-1].tolist()] == PADDED_LAST_STATE
    assert hashlib.sha256(traj.states.tobytes()).hexdigest() == PADDED_STATES_SHA256


def test_stepping_one_action_at_a_time_equals_the_rollout(hand):
    actions = random_actions(PolicyConfig(), 1000, np.random.default_rng(3))
    hand.reset(11)
    traj = hand.rollout(actions)
    assert traj.failure is not Failure.NONE  # the cut at a failure is covered too
    hand.reset(11)
    states = [hand.state]
    for u in traj.actions:
        s, failure = hand.step(u)
        states.append(s)
    assert failure is traj.failure
    assert np.array_equal(np.array(states), traj.states)


def test_a_slow_slide_out_is_a_drop():
    """Opening both fingers slowly: the object slides out below the fingertips and the episode ends in a drop."""
    with CompliantHand(HandConfig(), seed=0) as h:
        h.reset(1)
        traj = h.rollout(np.tile((-0.2, -0.2), (1000, 1)))
    assert traj.failure is Failure.DROP
    steps = np.hypot(*np.diff(traj.states[:, :2], axis=0).T)
    assert steps.max() < 6.0  # no single step falls as far as the fall rule's threshold: another rule fired
    assert traj.states[-1, 1] < traj.states[0, 1] - 5


def test_an_unknown_hand_model_is_refused_with_the_registered_names():
    with pytest.raises(ValueError, match="padded.*rigid-palm"):
        HandConfig(model="three-finger")


def test_a_design_fills_the_fields_a_config_leaves_out():
    rigid = HandConfig.for_model("rigid-palm", grasp={"grasp_load_n": 5.0})
    assert rigid.params.pivot_x_mm == 30.0 and not rigid.params.palm_pad  # the design's values
    assert rigid.grasp.grasp_load_n == 5.0  # the scenario's override
    assert rigid.grasp.object_start_mm == (0.0, -80.0)
    assert HandConfig().params.palm_pad and HandConfig().design.version >= 2


def test_a_design_name_without_its_values_is_refused():
    with pytest.raises(ValueError, match="for_model"):
        HandConfig(model="rigid-palm")  # would be the padded hand's geometry under the rigid hand's name


def test_recorded_poses_are_the_hands_own_and_change_nothing(hand):
    """Recording the pose leaves the trajectory bit for bit as it was; the pose's object centre is the state's, its
    fingertips drawn from the recorded angles and geometry (the recording's capsules) are the hand's own."""
    from bench_critic.hand.spec import GEOMETRY_NAMES, POSE_NAMES
    from bench_critic.tracking.recording_layout import finger_capsules

    actions = np.tile((0.6, -0.4), (40, 1))
    hand.reset(3)
    plain = hand.rollout(actions)
    hand.reset(3)
    posed = hand.rollout(actions, poses=True)
    assert plain.poses is None
    assert np.array_equal(plain.states, posed.states) and plain.failure is posed.failure
    assert posed.poses.shape == (len(posed.states), len(POSE_NAMES))
    i = {name: k for k, name in enumerate(POSE_NAMES)}
    assert np.allclose(posed.poses[:, [i["object_x_mm"], i["object_y_mm"]]], posed.states[:, :2], atol=1e-9)
    geometry = dict(zip(GEOMETRY_NAMES, hand.geometry(), strict=True))
    assert geometry["pivot_x_mm"] == hand.params.pivot_x_mm and geometry["palm_pad"] == float(hand.params.palm_pad)
    if not hand.params.palm_pad:
        assert np.all(posed.poses[:, i["pad_mm"]] == 0.0)
    q = posed.poses[:, :4]
    starts, quats, lengths = finger_capsules(q, geometry["pivot_x_mm"], geometry["proximal_length_mm"],
                                             geometry["distal_length_mm"])
    # A capsule runs along +z turned by its quaternion (x, y, z, w): its axis is the rotation matrix's third column.
    x, y, z, w = (quats[..., j] for j in range(4))
    axis = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    ends = starts + lengths[..., None] * axis
    assert np.allclose(ends[:, 0], starts[:, 1]) and np.allclose(ends[:, 2], starts[:, 3])  # links join at the knees
    assert np.allclose(ends[-1][[1, 3], :2], hand.fingertips_mm(), atol=1e-9)  # the tips, now
    assert np.allclose(ends[..., 2], 0.0)  # in the finger plane
