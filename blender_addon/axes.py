"""Frames: the project's Y-up metres into Blender's Z-up, and OpenCV cameras into Blender's.

The tracker's world is Y up, a walker at rest facing +Z with their left on
+X; Blender's is Z up. ``(x, y, z) -> (x, -z, y)`` is the conversion Blender's
BVH importer applies with its defaults (``axis_forward='-Z'``, ``axis_up='Y'``),
so a walker facing +Z faces -Y in Blender, as Blender's characters do.

An OpenCV camera (x right, y down, z forward; ``R``, ``t`` world to camera)
looks along +z; a Blender camera looks down its -Z with +Y up, so its world
matrix has the columns ``R[0], -R[1], -R[2]`` (converted to Z up) and the
centre ``-R^T t``. With ``sensor_fit = 'HORIZONTAL'`` the focal length in
pixels is ``lens / sensor_width * width`` and both lens shifts are fractions of
the width: ``shift_x = (width / 2 - cx) / width``, ``shift_y = (cy - height / 2)
/ width`` (as ``render.backends.blender`` renders the silhouettes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Y-up world to Blender's Z-up world (a rotation), ``(x, y, z) -> (x, -z, y)``.
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
SENSOR_WIDTH_MM = 36.0


def to_blender(points: np.ndarray) -> np.ndarray:
    """Y-up points (..., 3) in Blender's Z-up world."""
    return np.asarray(points, float) @ Y_UP_TO_Z_UP.T


def from_blender(points: np.ndarray) -> np.ndarray:
    """Blender world points (..., 3) back in the project's Y-up world."""
    return np.asarray(points, float) @ Y_UP_TO_Z_UP


@dataclass(frozen=True)
class BlenderCamera:
    """Pinhole cameras over frames in Blender's terms (``sensor_fit = 'HORIZONTAL'``)."""

    matrix_world: np.ndarray  # (F, 4, 4), Z-up world; the camera looks down its -Z, +Y up
    lens: np.ndarray  # (F,) mm
    shift_x: np.ndarray  # (F,) fractions of the image width
    shift_y: np.ndarray
    width: int
    height: int
    sensor_width: float = SENSOR_WIDTH_MM


def blender_cameras(K: np.ndarray, R: np.ndarray, t: np.ndarray, image_size) -> BlenderCamera:
    """The Blender cameras reproducing OpenCV cameras ``K``, ``R``, ``t`` (F, ...) of one image size."""
    K, R, t = (np.asarray(a, float) for a in (K, R, t))
    width, height = (int(v) for v in image_size)
    n = len(K)
    m = np.tile(np.eye(4), (n, 1, 1))
    m[:, :3, :3] = Y_UP_TO_Z_UP @ np.swapaxes(R, 1, 2) @ np.diag([1.0, -1.0, -1.0])
    m[:, :3, 3] = to_blender(-np.einsum("fji,fj->fi", R, t))
    fx = K[:, 0, 0]
    return BlenderCamera(m, fx * SENSOR_WIDTH_MM / width, (width / 2 - K[:, 0, 2]) / width,
                         (K[:, 1, 2] - height / 2) / width, width, height)


def look_at_matrix(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Blender world matrix (4, 4) of a camera at ``eye`` looking at ``target`` (both Z up), Z kept up."""
    back = np.asarray(eye, float) - np.asarray(target, float)
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, :3] = np.column_stack([right, np.cross(back, right), back])
    m[:3, 3] = eye
    return m


def continuous_quaternions(quats: np.ndarray) -> np.ndarray:
    """Quaternions (F, 4) with signs flipped so that neighbours stay on one hemisphere."""
    out = np.array(quats, float)
    for k in range(1, len(out)):
        if np.dot(out[k], out[k - 1]) < 0:
            out[k] = -out[k]
    return out


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``a`` onto direction ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)
