"""Rotation conversions: BVH Euler channels, matrices, rotation vectors, 6-D, slerp.

Conventions: rotations act on column vectors; a BVH channel order such as
``"ZYX"`` means ``R = Rz @ Ry @ Rx`` (intrinsic, as BVH files and Blender's
importer read them); angles in files are degrees.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

_AXES = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    """Elementary rotation matrices about ``axis`` for an array of angles (radians)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros(np.shape(angle_rad) + (3, 3))
    i = _AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Matrices ``R = R_order[0] @ R_order[1] @ ...`` from angles of shape (..., len(order))."""
    angles = np.radians(np.asarray(angles_deg, dtype=float))
    if angles.shape[-1] != len(order):
        raise ValueError(f"angles of shape {angles.shape} do not match order {order!r}")
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for n, axis in enumerate(order):
        out = out @ axis_rotation(axis, angles[..., n])
    return out


def matrix_to_euler(matrices: np.ndarray, order: str, unwrap_axis: int | None = 0) -> np.ndarray:
    """Euler angles in degrees (..., 3) for ``order`` (3 distinct axes), unwrapped over time.

    ``unwrap_axis`` is the frame axis along which 360-degree jumps are removed,
    so that angle curves stay continuous (``None`` keeps them in (-180, 180]).
    """
    mats = np.asarray(matrices, dtype=float)
    flat = mats.reshape(-1, 3, 3)
    angles = Rotation.from_matrix(flat).as_euler(order.upper(), degrees=True)
    angles = angles.reshape(mats.shape[:-2] + (3,))
    if unwrap_axis is not None and angles.shape[0] > 1:
        angles = np.unwrap(angles, period=360.0, axis=unwrap_axis)
    return angles


def matrix_to_rotvec(matrices: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis times angle in radians) of shape (..., 3)."""
    mats = np.asarray(matrices, dtype=float)
    return Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_rotvec().reshape(mats.shape[:-2] + (3,))


def rotvec_to_matrix(rotvecs: np.ndarray) -> np.ndarray:
    """Matrices (..., 3, 3) from rotation vectors (..., 3)."""
    vecs = np.asarray(rotvecs, dtype=float)
    return Rotation.from_rotvec(vecs.reshape(-1, 3)).as_matrix().reshape(vecs.shape[:-1] + (3, 3))


def matrix_to_6d(matrices: np.ndarray) -> np.ndarray:
    """The continuous 6-D form of Zhou et al. (CVPR 2019): the first two columns, (..., 6)."""
    mats = np.asarray(matrices, dtype=float)
    return np.concatenate([mats[..., :, 0], mats[..., :, 1]], axis=-1)


def sixd_to_matrix(sixd: np.ndarray) -> np.ndarray:
    """Matrices from the 6-D form by Gram-Schmidt; any non-degenerate 6-vector is valid."""
    x = np.asarray(sixd, dtype=float)
    a, b = x[..., :3], x[..., 3:]
    c0 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - np.sum(c0 * b, axis=-1, keepdims=True) * c0
    c1 = b / np.linalg.norm(b, axis=-1, keepdims=True)
    c2 = np.cross(c0, c1)
    return np.stack([c0, c1, c2], axis=-1)


def heading_angle(matrices: np.ndarray) -> np.ndarray:
    """Yaw about +Y (radians) of where each rotation sends the forward axis +Z."""
    fwd = np.asarray(matrices)[..., :, 2]
    return np.arctan2(fwd[..., 0], fwd[..., 2])


def resample_rotations(matrices: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Slerp per joint between frames: ``matrices`` (F, J, 3, 3) at fractional frame ``times``."""
    mats = np.asarray(matrices, dtype=float)
    n_frames, n_joints = mats.shape[:2]
    t = np.clip(np.asarray(times, dtype=float), 0.0, n_frames - 1)
    out = np.empty((t.size, n_joints, 3, 3))
    keys = np.arange(n_frames, dtype=float)
    for j in range(n_joints):  # joints, not frames: a few dozen slerps, each vectorized
        out[:, j] = Slerp(keys, Rotation.from_matrix(mats[:, j]))(t).as_matrix()
    return out
