"""Builds the hand and the object as PyBullet multibodies in a client the caller owns.

Frame: the palm at the origin, fingers hanging along -y, gravity along -y, all motion in the x-y plane.
The hand is one fixed-base multibody (palm + four revolute links: left proximal, left distal, right
proximal, right distal) so that one call reads and one call drives all four joints every physics step.
With ``palm_pad`` the rigid palm gives way to a fifth link, a spring-loaded pad on a prismatic joint along
y (its spring is applied with the tendon law, every physics step). The object is a cylinder on a planar
chain (prismatic x, prismatic y, revolute z) with near-massless, non-colliding intermediate links, so it
moves in the finger plane only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bench_critic.hand.bullet import pybullet as p
from bench_critic.hand.params import HandParams

MM = 1e-3
# Links of the planar chain carry 0.1 g: light enough not to load the grasp, heavy enough to keep
# Featherstone's articulated inertia well conditioned.
CHAIN_LINK_MASS_KG = 1e-4
# Capsules and cylinders are built along their local z; this turns z into -y (the finger direction).
ALONG_MINUS_Y = p.getQuaternionFromEuler((math.pi / 2, 0.0, 0.0))


@dataclass(frozen=True)
class Bodies:
    """Body ids and joint indices of a built scene."""

    hand: int
    obj: int
    finger_joints: tuple[int, int, int, int]  # left prox, left dist, right prox, right dist
    object_joints: tuple[int, int, int]  # x slider, y slider, rotation
    pad_joint: int | None = None  # the palm pad's slider (travel up from its rest, m), if it has one


def build_scene(client, params: HandParams, control_dt: float, solver_iterations: int,
                upper_limits: tuple[float, float] = (3.0, 1.57)) -> Bodies:
    """Reset the client's world and build palm, fingers and object in it.

    Args:
        client: a ``pybullet_utils.bullet_client.BulletClient`` owned by the caller.
        params: physical parameters of this hand.
        control_dt: physics time step (s).
        solver_iterations: constraint solver iterations per step.
        upper_limits: upper limits (rad) of the proximal and distal joints (the Gazebo model's).
    """
    client.resetSimulation()
    client.setGravity(0.0, -9.81, 0.0)
    client.setPhysicsEngineParameter(fixedTimeStep=control_dt, numSolverIterations=solver_iterations,
                                     numSubSteps=0, deterministicOverlappingPairs=1)
    hand = _build_hand(client, params)
    obj = _build_object(client, params)
    for body in (hand, obj):
        n = client.getNumJoints(body)
        # The default velocity motors would lock every joint; Bullet's default link damping (0.04)
        # would add friction the model does not have.
        client.setJointMotorControlArray(body, list(range(n)), p.VELOCITY_CONTROL, forces=[0.0] * n)
        for link in range(-1, n):
            client.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
    for link in (0, 1, 2, 3):
        client.changeDynamics(hand, link, lateralFriction=params.finger_friction,
                              jointLowerLimit=_lower_limit(params, link), jointUpperLimit=upper_limits[link % 2])
    client.changeDynamics(hand, -1, lateralFriction=params.finger_friction)
    client.changeDynamics(obj, 2, lateralFriction=params.object_friction)
    pad = None
    if params.palm_pad:
        pad = 4
        client.changeDynamics(hand, pad, lateralFriction=params.pad_friction, jointLowerLimit=0.0,
                              jointUpperLimit=params.pad_travel_mm * MM)
    if params.object_drag_ns_per_m > 0:  # viscous drag on the planar motion (x and y sliders)
        for link in (0, 1):
            client.changeDynamics(obj, link, jointDamping=params.object_drag_ns_per_m)
    return Bodies(hand=hand, obj=obj, finger_joints=(0, 1, 2, 3), object_joints=(0, 1, 2), pad_joint=pad)


def _lower_limit(params: HandParams, link: int) -> float:
    return params.proximal_backlash_rad if link % 2 == 0 else 0.0


def _capsule(client, radius: float, length: float) -> int:
    # Collision frames are relative to the link (joint) frame: centre the capsule half a length down.
    return client.createCollisionShape(p.GEOM_CAPSULE, radius=radius, height=length,
                                       collisionFramePosition=(0.0, -length / 2, 0.0),
                                       collisionFrameOrientation=ALONG_MINUS_Y)


def _build_hand(client, params: HandParams) -> int:
    r = params.link_radius_mm * MM
    l1 = params.proximal_length_mm * MM
    l2 = params.distal_length_mm * MM
    px = params.pivot_x_mm * MM
    palm = -1  # with a pad, the pad is the only palm the object meets
    if not params.palm_pad:
        # The rigid palm fills the space between the finger bases down to ``palm_face_mm``; the hand has
        # no self-collision, so only the object touches it. Closing both fingers pins the object against it.
        face = params.palm_face_mm * MM
        half_w = params.palm_half_width_mm * MM
        palm = client.createCollisionShape(p.GEOM_BOX, halfExtents=(half_w, -face / 2, 20 * MM),
                                           collisionFramePosition=(0.0, face / 2, 0.0))
    prox = _capsule(client, r, l1)
    dist = _capsule(client, r, l2)
    links = {
        "masses": [params.proximal_mass_kg, params.distal_mass_kg] * 2,
        "shapes": [prox, dist, prox, dist],
        "positions": [(-px, 0.0, 0.0), (0.0, -l1, 0.0), (px, 0.0, 0.0), (0.0, -l1, 0.0)],
        "inertial": [(0.0, -l1 / 2, 0.0), (0.0, -l2 / 2, 0.0)] * 2,
        "parents": [0, 1, 0, 3],
        "types": [p.JOINT_REVOLUTE] * 4,
        # Positive angles close both fingers: the left finger turns about +z, the right about -z.
        "axes": [(0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (0.0, 0.0, -1.0)],
    }
    if params.palm_pad:
        # The pad's joint frame is its axis at rest; positive travel moves it up, toward the pivots.
        pad_r = params.pad_radius_mm * MM
        pad = client.createCollisionShape(p.GEOM_CYLINDER, radius=pad_r, height=params.object_length_mm * MM)
        links["masses"].append(params.pad_mass_kg)
        links["shapes"].append(pad)
        links["positions"].append((0.0, params.pad_face_mm * MM + pad_r, 0.0))
        links["inertial"].append((0.0, 0.0, 0.0))
        links["parents"].append(0)
        links["types"].append(p.JOINT_PRISMATIC)
        links["axes"].append((0.0, 1.0, 0.0))
    n = len(links["masses"])
    # Link frames sit on the joints; each link's centre of mass is the capsule centre.
    return client.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=palm,
        basePosition=(0.0, 0.0, 0.0),
        linkMasses=links["masses"],
        linkCollisionShapeIndices=links["shapes"],
        linkVisualShapeIndices=[-1] * n,
        linkPositions=links["positions"],
        linkOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
        linkInertialFramePositions=links["inertial"],
        linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
        linkParentIndices=links["parents"],
        linkJointTypes=links["types"],
        linkJointAxis=links["axes"],
    )


def _build_object(client, params: HandParams) -> int:
    radius = params.object_radius_mm * MM
    length = params.object_length_mm * MM
    tiny = client.createCollisionShape(p.GEOM_SPHERE, radius=1 * MM)
    cylinder = client.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=length)
    body = client.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=-1,
        basePosition=(0.0, 0.0, 0.0),
        linkMasses=[CHAIN_LINK_MASS_KG, CHAIN_LINK_MASS_KG, params.object_mass_kg],
        linkCollisionShapeIndices=[tiny, tiny, cylinder],
        linkVisualShapeIndices=[-1] * 3,
        linkPositions=[(0.0, 0.0, 0.0)] * 3,
        linkOrientations=[(0.0, 0.0, 0.0, 1.0)] * 3,
        linkInertialFramePositions=[(0.0, 0.0, 0.0)] * 3,
        linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * 3,
        linkParentIndices=[0, 1, 2],
        linkJointTypes=[p.JOINT_PRISMATIC, p.JOINT_PRISMATIC, p.JOINT_REVOLUTE],
        linkJointAxis=[(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)],
    )
    # The chain's helper spheres never touch anything: only the cylinder collides.
    for link in (0, 1):
        client.setCollisionFilterGroupMask(body, link, collisionFilterGroup=0, collisionFilterMask=0)
    return body
