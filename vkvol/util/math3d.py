"""Small 3D helpers (pure numpy). Transforms are named ``a_to_b``."""

from __future__ import annotations

import numpy as np


def normalize(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n == 0, 1.0, n)


def look_at_basis(eye, target, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, true_up, forward) unit vectors of a camera at ``eye`` looking at ``target``."""
    forward = normalize(np.asarray(target, float) - np.asarray(eye, float))
    right = np.cross(forward, np.asarray(up, float))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("the up vector is parallel to the viewing direction")
    right = normalize(right)
    true_up = np.cross(right, forward)
    return right, true_up, forward


def rotation_about(axis, degrees: float) -> np.ndarray:
    """3x3 rotation matrix (right-handed) about ``axis`` by ``degrees``."""
    a = normalize(axis)
    t = np.radians(degrees)
    c, s = np.cos(t), np.sin(t)
    x, y, z = a
    return np.array([[c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
                     [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
                     [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)]])


def world_to_env(up=(0.0, 0.0, 1.0), rotate_degrees: float = 0.0) -> np.ndarray:
    """3x3 rotation taking world directions into environment space, whose up axis is +y.

    The world ``up`` maps to +y; the rotation then turns the environment by
    ``rotate_degrees`` about its up axis.
    """
    u = normalize(up)
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(u, y)
    if np.linalg.norm(axis) < 1e-9:
        align = np.eye(3) if np.dot(u, y) > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        align = rotation_about(axis, np.degrees(np.arccos(np.clip(np.dot(u, y), -1, 1))))
    return rotation_about(y, rotate_degrees) @ align
