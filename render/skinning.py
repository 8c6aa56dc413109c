"""Linear blend skinning of a character posed by :func:`render.retarget.retarget`."""

from __future__ import annotations

import numpy as np
from dualgait.render.characters import Character
from dualgait.render.retarget import PosedSkeleton
from scipy import sparse


def skin_matrix(character: Character) -> sparse.csr_matrix:
    """The (V, J) sparse matrix of skin weights."""
    v, k = character.skin_indices.shape
    rows = np.repeat(np.arange(v), k)
    return sparse.csr_matrix((character.skin_weights.ravel(), (rows, character.skin_indices.ravel())),
                             shape=(v, len(character.joint_names)))


def skin(character: Character, pose: PosedSkeleton, weights: sparse.csr_matrix | None = None,
         dtype: type = np.float32) -> np.ndarray:
    """Posed vertices (F, V, 3): ``v' = sum_k w_k (R_k (v - head_k) + p_k)``, all frames at once."""
    w = weights if weights is not None else skin_matrix(character)
    n, j = pose.rotations.shape[:2]
    trans = pose.positions - np.einsum("fjab,jb->fja", pose.rotations, character.joint_heads)
    mats = np.concatenate([pose.rotations, trans[..., None]], axis=-1)  # (F, J, 3, 4)
    blended = (w @ mats.transpose(1, 0, 2, 3).reshape(j, -1)).reshape(-1, n, 3, 4)  # (V, F, 3, 4)
    v = character.vertices
    out = np.einsum("vfab,vb->fva", blended[..., :3], v) + blended[..., 3].transpose(1, 0, 2)
    return out.astype(dtype)


def foot_vertices(character: Character, threshold: float = 0.5) -> np.ndarray:
    """Indices of vertices skinned mostly (> ``threshold``) to the feet and toes."""
    feet = [character.joint(c) for c in ("lfoot", "rfoot", "ltoe", "rtoe") if c in character.canonical]
    w = skin_matrix(character)[:, feet].sum(axis=1).A1
    return np.flatnonzero(w > threshold)


def ground(character: Character, pose: PosedSkeleton) -> PosedSkeleton:
    """Shift each frame vertically so the lowest foot vertex touches y = 0.

    In a walk one foot is on the floor at every moment, so this puts the
    planted foot on the floor whatever the source's floor height or the
    character's ankle height; feet neither sink nor float.
    """
    idx = foot_vertices(character)
    sub = Character(character.name, character.vertices[idx], character.faces[:0],
                    character.joint_names, character.joint_parents, character.joint_heads,
                    character.joint_tails, character.skin_indices[idx], character.skin_weights[idx],
                    character.canonical)
    low = skin(sub, pose, dtype=np.float64)[:, :, 1].min(axis=1)
    return PosedSkeleton(pose.rotations, pose.positions - np.stack(
        [np.zeros_like(low), low, np.zeros_like(low)], axis=1)[:, None])
