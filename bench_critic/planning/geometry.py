"""Obstacles in the plane of the fingers: circles and polygons (a horseshoe is a polygon), vectorized.

Positions are millimetres, the object's centre in the finger plane. ``signed_distance`` is negative
inside an obstacle; a position collides when its signed distance is below the clearance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _points(points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.shape[-1] != 2:
        raise ValueError(f"points must have a last axis of size 2 (x, y in mm), got shape {p.shape}")
    return p


@dataclass(frozen=True)
class Circle:
    center: tuple[float, float]
    radius: float

    def signed_distance(self, points) -> np.ndarray:
        p = _points(points)
        return np.linalg.norm(p - np.asarray(self.center), axis=-1) - self.radius

    def outline(self, segments: int = 48) -> np.ndarray:
        t = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
        return np.asarray(self.center) + self.radius * np.stack([np.cos(t), np.sin(t)], axis=1)

    def spec(self) -> dict:
        return {"type": "circle", "center": [float(c) for c in self.center], "radius": float(self.radius)}


@dataclass(frozen=True)
class Polygon:
    """A simple polygon (convex or not), vertices in order; the even-odd rule decides inside."""

    vertices: np.ndarray  # (V, 2)

    def __post_init__(self):
        v = _points(self.vertices)
        if v.ndim != 2 or len(v) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got shape {v.shape}")
        object.__setattr__(self, "vertices", v)

    def signed_distance(self, points) -> np.ndarray:
        p = _points(points)
        shape = p.shape[:-1]
        q = p.reshape(-1, 2)[:, None, :]  # (N, 1, 2)
        a = self.vertices[None]  # (1, V, 2)
        b = np.roll(self.vertices, -1, axis=0)[None]
        ab = b - a
        t = np.clip(((q - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
        dist = np.linalg.norm(q - (a + t[..., None] * ab), axis=-1).min(axis=1)
        # Even-odd rule: count the edges a ray to +x crosses.
        ay, by = a[..., 1], b[..., 1]
        straddles = (ay > q[..., 1]) != (by > q[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[..., 0] + (q[..., 1] - ay) * ab[..., 0] / (by - ay)
        inside = (straddles & (q[..., 0] < x_cross)).sum(axis=1) % 2 == 1
        return np.where(inside, -dist, dist).reshape(shape)

    def outline(self, segments: int = 0) -> np.ndarray:
        return self.vertices.copy()

    def spec(self) -> dict:
        return {"type": "polygon", "vertices": self.vertices.tolist()}


def horseshoe(center, inner_radius: float, outer_radius: float, opening_deg: float, direction_deg: float,
              segments: int = 32) -> Polygon:
    """A ring sector around ``center``, open over ``opening_deg`` towards ``direction_deg`` (0 = +x, 90 = +y)."""
    if not 0 < inner_radius < outer_radius:
        raise ValueError(f"need 0 < inner_radius < outer_radius, got {inner_radius}, {outer_radius}")
    if not 0 < opening_deg < 360:
        raise ValueError(f"opening_deg must lie in (0, 360), got {opening_deg}")
    half = np.radians(opening_deg) / 2
    start = np.radians(direction_deg) + half
    t = np.linspace(start, start + 2 * np.pi - 2 * half, segments)
    ring = np.stack([np.cos(t), np.sin(t)], axis=1)
    c = np.asarray(center, dtype=float)
    return Polygon(np.concatenate([c + outer_radius * ring, c + inner_radius * ring[::-1]]))


Obstacle = Circle | Polygon


def obstacle_clearance(obstacles: list[Obstacle], points) -> np.ndarray:
    """The smallest signed distance from each point to any obstacle (+inf without obstacles)."""
    p = _points(points)
    out = np.full(p.shape[:-1], np.inf)
    for ob in obstacles:
        out = np.minimum(out, ob.signed_distance(p))
    return out
