"""The system spec that data, models, critics and planning read, and the registry of named hands.

A *system* is what the benchmark plans for: a named, versioned simulator with a state and an action of
known names, sizes and units. Everything downstream reads a ``SystemSpec`` instead of constants, and a
scenario picks the system with ``hand.model``. Each registered hand is one design: its spec, its version
(part of every data cache key: bump it whenever a change alters that hand's trajectories) and the
parameter values that distinguish it from the schema's defaults (``bench_critic/hand/config.py`` and
``params.py``, which hold the default hand's values and say why each is what it is).

This module imports neither pybullet nor pydantic models, so the schema and the planner can read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from bench_critic.registry import Registry


@dataclass(frozen=True)
class SystemSpec:
    """Names, sizes and units of a system's state and action."""

    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    action_names: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.state_names) != len(self.state_units):
            raise ValueError("a spec needs one unit per state variable")

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def action_dim(self) -> int:
        return len(self.action_names)


# Both hands observe the same thing: the object's planar position and the two measured tendon tensions,
# acted on by the two actuators' normalized velocities (the paper's 4-D state, 2-D action).
TWO_FINGER_SPEC = SystemSpec(
    state_names=("x_mm", "y_mm", "load_left_n", "load_right_n"),
    state_units=("mm", "mm", "N", "N"),
    action_names=("u_left", "u_right"),
)


# What the simulator reports of a hand beyond its state, to draw it (``CompliantHand.pose`` / ``geometry``).
POSE_NAMES = ("q_left_proximal", "q_left_distal", "q_right_proximal", "q_right_distal", "object_x_mm",
              "object_y_mm", "object_angle_rad", "pad_mm")
"""What ``CompliantHand.pose`` returns: the four finger joint angles (rad, positive closes), the object's
planar pose (its centre in mm, its rotation about the cylinder axis in rad) and the palm pad's travel up from its
rest (mm; 0 for a rigid palm)."""

GEOMETRY_NAMES = ("pivot_x_mm", "proximal_length_mm", "distal_length_mm", "link_radius_mm", "object_radius_mm",
                  "object_length_mm", "palm_pad", "pad_radius_mm", "pad_face_mm", "palm_face_mm",
                  "palm_half_width_mm")
"""What ``CompliantHand.geometry`` returns: the sizes (mm) the scene is built from (``hand/build.py``), as this
rollout's parameters have them (``palm_pad`` 1.0 or 0.0)."""


@dataclass(frozen=True)
class HandModel:
    """One registered hand design."""

    name: str
    version: int
    spec: SystemSpec
    description: str
    # Values that differ from the schema's defaults, as a nested mapping of the ``hand`` section.
    overrides: dict = field(default_factory=dict)


HANDS: Registry[HandModel] = Registry("hand model")
DEFAULT_HAND = "padded"


def register_hand(model: HandModel) -> HandModel:
    """Add a hand design to the registry (a name may be registered once)."""
    return HANDS.register(model.name, model, summary=model.description)


def get_hand(name: str) -> HandModel:
    """The registered hand ``name``, or a ValueError listing the registered ones."""
    return HANDS.get(name)


register_hand(HandModel(
    name="padded",
    version=2,
    spec=TWO_FINGER_SPEC,
    description="T42-scale fingers, a spring-loaded palm pad and viscous drag on the object: smooth, "
                "learnable in-hand motion over a ~60 x 45 mm banana workspace (the default).",
))

# The first hand (HAND_MODEL_VERSION 1): smaller fingers, a rigid palm, no drag. Its precision pinch
# collapses toward the palm in sudden snaps (shared/HAND_NOTES.md): a hard case with contact
# discontinuities that the benchmark keeps. These values reproduce it exactly.
register_hand(HandModel(
    name="rigid-palm",
    version=1,
    spec=TWO_FINGER_SPEC,
    description="The first hand: prototype-scale fingers and a rigid palm; the pinch snaps toward the "
                "palm (contact discontinuities, a hard case).",
    overrides={
        "params": {
            "pivot_x_mm": 30.0,
            "proximal_length_mm": 60.0,
            "distal_length_mm": 45.0,
            "palm_pad": False,
            "object_drag_ns_per_m": 0.0,
        },
        "grasp": {"object_start_mm": [0.0, -80.0]},
    },
))
