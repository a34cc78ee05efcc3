"""The cameras' geometry: head rotations, pinhole projection and back-projection, two-ray triangulation.
"""

from __future__ import annotations

import math

import numpy as np

from .config import VisionConfig

# --- geometry -------------------------------------------------------------------------------------------------

def camera_rotation(pan: float, tilt: float) -> np.ndarray:
    """World-from-camera rotation (3, 3): columns are the camera's x (image right), y (image down) and
    z (optical axis) in the world frame, for pan psi and tilt theta (rad)."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    return np.array([[sp, cp * st, cp * ct],
                     [-cp, sp * st, sp * ct],
                     [0.0, -ct, st]])


def world_to_camera(mount: tuple[float, float, float], pan: float, tilt: float,
                     p: tuple[float, float, float]) -> tuple[float, float, float]:
    """Camera-frame coordinates (m) of world point p; scalar math (a few hundred ns)."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    dx, dy, dz = p[0] - mount[0], p[1] - mount[1], p[2] - mount[2]
    return (sp * dx - cp * dy,
            cp * st * dx + sp * st * dy - ct * dz,
            cp * ct * dx + sp * ct * dy + st * dz)


def camera_to_world_dir(pan: float, tilt: float, d: tuple[float, float, float]) -> tuple[float, float, float]:
    """World direction of camera-frame direction d."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    x, y, z = d
    return (sp * x + cp * st * y + cp * ct * z,
            -cp * x + sp * st * y + sp * ct * z,
            -ct * y + st * z)


def project(config: VisionConfig, world_p_mount, pan: float, tilt: float, world_p) -> tuple[float, float] | None:
    """Image position (u, v) px of a world point seen from a head at the mount with pan/tilt (rad);
    None when the point is not in front of the camera. (The image may be exceeded: no clipping.)"""
    x, y, z = world_to_camera(tuple(map(float, world_p_mount)), pan, tilt, tuple(map(float, world_p)))
    if z <= 1e-9:
        return None
    f, c = config.focal_px, config.principal_point
    return c + f * x / z, c + f * y / z


def back_project(config: VisionConfig, world_p_mount, pan: float, tilt: float, u: float, v: float,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The world ray (origin m, unit direction) of image point (u, v) px of a head with pan/tilt (rad)."""
    f, c = config.focal_px, config.principal_point
    dx, dy, dz = camera_to_world_dir(pan, tilt, ((u - c) / f, (v - c) / f, 1.0))
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return np.array(world_p_mount, float), np.array([dx / n, dy / n, dz / n])


def triangulate(o1: np.ndarray, d1: np.ndarray, o2: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, float]:
    """Midpoint of the common perpendicular of two rays o + s d (unit d) and its length, the ray gap (m).

    Parallel rays have no unique answer: the midpoint of the origins' foot points is returned with the
    distance between the lines as the gap (the caller sees a huge, useless measurement)."""
    w = o1 - o2
    b = float(d1 @ d2)
    d, e = float(d1 @ w), float(d2 @ w)
    den = 1.0 - b * b
    if den < 1e-12:
        s, t = 0.0, e
    else:
        s, t = (b * e - d) / den, (e - b * d) / den
    p1, p2 = o1 + s * d1, o2 + t * d2
    return 0.5 * (p1 + p2), float(np.linalg.norm(p1 - p2))


def midpoint(o1: tuple[float, float, float], d1: tuple[float, float, float], o2: tuple[float, float, float],
              d2: tuple[float, float, float]) -> tuple[tuple[float, float, float], float]:
    """`triangulate` in scalar math for the 1 kHz loop (a few us instead of ~10); directions need not be unit."""
    n1 = math.sqrt(d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2])
    n2 = math.sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2])
    ax, ay, az = d1[0] / n1, d1[1] / n1, d1[2] / n1
    bx, by, bz = d2[0] / n2, d2[1] / n2, d2[2] / n2
    wx, wy, wz = o1[0] - o2[0], o1[1] - o2[1], o1[2] - o2[2]
    b = ax * bx + ay * by + az * bz
    d = ax * wx + ay * wy + az * wz
    e = bx * wx + by * wy + bz * wz
    den = 1.0 - b * b
    s, t = (0.0, e) if den < 1e-12 else ((b * e - d) / den, (e - b * d) / den)
    p1 = (o1[0] + s * ax, o1[1] + s * ay, o1[2] + s * az)
    p2 = (o2[0] + t * bx, o2[1] + t * by, o2[2] + t * bz)
    gap = math.sqrt((p1[0] - p2[0]) ** 2 + (p1[1] - p2[1]) ** 2 + (p1[2] - p2[2]) ** 2)
    return (0.5 * (p1[0] + p2[0]), 0.5 * (p1[1] + p2[1]), 0.5 * (p1[2] + p2[2])), gap
