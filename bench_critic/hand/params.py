"""Physical parameters of the compliant hand, their variation ranges, and sampling one hand from them.

Nominal values follow the PyBullet prototype in ``shared/HAND_NOTES.md`` (itself scaled from the authors'
Gazebo model of the Yale OpenHand Model T42); each value says why it is what it is.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from bench_critic.config_base import Fraction, PositiveFloat, Strict


class HandParams(Strict):
    """The physical parameters of one hand (SI units unless the name says otherwise)."""

    # Geometry at the Yale T42's scale: capsule fingers of 7 mm radius hanging from pivots 70 mm apart,
    # 75 mm proximal and 55 mm distal links (the T42's phalanges are ~62 / 48 mm plus the base offset).
    # At this scale one-in/one-out arcs are ~62 mm wide (HAND_NOTES, last section); the prototype's
    # 60 / 45 mm fingers at +-30 mm (the ``rigid-palm`` hand) gave ~38 mm. A 25 mm cylinder fits between
    # them with room to roll.
    pivot_x_mm: PositiveFloat = 35.0
    proximal_length_mm: PositiveFloat = 75.0
    distal_length_mm: PositiveFloat = 55.0
    link_radius_mm: PositiveFloat = 7.0
    object_radius_mm: PositiveFloat = 12.5
    object_length_mm: PositiveFloat = 30.0
    # The rigid palm (used when ``palm_pad`` is off): its lower face (y, negative: below the pivots) and
    # half width. Closing both fingers squeezes the object ~15 mm up against it, where the loads build to
    # an overload; it is narrow enough to leave the sideways arcs alone.
    palm_face_mm: Annotated[float, Field(lt=0)] = -52.0
    palm_half_width_mm: PositiveFloat = 8.0
    # The compliant palm pad (the default). Without it the pinch of two distal links below the object's
    # equator is unstable: the opening finger's contact reaches friction/normal = 1, slides, and the
    # object is pulled up until the rigid palm stops it -- 2.96 % of steps jump > 1 mm and carry 86 % of
    # the squared motion (HAND_NOTES). A spring-loaded pad turns that pull-in into a continuous,
    # spring-balanced equilibrium: a cylinder (axis along z) on a prismatic joint along y, resting on its
    # lower stop with its lowest face where it touches the object at the grasp (grasp start y + object
    # radius), pushed down by a preload plus a linear spring over its travel.
    palm_pad: bool = True
    pad_radius_mm: PositiveFloat = 30.0
    pad_face_mm: Annotated[float, Field(lt=0)] = -87.5
    pad_travel_mm: PositiveFloat = 20.0
    pad_mass_kg: PositiveFloat = 0.005
    # 0.02 N keeps it on its stop against its own inertia. Stiffness, measured on 100 random episodes
    # (seed 0, cap 1,000; drag 35): 150 N/m -> workspace 57 x 35 mm; 75 N/m -> 59 x 43 mm, 0.065 % of
    # steps > 1 mm; 40 N/m (30 mm travel) -> 59 x 52 mm but 0.09 % > 1 mm and a 1.75 mm largest step.
    # 75 N/m (1.5 N over the travel, below the tendon loads) lets the object rise along the palm far
    # enough for a tall banana and still centres it.
    pad_preload_n: Annotated[float, Field(ge=0)] = 0.02
    pad_stiffness_n_per_m: PositiveFloat = 75.0
    pad_damping_ns_per_m: Annotated[float, Field(ge=0)] = 0.5
    # Low pad friction (Bullet multiplies it by the object's 1.0): the pad centres the object without
    # holding it, so rolling between the fingers stays the fingers' doing.
    pad_friction: PositiveFloat = 0.1
    # Viscous drag on the object's planar motion (N s/m, Bullet's jointDamping on its x and y sliders):
    # a quasi-static regulariser in the spirit of the Gazebo model's heavy joint damping (d = 6 against
    # springs of 7). Measured with the 150 N/m pad on 100 random episodes: 20 N s/m leaves 0.13 % of steps
    # above 1 mm (max 1.47 mm, slides down the outer margin at low load); 35 N/m none (max 0.95 mm), with
    # the same workspace and throughput. Bullet applies it explicitly, stable below ~60 N s/m for a 30 g
    # object at 1 ms steps (HAND_NOTES). 0 = no drag.
    object_drag_ns_per_m: Annotated[float, Field(ge=0, le=60)] = 35.0
    # Lower stop of the proximal joints (rad, negative = bent outwards). A flexure-jointed T42 finger
    # yields outwards a little; with a hard stop at 0 the distal pinch self-locks (friction 1.0 exceeds
    # the wedge angle's tangent) and closing both never moves the object. Distal joints stop at 0.
    proximal_backlash_rad: Annotated[float, Field(le=0)] = -0.2
    # Masses: light 3D-printed links (prototype), a 30 g cylinder.
    proximal_mass_kg: PositiveFloat = 0.012
    distal_mass_kg: PositiveFloat = 0.008
    object_mass_kg: PositiveFloat = 0.030
    # Bullet multiplies the two bodies' coefficients: 1.0 x 1.0 is close to the Gazebo model's 1.16.
    finger_friction: PositiveFloat = 1.0
    object_friction: PositiveFloat = 1.0
    # Joint springs open the finger, the tendon closes it; the distal spring is softer so that the
    # distal link wraps the object after the proximal one is blocked (the T42's passive adaptation).
    spring_proximal_nm_per_rad: PositiveFloat = 0.05
    spring_distal_nm_per_rad: PositiveFloat = 0.03
    damping_proximal_nms_per_rad: PositiveFloat = 2e-3
    damping_distal_nms_per_rad: PositiveFloat = 1e-3
    # Elastic tendon T = k_t * max(0, r_a a - r_1 q_1 - r_2 q_2): stiff against the springs, so a
    # free finger follows its actuator and a blocked one builds tension (the measured load).
    tendon_stiffness_n_per_m: PositiveFloat = 1500.0
    actuator_radius_mm: PositiveFloat = 10.0
    proximal_pulley_mm: PositiveFloat = 10.0
    distal_pulley_mm: PositiveFloat = 7.0


# Parameters that hand-to-hand and rollout-to-rollout variation may perturb (the rest is geometry).
VARIABLE_PARAMS = (
    "proximal_mass_kg",
    "distal_mass_kg",
    "object_mass_kg",
    "finger_friction",
    "object_friction",
    "spring_proximal_nm_per_rad",
    "spring_distal_nm_per_rad",
    "damping_proximal_nms_per_rad",
    "damping_distal_nms_per_rad",
    "tendon_stiffness_n_per_m",
)


class RelativeRanges(Strict):
    """Relative half-widths: each parameter is multiplied by a factor drawn from U(1 - w, 1 + w)."""

    friction: Fraction = 0.0
    masses: Fraction = 0.0
    springs: Fraction = 0.0
    damping: Fraction = 0.0
    tendon_stiffness: Fraction = 0.0

    def widths(self) -> dict[str, float]:
        """The half-width that applies to each variable parameter."""
        group = {
            "proximal_mass_kg": self.masses,
            "distal_mass_kg": self.masses,
            "object_mass_kg": self.masses,
            "finger_friction": self.friction,
            "object_friction": self.friction,
            "spring_proximal_nm_per_rad": self.springs,
            "spring_distal_nm_per_rad": self.springs,
            "damping_proximal_nms_per_rad": self.damping,
            "damping_distal_nms_per_rad": self.damping,
            "tendon_stiffness_n_per_m": self.tendon_stiffness,
        }
        assert set(group) == set(VARIABLE_PARAMS)
        return group


def perturb(params: HandParams, ranges: RelativeRanges, rng: np.random.Generator) -> HandParams:
    """Return ``params`` with every variable parameter scaled by a factor drawn within ``ranges``.

    The draws happen in the fixed order of ``VARIABLE_PARAMS`` (one uniform each, also for zero widths),
    so the stream consumed is the same whatever the widths are.
    """
    widths = ranges.widths()
    u = rng.uniform(-1.0, 1.0, size=len(VARIABLE_PARAMS))
    changes = {
        name: getattr(params, name) * (1.0 + widths[name] * u[i]) for i, name in enumerate(VARIABLE_PARAMS)
    }
    return params.model_copy(update=changes)
