"""Converter artefacts, and the local (body-frame) motion with its exact inverse."""

from __future__ import annotations

import numpy as np
from dualgait.render.motion.artefacts import artefact_frames, drop_artefacts
from dualgait.render.motion.bvh import Motion, read_bvh
from dualgait.render.motion.fk import canonical_positions, forward_kinematics
from dualgait.render.motion.local import root_channels, to_local
from dualgait.render.motion.rotations import axis_rotation, euler_to_matrix, heading_angle, matrix_to_euler


def test_mb_tpose_frame_and_daz_blend_are_detected(cmu_dir):
    for path in sorted(cmu_dir.glob("0[25678]_*.bvh")):
        bad = artefact_frames(read_bvh(path))
        assert bad[0] == 0 and len(bad) <= 3 and np.all(np.diff(bad) == 1), (path, bad)
        mb_pose = read_bvh(path).values[0, 6:]
        assert np.abs(mb_pose).mean() < 2.0  # frame 0 is the inserted T-pose
    for path in sorted((cmu_dir / "daz").glob("0[25678]_*.bvh")):
        bad = artefact_frames(read_bvh(path))
        assert 4 <= len(bad) <= 7 and list(bad) == list(range(len(bad))), (path, bad)


def test_clean_motion_loses_nothing(default_walk):
    assert artefact_frames(default_walk).size == 0


def test_inserted_tpose_frame_is_found_wherever_the_data_came_from(default_walk):
    values = np.vstack([np.zeros((1, default_walk.values.shape[1])), default_walk.values])
    values[0, :3] = default_walk.values[0, :3]
    noisy = Motion(default_walk.skeleton, values, default_walk.frame_time)
    cleaned = drop_artefacts(noisy)
    assert cleaned.dropped == (0,)
    np.testing.assert_array_equal(cleaned.values, default_walk.values)


def test_local_motion_roundtrip_and_body_frame(cmu_dir):
    motion = drop_artefacts(read_bvh(cmu_dir / "07_01.bvh"))
    local = to_local(motion)
    back = forward_kinematics(local.to_global()).positions
    np.testing.assert_allclose(back, forward_kinematics(motion).positions, atol=1e-9)
    hip = canonical_positions(local.motion, joints=("hip",))[:, 0]
    np.testing.assert_allclose(hip[:, [0, 2]], 0, atol=1e-12)
    root, _, rot = root_channels(local.motion)
    yaw = heading_angle(euler_to_matrix(local.motion.values[:, rot], "ZYX"))
    assert abs(np.degrees(np.mean(yaw))) < 1.0  # heading gone, pelvis rotation kept
    assert np.degrees(np.ptp(yaw)) > 3.0


def test_local_motion_does_not_depend_on_walking_direction(cmu_dir):
    motion = drop_artefacts(read_bvh(cmu_dir / "07_01.bvh"))
    root, pos, rot = root_channels(motion)
    turned = motion.values.copy()
    spin = axis_rotation("Y", np.radians(100.0))
    turned[:, rot] = matrix_to_euler(spin @ euler_to_matrix(turned[:, rot], "ZYX"), "ZYX")
    turned[:, pos] = turned[:, pos] @ spin.T + [3.0, 0.0, -7.0]
    a = forward_kinematics(to_local(motion).motion).positions
    b = forward_kinematics(to_local(Motion(motion.skeleton, turned, motion.frame_time)).motion).positions
    np.testing.assert_allclose(a, b, atol=1e-9)
