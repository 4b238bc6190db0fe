"""The compliant two-finger hand: tendon + spring torque control every physics step, grasp, step, failure.

Each finger has one actuator that winds an elastic tendon; the tendon tension closes the proximal and
distal joints against their springs:

    T_i = k_t * max(0, r_a a_i - r_1 q_1 - r_2 q_2)
    tau_j = r_j T_i - k_j q_j - c_j dq_j

applied with ``TORQUE_CONTROL`` before every ``stepSimulation`` -- the finger shape is never commanded,
it adapts to contact (the T42's passive adaptation). A palm pad, where the design has one, is pushed
down by its spring in the same call: f = -(f_0 + k_p s) - c_p ds for travel s above its rest. The state
is the object position (x, y) in mm in the finger plane and the two measured tendon tensions (N),
averaged over the end of the control period.
"""

from __future__ import annotations

import enum
import math
import sys
from dataclasses import dataclass

import numpy as np

from bench_critic.hand.build import MM, Bodies, build_scene
from bench_critic.hand.bullet import bullet_client, quiet
from bench_critic.hand.bullet import pybullet as p
from bench_critic.hand.config import HandConfig
from bench_critic.hand.errors import GraspError
from bench_critic.hand.params import HandParams, perturb
from bench_critic.hand.spec import GEOMETRY_NAMES, TWO_FINGER_SPEC
from bench_critic.seeding import child_seed

# Every registered hand design observes and acts through this spec (``bench_critic/hand/spec.py``); each
# design's version, bumped whenever a change alters its trajectories, is part of every data cache key.
STATE_DIM = TWO_FINGER_SPEC.state_dim
ACTION_DIM = TWO_FINGER_SPEC.action_dim


class Failure(enum.StrEnum):
    """Outcome of one transition."""

    NONE = "none"
    DROP = "drop"
    OVERLOAD = "overload"
    LIMIT = "limit"


@dataclass(frozen=True)
class Trajectory:
    """States visited by an open-loop action sequence; ``states[0]`` is the start state."""

    states: np.ndarray  # (T + 1, 4) for T executed steps
    actions: np.ndarray  # (T, 2) the actions executed (the sequence is cut at a failure)
    failure: Failure  # the failure that ended it, or NONE
    poses: np.ndarray | None = None  # (T + 1, len(POSE_NAMES)) the hand's pose at each state, when asked for


def check_action(action) -> np.ndarray:
    """Return ``action`` as a float array of shape (2,), or raise ValueError saying what is wrong."""
    a = np.asarray(action, dtype=float)
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"action must have shape ({ACTION_DIM},), got shape {a.shape}")
    # On plain floats: this runs once per step (and per row of a rollout), where numpy's reductions cost more.
    values = a.tolist()
    if not all(-1.0 <= v <= 1.0 for v in values):  # a NaN fails this too
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"action must be finite, got {values}")
        raise ValueError(f"action must lie in [-1, 1]^2 (no clipping is done), got {values}")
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
        self.spec = config.spec
        if (self.spec.state_dim, self.spec.action_dim) != (STATE_DIM, ACTION_DIM):
            raise ValueError(f"hand model {config.model!r}: this simulator drives {STATE_DIM}-D states and "
                             f"{ACTION_DIM}-D actions, the spec says {self.spec.state_dim} and {self.spec.action_dim}")
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        variation = config.variation
        if variation.enabled:
            self.hand_params = perturb(config.params, variation.hand, np.random.default_rng(seq))
        else:
            self.hand_params = config.params
        self.params: HandParams = self.hand_params
        with quiet(sys.stdout):  # pybullet's C code prints "argv[0]=" on every connect
            self._client = bullet_client.BulletClient(connection_mode=p.DIRECT)
        self._bodies: Bodies | None = None
        self._actuators = np.zeros(2)
        self._failed: Failure | None = None
        self._state = np.zeros(STATE_DIM)
        self._noise_rng = np.random.default_rng(0)
        self._no_contact = [0, 0]  # control steps each finger has been out of contact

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
        jitter_seq, noise_seq = (child_seed(seed, k) for k in (0, 1))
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
        self._bodies = None  # until the grasp has formed, step() refuses to run
        bodies = build_scene(self._client, self.params, control.time_step_s, control.solver_iterations,
                             (limits.proximal_max_rad, limits.distal_max_rad))
        self._set_gains()
        self._grasp(bodies)
        self._bodies = bodies
        self._failed = None
        self._no_contact = [0, 0]
        return self.state

    def step(self, action) -> tuple[np.ndarray, Failure]:
        """Apply ``action`` (gamma in [-1, 1]^2) for one control period; return (next state, failure).

        Each actuator moves by ``gamma_i * unit_angle`` (times 1 + noise), ramped over the substeps.
        """
        gamma = check_action(action)
        failure = self._advance(gamma)
        return self.state, failure

    def rollout(self, actions, poses: bool = False) -> Trajectory:
        """Step through ``actions`` (T, 2) from the current state, stopping at the first failure; with ``poses``,
        the trajectory carries the hand's :meth:`pose` at every state (read after each step, nothing re-run)."""
        acts = np.asarray(actions, dtype=float)
        if acts.ndim != 2 or acts.shape[1] != ACTION_DIM:
            raise ValueError(f"actions must have shape (T, {ACTION_DIM}), got shape {acts.shape}")
        for t, row in enumerate(acts):  # all rows before the first step: a bad row moves nothing
            try:
                check_action(row)
            except ValueError as err:
                raise ValueError(f"actions[{t}]: {err}") from None
        # The rows are checked once, above: each step goes straight to the physics and writes its state in place.
        states = np.empty((len(acts) + 1, STATE_DIM))
        states[0] = self._state
        recorded = [self.pose()] if poses else None
        failure = Failure.NONE
        for t in range(len(acts)):
            failure = self._advance(acts[t])
            states[t + 1] = self._state
            if recorded is not None:
                recorded.append(self.pose())
            if failure is not Failure.NONE:
                acts = acts[: t + 1]
                states = states[: t + 2].copy()
                break
        return Trajectory(states=states, actions=acts.copy(), failure=failure,
                          poses=None if recorded is None else np.array(recorded))

    def pose(self) -> np.ndarray:
        """The hand's configuration now, as :data:`POSE_NAMES` says: enough to draw it (with :meth:`geometry`)."""
        b = self._require_bodies()
        cid = self._client._client
        obj = p.getJointStates(b.obj, b.object_joints, cid)
        pad = p.getJointState(b.hand, b.pad_joint, cid)[0] / MM if b.pad_joint is not None else 0.0
        return np.array([*self.joint_angles(), obj[0][0] / MM, obj[1][0] / MM, obj[2][0], pad])

    def geometry(self) -> np.ndarray:
        """The sizes of this rollout's hand, as :data:`GEOMETRY_NAMES` says (its parameters, jitter included)."""
        pr = self.params
        return np.array([float(getattr(pr, name)) for name in GEOMETRY_NAMES])

    def joint_angles(self) -> np.ndarray:
        """Finger joint angles (left prox, left dist, right prox, right dist), rad."""
        b = self._require_bodies()
        states = p.getJointStates(b.hand, b.finger_joints, self._client._client)
        return np.array([js[0] for js in states])

    def fingertips_mm(self) -> np.ndarray:
        """Positions (2, 2) of the two fingertips (the distal capsules' end centres), mm."""
        return np.array(self._tips(self.joint_angles()))

    def _tips(self, q) -> list[tuple[float, float]]:
        """Fingertip (x, y) in mm for joint angles q = (left prox, left dist, right prox, right dist)."""
        pivot_x, l1, l2 = self._geometry_mm
        tips = []
        for side, q1, q2 in ((-1.0, q[0], q[1]), (1.0, q[2], q[3])):
            x = side * (pivot_x - l1 * math.sin(q1) - l2 * math.sin(q1 + q2))
            tips.append((x, -(l1 * math.cos(q1) + l2 * math.cos(q1 + q2))))
        return tips

    def close(self) -> None:
        """Disconnect this hand's physics client."""
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    def __enter__(self) -> CompliantHand:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ physics
    def _require_bodies(self) -> Bodies:
        if self._bodies is None:
            raise RuntimeError("call reset() first")
        return self._bodies

    def _advance(self, gamma: np.ndarray) -> Failure:
        """One control period of the checked action ``gamma``: ramp, read the new state, classify it."""
        if self._bodies is None:
            raise RuntimeError("call reset() before step()")
        if self._failed is not None:
            raise RuntimeError(f"the episode ended in a failure ({self._failed.value}); call reset()")
        control = self.config.control
        limits = self.config.failure
        noise = self.config.variation.action_noise if self.config.variation.enabled else 0.0
        # Plain floats, elementwise in numpy's order (scale = 1 + noise * n, a + (gamma * unit) * scale): the same
        # IEEE operations, so the same values, without numpy's per-call cost on two-element arrays.
        s0 = s1 = 1.0
        if noise > 0:
            n0, n1 = self._noise_rng.standard_normal(2).tolist()
            s0, s1 = 1.0 + noise * n0, 1.0 + noise * n1
        unit = control.unit_angle_rad
        g0, g1 = gamma.tolist()
        a0, a1 = self._actuators.tolist()
        t0, t1 = a0 + g0 * unit * s0, a1 + g1 * unit * s1
        lo, hi = limits.actuator_min_rad, limits.actuator_max_rad
        limited = t0 < lo or t1 < lo or t0 > hi or t1 > hi
        # The motor stops there; np.clip's result exactly (a value inside the range, -0.0 too, is kept as is).
        t0 = lo if t0 < lo else hi if t0 > hi else t0
        t1 = lo if t1 < lo else hi if t1 > hi else t1
        y_before = float(self._state[1])
        load_l, load_r = self._run((a0, a1), (t0, t1), control.substeps, control.load_average_substeps)
        self._actuators = np.array([t0, t1])
        x, y = self._object_xy_floats()
        self._state = np.array([x, y, load_l, load_r])
        failure = self._classify(x, y, load_l, load_r, y_before, limited)
        if failure is not Failure.NONE:
            self._failed = failure
        return failure

    def _set_gains(self) -> None:
        # Plain Python floats throughout: with variation the parameters are numpy scalars, whose arithmetic in the
        # per-substep torque law costs several times a float's (the same IEEE double operations: the same values).
        pr = self.params
        kt = float(pr.tendon_stiffness_n_per_m)
        ra = float(pr.actuator_radius_mm) * MM
        # Per joint (left prox, left dist, right prox, right dist): pulley radius, spring, damping.
        self._r = (float(pr.proximal_pulley_mm) * MM, float(pr.distal_pulley_mm) * MM) * 2
        self._k = (float(pr.spring_proximal_nm_per_rad), float(pr.spring_distal_nm_per_rad)) * 2
        self._c = (float(pr.damping_proximal_nms_per_rad), float(pr.damping_distal_nms_per_rad)) * 2
        self._pad = (float(pr.pad_preload_n), float(pr.pad_stiffness_n_per_m), float(pr.pad_damping_ns_per_m))
        # T = kt * (ra * a - r_p q_p - r_d q_d), folded once per reset: kt * ra and kt * r_j.
        self._kt_ra = kt * ra
        self._kt_r = tuple(kt * r for r in self._r)
        self._geometry_mm = (float(pr.pivot_x_mm), float(pr.proximal_length_mm), float(pr.distal_length_mm))

    def _run(self, a_from, a_to, substeps: int, average_last: int) -> tuple[float, float]:
        """Ramp the actuators from ``a_from`` to ``a_to`` over ``substeps`` physics steps.

        Returns the tendon tensions averaged over the last ``average_last`` substeps.
        """
        b = self._bodies
        # Raw pybullet calls on this hand's own client id: BulletClient builds a functools.partial on
        # every attribute access, which costs more than the arithmetic of the torque law.
        cid = self._client._client
        get_states, set_control, step_sim = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
        hand = b.hand
        pad = b.pad_joint is not None
        joints = [*b.finger_joints, b.pad_joint] if pad else list(b.finger_joints)
        f0, kp, cp = self._pad
        r0, r1, r2, r3 = self._r
        k0, k1, k2, k3 = self._k
        c0, c1, c2, c3 = self._c
        b0, b1, b2, b3 = self._kt_r
        kt_ra = self._kt_ra
        # T = kt * (ra * a - r_p q_p - r_d q_d) with a ramped linearly.
        base_l, base_r = kt_ra * float(a_from[0]), kt_ra * float(a_from[1])
        ramp_l = kt_ra * float(a_to[0] - a_from[0]) / substeps
        ramp_r = kt_ra * float(a_to[1] - a_from[1]) / substeps
        torque_ctrl = p.TORQUE_CONTROL
        sum_l = sum_r = 0.0
        start_avg = substeps - average_last
        s_pad = v_pad = 0.0
        for i in range(1, substeps + 1):
            # One read of all driven joints per physics step (a pad's slider last): the law needs q and dq now.
            js = get_states(hand, joints, cid)
            if pad:
                (q0, v0, _, _), (q1, v1, _, _), (q2, v2, _, _), (q3, v3, _, _), (s_pad, v_pad, _, _) = js
            else:
                (q0, v0, _, _), (q1, v1, _, _), (q2, v2, _, _), (q3, v3, _, _) = js
            tl = base_l + ramp_l * i - b0 * q0 - b1 * q1
            tr = base_r + ramp_r * i - b2 * q2 - b3 * q3
            if tl < 0.0:  # a tendon pulls, never pushes
                tl = 0.0
            if tr < 0.0:
                tr = 0.0
            if pad:
                forces = (r0 * tl - k0 * q0 - c0 * v0, r1 * tl - k1 * q1 - c1 * v1,
                          r2 * tr - k2 * q2 - c2 * v2, r3 * tr - k3 * q3 - c3 * v3,
                          -f0 - kp * s_pad - cp * v_pad)
            else:
                forces = (r0 * tl - k0 * q0 - c0 * v0, r1 * tl - k1 * q1 - c1 * v1,
                          r2 * tr - k2 * q2 - c2 * v2, r3 * tr - k3 * q3 - c3 * v3)
            set_control(hand, joints, torque_ctrl, forces=forces, physicsClientId=cid)
            step_sim(cid)
            if i > start_avg:
                sum_l += tl
                sum_r += tr
        return sum_l / average_last, sum_r / average_last

    def _object_xy_floats(self) -> tuple[float, float]:
        b = self._bodies
        (x, _, _, _), (y, _, _, _) = p.getJointStates(b.obj, b.object_joints[:2], self._client._client)
        return x / MM, y / MM

    def _object_xy(self) -> np.ndarray:
        return np.array(self._object_xy_floats())

    def _hold_object(self, hold: bool) -> None:
        b = self._bodies
        joints = list(b.object_joints)
        force = 100.0 if hold else 0.0
        self._client.setJointMotorControlArray(b.obj, joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * 3,
                                               forces=[force] * 3)

    def _grasp(self, b: Bodies) -> None:
        self._bodies = b
        try:
            self._form_grasp(b)
        except BaseException:
            self._bodies = None
            raise

    def _form_grasp(self, b: Bodies) -> None:
        g = self.config.grasp
        control = self.config.control
        x0, y0 = g.object_start_mm
        self._client.resetJointState(b.obj, b.object_joints[0], x0 * MM)
        self._client.resetJointState(b.obj, b.object_joints[1], y0 * MM)
        self._hold_object(True)
        dt = control.time_step_s
        chunk = 10  # physics steps between checks of load and contact
        step = g.close_rate_rad_per_s * dt * chunk
        a = np.zeros(2)
        loads = np.zeros(2)
        for _ in range(int(g.max_close_s / (dt * chunk))):
            # A finger closes until it touches the object *and* its tendon carries the grasp load (a
            # fast-closing, well-damped finger builds tension before it arrives).
            closing = (loads < g.grasp_load_n) | ~np.array(self._finger_contacts())
            if not closing.any():
                break
            a_next = a + step * closing
            loads = np.array(self._run(a, a_next, chunk, 1))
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
        links = {cp[3] for cp in p.getContactPoints(b.hand, b.obj, physicsClientId=self._client._client)}
        return bool(links & {0, 1}), bool(links & {2, 3})

    def _classify(self, x: float, y: float, load_l: float, load_r: float, y_before: float, limited: bool) -> Failure:
        # Plain floats: this runs every control step, where numpy's per-call overhead would dominate.
        f = self.config.failure
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(load_l) and math.isfinite(load_r)):
            return Failure.DROP
        if load_l > f.overload_n or load_r > f.overload_n:
            return Failure.OVERLOAD
        b = self._bodies
        q = [js[0] for js in p.getJointStates(b.hand, b.finger_joints, self._client._client)]
        # The joints' stops sit at these limits, so "at the limit" means within a hair of the stop.
        margin = 0.01
        if (limited or max(q[0], q[2]) > f.proximal_max_rad - margin
                or max(q[1], q[3]) > f.distal_max_rad - margin):
            return Failure.LIMIT
        # A slip is a fall: a sudden upward snap of the object against the palm is a (hard to predict)
        # transition, not a failure.
        if y_before - y > f.slip_mm_per_step:
            return Failure.DROP
        if y < min(tip[1] for tip in self._tips(q)):  # fell out below both fingertips
            return Failure.DROP
        left, right = self._finger_contacts()
        self._no_contact[0] = 0 if left else self._no_contact[0] + 1
        self._no_contact[1] = 0 if right else self._no_contact[1] + 1
        if max(self._no_contact) >= f.contact_loss_steps:
            return Failure.DROP
        return Failure.NONE
