"""Kinematic representations for KGGM and their way back to BVH."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.fk import forward_kinematics
from dualgait.render.motion.kinematics import (
    decode_rotations,
    encode_rotations,
    mean_rotations,
    motion_from_rotations,
)
from dualgait.render.motion.local import root_trajectory


@pytest.mark.parametrize("form", ["euler", "rotvec", "sixd"])
def test_every_form_converts_back_to_the_same_rotations(default_walk, form):
    rot = default_walk.local_rotations()
    ref = mean_rotations(rot) if form == "rotvec" else None
    feats = encode_rotations(rot, default_walk.skeleton, form, ref)
    assert feats.shape == (rot.shape[0], 31 * (6 if form == "sixd" else 3))
    np.testing.assert_allclose(decode_rotations(feats, default_walk.skeleton, form, ref), rot,
                               atol=1e-10)


def test_euler_curves_are_unwrapped_and_rotvecs_stay_small(default_walk):
    rot = default_walk.local_rotations()
    euler = encode_rotations(rot, default_walk.skeleton, "euler")
    assert np.abs(np.diff(euler, axis=0)).max() < 30  # no 360-degree jumps between frames
    rv = encode_rotations(rot, default_walk.skeleton, "rotvec", mean_rotations(rot))
    assert np.linalg.norm(rv.reshape(len(rv), -1, 3), axis=2).max() < np.pi / 2


def test_rotations_back_to_bvh_reproduce_the_motion(default_walk, tmp_path):
    from dualgait.render.motion.bvh import write_bvh

    motion = motion_from_rotations(default_walk.skeleton, default_walk.local_rotations(),
                                   default_walk.frame_time, root_trajectory(default_walk))
    write_bvh(motion, tmp_path / "back.bvh")
    np.testing.assert_allclose(forward_kinematics(read_bvh(tmp_path / "back.bvh")).positions,
                               forward_kinematics(default_walk).positions, atol=1e-6)


def test_sixd_decoding_accepts_any_nondegenerate_vector():
    rng = np.random.default_rng(1)
    mats = decode_rotations(rng.normal(size=(5, 6)), _one_joint(), "sixd")
    gram = mats[:, 0] @ np.swapaxes(mats[:, 0], -1, -2)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(mats[:, 0]), 1.0)


def _one_joint():
    from dualgait.render.motion.bvh import Skeleton

    return Skeleton(("j",), np.array([-1]), np.zeros((1, 3)), (("Zrotation", "Xrotation", "Yrotation"),))
