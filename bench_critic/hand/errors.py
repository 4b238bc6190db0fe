"""Errors of the hand package (importable without starting the physics engine)."""


class GraspError(RuntimeError):
    """The grasp could not be formed (the parameters leave the object unheld)."""
