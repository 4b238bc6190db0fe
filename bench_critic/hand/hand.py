"""The compliant two-finger hand: tendon + spring torque control every physics step, grasp, step, failure.

Each finger has one actuator that winds an elastic tendon; the tendon tension closes the proximal and
distal joints against their springs:

    T_i = k_t * max(0, r_a a_i - r_1 q_1 - r_2 q_2)
    tau_j = r_j T_i - k_j q_j - c_j dq_j

applied with ``TORQUE_CONTROL`` before every ``stepSimulation`` -- the finger shape is never commanded,
it adapts to contact (the T42's passive adaptation). The state is the object position (x, y) in mm in
the finger plane and the two measured tendon tensions (N), averaged over the end of the control period.
"""

from __future__ import annotations

import contextlib
import enum
import os
import sys
from dataclasses import dataclass

import numpy as np
import pybullet as p
from pybullet_utils import bullet_client

from bench_critic.hand.build import MM, Bodies, build_scene
from bench_critic.hand.config import HandConfig
from bench_critic.hand.params import HandParams, perturb

STATE_DIM = 4
ACTION_DIM = 2
STATE_NAMES = ("x_mm", "y_mm", "load_left_n", "load_right_n")


class Failure(str, enum.Enum):
    """Outcome of one transition."""

    NONE = "none"
    DROP = "drop"
    OVERLOAD = "overload"
    LIMIT = "limit"


class GraspError(RuntimeError):
    """The grasp could not be formed (the parameters leave the object unheld)."""


@dataclass(frozen=True)
class Trajectory:
    """States visited by an open-loop action sequence; ``states[0]`` is the start state."""

    states: np.ndarray  # (T + 1, 4) for T executed steps
    actions: np.ndarray  # (T, 2) the actions executed (the sequence is cut at a failure)
    failure: Failure  # the failure that ended it, or NONE


@contextlib.contextmanager
def _quiet_stdout():
    """Silence file descriptor 1 (C-level prints) for the duration of the block."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured streams without a descriptor
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def check_action(action) -> np.ndarray:
    """Return ``action`` as a float array of shape (2,), or raise ValueError saying what is wrong."""
    a = np.asarray(action, dtype=float)
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"action must have shape ({ACTION_DIM},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a.tolist()}")
    if np.any(np.abs(a) > 1.0):
        raise ValueError(f"action must lie in [-1, 1]^2 (no clipping is done), got {a.tolist()}")
    return a


class CompliantHand:
    """One simulated hand with its own PyBullet client (DIRECT, no GUI, no shared connection).

    Args:
        config: the scenario's ``hand`` section.
        seed: seed of this hand's manufacturing variation (an int or a ``numpy.random.SeedSequence``).
            Two hands built with the same config and seed are identical.
    """

    def __init__(self, config: HandConfig, seed: int | np.random.SeedSequence = 0):
        self.config = config
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        variation = config.variation
        if variation.enabled:
            self.hand_params = perturb(config.params, variation.hand, np.random.default_rng(seq))
        else:
            self.hand_params = config.params
        self.params: HandParams = self.hand_params
        with _quiet_stdout():  # pybullet's C code prints "argv[0]=" on every connect
            self._client = bullet_client.BulletClient(connection_mode=p.DIRECT)
        self._bodies: Bodies | None = None
        self._actuators = np.zeros(2)
        self._failed: Failure | None = None
        self._state = np.zeros(STATE_DIM)
        self._noise_rng = np.random.default_rng(0)
        self._no_contact_steps = np.zeros(2, dtype=int)

    # ------------------------------------------------------------------ public interface
    @property
    def state(self) -> np.ndarray:
        """The current state (x mm, y mm, left load N, right load N)."""
        return self._state.copy()

    @property
    def actuators(self) -> np.ndarray:
        """The current actuator angles (rad)."""
        return self._actuators.copy()

    def reset(self, seed: int | np.random.SeedSequence = 0) -> np.ndarray:
        """Rebuild the world, form the grasp and return the start state.

        ``seed`` drives this rollout's variation (parameter jitter and actuation noise); the same seed
        gives the same start state and, for the same actions, the same trajectory.
        """
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        jitter_seq, noise_seq = seq.spawn(2)
        variation = self.config.variation
        if variation.enabled:
            self.params = perturb(self.hand_params, variation.rollout, np.random.default_rng(jitter_seq))
        else:
            self.params = self.hand_params
        self._noise_rng = np.random.default_rng(noise_seq)
        control = self.config.control
        # A fresh world each reset: no contact cache or solver warm start survives from the last episode,
        # so an episode's outcome depends on its seed alone, whichever worker ran what before.
        limits = self.config.failure
        self._bodies = build_scene(self._client, self.params, control.time_step_s, control.solver_iterations,
                                   (limits.proximal_max_rad, limits.distal_max_rad))
        self._set_gains()
        self._grasp()
        self._failed = None
        self._no_contact_steps[:] = 0
        return self.state

    def step(self, action) -> tuple[np.ndarray, Failure]:
        """Apply ``action`` (gamma in [-1, 1]^2) for one control period; return (next state, failure).

        Each actuator moves by ``gamma_i * unit_angle`` (times 1 + noise), ramped over the substeps.
        """
        gamma = check_action(action)
        if self._bodies is None:
            raise RuntimeError("call reset() before step()")
        if self._failed is not None:
            raise RuntimeError(f"the episode ended in a failure ({self._failed.value}); call reset()")
        control = self.config.control
        limits = self.config.failure
        noise = self.config.variation.action_noise if self.config.variation.enabled else 0.0
        scale = 1.0 + noise * self._noise_rng.standard_normal(2) if noise > 0 else 1.0
        target = self._actuators + gamma * control.unit_angle_rad * scale
        limited = bool(np.any(target < limits.actuator_min_rad) or np.any(target > limits.actuator_max_rad))
        target = np.clip(target, limits.actuator_min_rad, limits.actuator_max_rad)  # the motor stops there
        before = self._state[:2].copy()
        loads = self._run(self._actuators, target, control.substeps, control.load_average_substeps)
        self._actuators = target
        xy = self._object_xy()
        self._state = np.array([xy[0], xy[1], loads[0], loads[1]])
        failure = self._classify(before, limited)
        if failure is not Failure.NONE:
            self._failed = failure
        return self.state, failure

    def rollout(self, actions) -> Trajectory:
        """Step through ``actions`` (T, 2) from the current state, stopping at the first failure."""
        acts = np.asarray(actions, dtype=float)
        if acts.ndim != 2 or acts.shape[1] != ACTION_DIM:
            raise ValueError(f"actions must have shape (T, {ACTION_DIM}), got shape {acts.shape}")
        states = [self.state]
        failure = Failure.NONE
        for t in range(len(acts)):
            s, failure = self.step(acts[t])
            states.append(s)
            if failure is not Failure.NONE:
                acts = acts[: t + 1]
                break
        return Trajectory(states=np.array(states), actions=acts.copy(), failure=failure)

    def joint_angles(self) -> np.ndarray:
        """Finger joint angles (left prox, left dist, right prox, right dist), rad."""
        b = self._require_bodies()
        return np.array([js[0] for js in self._client.getJointStates(b.hand, b.finger_joints)])

    def fingertips_mm(self) -> np.ndarray:
        """Positions (2, 2) of the two fingertips (the distal capsules' end centres), mm."""
        q = self.joint_angles()
        pr = self.params
        tips = []
        for side, (q1, q2) in ((-1.0, q[:2]), (1.0, q[2:])):
            x = side * pr.pivot_x_mm - side * (pr.proximal_length_mm * np.sin(q1)
                                                + pr.distal_length_mm * np.sin(q1 + q2))
            y = -(pr.proximal_length_mm * np.cos(q1) + pr.distal_length_mm * np.cos(q1 + q2))
            tips.append((x, y))
        return np.array(tips)

    def close(self) -> None:
        """Disconnect this hand's physics client."""
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    def __enter__(self) -> "CompliantHand":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ physics
    def _require_bodies(self) -> Bodies:
        if self._bodies is None:
            raise RuntimeError("call reset() first")
        return self._bodies

    def _set_gains(self) -> None:
        pr = self.params
        self._kt = pr.tendon_stiffness_n_per_m
        self._ra = pr.actuator_radius_mm * MM
        # Per joint (left prox, left dist, right prox, right dist): pulley radius, spring, damping.
        self._r = np.array([pr.proximal_pulley_mm, pr.distal_pulley_mm] * 2) * MM
        self._k = np.array([pr.spring_proximal_nm_per_rad, pr.spring_distal_nm_per_rad] * 2)
        self._c = np.array([pr.damping_proximal_nms_per_rad, pr.damping_distal_nms_per_rad] * 2)

    def _run(self, a_from: np.ndarray, a_to: np.ndarray, substeps: int, average_last: int) -> np.ndarray:
        """Ramp the actuators from ``a_from`` to ``a_to`` over ``substeps`` physics steps.

        Returns the tendon tensions averaged over the last ``average_last`` substeps.
        """
        b = self._bodies
        c = self._client
        hand, joints = b.hand, list(b.finger_joints)
        kt, ra, r, k, damp = self._kt, self._ra, self._r, self._k, self._c
        a0l, a0r = float(a_from[0]), float(a_from[1])
        dl, dr = float(a_to[0] - a_from[0]) / substeps, float(a_to[1] - a_from[1]) / substeps
        torque_ctrl = p.TORQUE_CONTROL
        total = np.zeros(2)
        start_avg = substeps - average_last
        for i in range(1, substeps + 1):
            js = c.getJointStates(hand, joints)
            q = (js[0][0], js[1][0], js[2][0], js[3][0])
            dq = (js[0][1], js[1][1], js[2][1], js[3][1])
            tl = kt * max(0.0, ra * (a0l + dl * i) - r[0] * q[0] - r[1] * q[1])
            tr = kt * max(0.0, ra * (a0r + dr * i) - r[2] * q[2] - r[3] * q[3])
            tau = [
                r[0] * tl - k[0] * q[0] - damp[0] * dq[0],
                r[1] * tl - k[1] * q[1] - damp[1] * dq[1],
                r[2] * tr - k[2] * q[2] - damp[2] * dq[2],
                r[3] * tr - k[3] * q[3] - damp[3] * dq[3],
            ]
            c.setJointMotorControlArray(hand, joints, torque_ctrl, forces=tau)
            c.stepSimulation()
            if i > start_avg:
                total[0] += tl
                total[1] += tr
        return total / average_last

    def _object_xy(self) -> np.ndarray:
        b = self._bodies
        js = self._client.getJointStates(b.obj, b.object_joints[:2])
        return np.array([js[0][0], js[1][0]]) / MM

    def _hold_object(self, hold: bool) -> None:
        b = self._bodies
        joints = list(b.object_joints)
        force = 100.0 if hold else 0.0
        self._client.setJointMotorControlArray(b.obj, joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * 3,
                                               forces=[force] * 3)

    def _grasp(self) -> None:
        g = self.config.grasp
        control = self.config.control
        b = self._bodies
        x0, y0 = g.object_start_mm
        self._client.resetJointState(b.obj, b.object_joints[0], x0 * MM)
        self._client.resetJointState(b.obj, b.object_joints[1], y0 * MM)
        self._hold_object(True)
        dt = control.time_step_s
        step = g.close_rate_rad_per_s * dt
        a = np.zeros(2)
        loads = np.zeros(2)
        for _ in range(int(g.max_close_s / dt)):
            closing = loads < g.grasp_load_n
            if not closing.any():
                break
            a_next = a + step * closing
            loads = self._run(a, a_next, 1, 1)
            a = a_next
        else:
            raise GraspError(f"the fingers did not reach the grasp load {g.grasp_load_n} N "
                             f"within {g.max_close_s} s (loads {loads.round(2).tolist()} N)")
        self._run(a, a, int(g.hold_settle_s / dt), 1)
        self._hold_object(False)
        n_settle = int(g.release_settle_s / dt)
        loads = self._run(a, a, n_settle, min(n_settle, control.load_average_substeps))
        self._actuators = a
        xy = self._object_xy()
        self._state = np.array([xy[0], xy[1], loads[0], loads[1]])
        if not all(self._finger_contacts()):
            raise GraspError(f"the object is not held after the grasp settled (state {self._state.round(2)})")

    # ------------------------------------------------------------------ failure rules
    def _finger_contacts(self) -> tuple[bool, bool]:
        b = self._bodies
        links = {cp[3] for cp in self._client.getContactPoints(bodyA=b.hand, bodyB=b.obj)}
        return bool(links & {0, 1}), bool(links & {2, 3})

    def _classify(self, xy_before: np.ndarray, limited: bool) -> Failure:
        f = self.config.failure
        s = self._state
        if not np.all(np.isfinite(s)):
            return Failure.DROP
        if np.any(s[2:] > f.overload_n):
            return Failure.OVERLOAD
        q = self.joint_angles()
        if limited or np.any(q[[0, 2]] > f.proximal_max_rad) or np.any(q[[1, 3]] > f.distal_max_rad):
            return Failure.LIMIT
        # A slip is a fall: a sudden upward snap of the object against the palm is a (hard to predict)
        # transition, not a failure.
        if xy_before[1] - s[1] > f.slip_mm_per_step:
            return Failure.DROP
        if s[1] < self.fingertips_mm()[:, 1].min():  # fell out below both fingertips
            return Failure.DROP
        contacts = np.array(self._finger_contacts())
        self._no_contact_steps = np.where(contacts, 0, self._no_contact_steps + 1)
        if np.any(self._no_contact_steps >= f.contact_loss_steps):
            return Failure.DROP
        return Failure.NONE
