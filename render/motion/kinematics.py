"""Kinematic representations for KGGM: joint rotations relative to the parent.

The paper uses relative Euler angles (Section IV-A); they wrap and have
gimbal lock, so rotation vectors (optionally about a per-joint reference
rotation, which keeps them small and far from the pi wrap) and the continuous
6-D form are offered too. Every form converts back to rotation matrices,
Euler channels and a BVH-writable :class:`~render.motion.bvh.Motion`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from dualgait.render.motion.bvh import Motion, Skeleton
from dualgait.render.motion.rotations import (
    euler_to_matrix,
    matrix_to_6d,
    matrix_to_euler,
    matrix_to_rotvec,
    rotvec_to_matrix,
    sixd_to_matrix,
)

Form = Literal["euler", "rotvec", "sixd"]
FORM_WIDTH = {"euler": 3, "rotvec": 3, "sixd": 6}


def rotating_joints(skeleton: Skeleton) -> list[int]:
    """Joints with rotation channels (the ones a representation carries)."""
    return [j for j in range(skeleton.n_joints) if skeleton.rotation_order(j)]


def encode_rotations(rotations: np.ndarray, skeleton: Skeleton, form: Form = "rotvec",
                     reference: np.ndarray | None = None) -> np.ndarray:
    """(F, J, 3, 3) local rotations -> (F, J_rot * width) features in ``form``.

    ``reference`` (J, 3, 3), for 'rotvec': features are ``log(ref_j^T R_j)``.
    Euler angles are in degrees in each joint's own channel order, unwrapped.
    """
    joints = rotating_joints(skeleton)
    rot = rotations[:, joints]
    if form == "euler":
        feats = np.stack([matrix_to_euler(rot[:, k], skeleton.rotation_order(j))
                          for k, j in enumerate(joints)], axis=1)
    elif form == "rotvec":
        if reference is not None:
            rot = np.swapaxes(reference[joints], -1, -2)[None] @ rot
        feats = matrix_to_rotvec(rot)
    elif form == "sixd":
        feats = matrix_to_6d(rot)
    else:
        raise ValueError(f"unknown form {form!r}; use one of {', '.join(FORM_WIDTH)}")
    return feats.reshape(rotations.shape[0], -1)


def decode_rotations(features: np.ndarray, skeleton: Skeleton, form: Form = "rotvec",
                     reference: np.ndarray | None = None) -> np.ndarray:
    """The inverse of :func:`encode_rotations`: (F, J, 3, 3), identity where no channels."""
    joints = rotating_joints(skeleton)
    feats = np.asarray(features, dtype=float).reshape(features.shape[0], len(joints), FORM_WIDTH[form])
    out = np.broadcast_to(np.eye(3), (feats.shape[0], skeleton.n_joints, 3, 3)).copy()
    for k, j in enumerate(joints):
        if form == "euler":
            out[:, j] = euler_to_matrix(feats[:, k], skeleton.rotation_order(j))
        elif form == "rotvec":
            out[:, j] = rotvec_to_matrix(feats[:, k])
            if reference is not None:
                out[:, j] = reference[j] @ out[:, j]
        else:
            out[:, j] = sixd_to_matrix(feats[:, k])
    return out


def mean_rotations(rotations: np.ndarray) -> np.ndarray:
    """Per-joint chordal mean rotation (J, 3, 3) over frames: the reference for 'rotvec'."""
    mean = rotations.reshape(-1, *rotations.shape[-3:]).mean(axis=0)
    u, _, vt = np.linalg.svd(mean)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt


def motion_from_rotations(skeleton: Skeleton, rotations: np.ndarray, frame_time: float,
                          root_positions: np.ndarray | None = None, source: str | None = None) -> Motion:
    """A BVH-writable motion from local rotations (F, J, 3, 3) and root positions (F, 3).

    Root positions are in file units; missing, the root stays at its OFFSET.
    """
    n = rotations.shape[0]
    values = np.zeros((n, skeleton.n_channels))
    for j, chans in enumerate(skeleton.channels):
        start = skeleton.channel_starts[j]
        rot_cols = [start + k for k, c in enumerate(chans) if c.endswith("rotation")]
        if rot_cols:
            values[:, rot_cols] = matrix_to_euler(rotations[:, j], skeleton.rotation_order(j))
        for k, c in enumerate(chans):
            if c.endswith("position"):
                axis = "XYZ".index(c[0])
                values[:, start + k] = (root_positions[:, axis] if root_positions is not None
                                        and skeleton.parents[j] < 0 else skeleton.offsets[j, axis])
    return Motion(skeleton, values, frame_time, source)
