"""Forward kinematics, units and canonical joints."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import Motion, Skeleton, parse_bvh, read_bvh
from dualgait.render.motion.fk import canonical_positions, forward_kinematics, motion_unit
from dualgait.render.motion.skeletons import CANONICAL_JOINTS, Layout, detect_layout, layouts, register_layout

from tests.helpers import CHAIN_BVH


def test_fk_matches_hand_computed_chain():
    pose = forward_kinematics(parse_bvh(CHAIN_BVH), scale=1.0)
    frame0 = {"Root": (0, 0, 0), "Arm": (1, 0, 0), "Hand": (1, 2, 0), "Leg": (0, -1, 0)}
    frame1 = {"Root": (1, 2, 3), "Arm": (1, 3, 3), "Hand": (-1, 3, 3), "Leg": (2, 2, 3)}
    for f, expect in enumerate((frame0, frame1)):
        for name, xyz in expect.items():
            np.testing.assert_allclose(pose.positions[f, pose.names.index(name)], xyz, atol=1e-12)


def test_layouts_and_units_are_detected(cmu_dir):
    mb, daz = read_bvh(cmu_dir / "07_01.bvh"), read_bvh(cmu_dir / "daz" / "07_01.bvh")
    assert detect_layout(mb.skeleton.names)[0].name == "cmu_mb"
    assert detect_layout(daz.skeleton.names)[0].name == "daz"
    assert motion_unit(mb) == 0.056444 and motion_unit(daz) == 0.01
    assert motion_unit(mb, 0.5) == 0.5
    with pytest.raises(DualgaitInputError, match="scale"):
        motion_unit(mb, -1)
    for m in (mb, daz):  # metres, Y up: an adult stands between 1.4 and 2.1 m
        pos = canonical_positions(m)
        stature = pos[:, 2, 1] - pos[:, [11, 14], 1].min(axis=1)
        assert 1.2 < np.median(stature) < 1.9
        assert 0.75 < np.median(pos[:, 0, 1]) < 1.1  # hip height


def test_unknown_units_are_guessed_from_leg_length(cmu_dir):
    mb = read_bvh(cmu_dir / "07_01.bvh")
    for unit in (1.0, 0.01, 0.001):
        ratio = 0.056444 / unit
        sk = mb.skeleton
        renamed = Skeleton(tuple(n.replace("Hips", "Pelvis") for n in sk.names), sk.parents,
                           sk.offsets * ratio, sk.channels, sk.end_sites)
        layout = Layout("test_unknown_units", {**detect_layout(sk.names)[1], "hip": "Pelvis"},
                        signature=("LHipJoint",))
        register_layout(layout)
        try:
            assert motion_unit(Motion(renamed, mb.values[:2], mb.frame_time)) == unit
        finally:
            from dualgait.render.motion import skeletons
            skeletons._LAYOUTS[:] = [lay for lay in layouts() if lay.name != "test_unknown_units"]


@pytest.mark.parametrize("names, layout", [
    (["mixamorig:" + n for n in ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftArm",
      "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg",
      "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot")], "mixamo"),
    (["DEF-" + n for n in ("spine", "spine.001", "spine.003", "spine.006", "upper_arm.L",
      "forearm.L", "hand.L", "upper_arm.R", "forearm.R", "hand.R", "thigh.L", "shin.L", "foot.L",
      "thigh.R", "shin.R", "foot.R")], "rigify"),
])
def test_other_rig_layouts_map_to_canonical_joints(names, layout):
    found, mapping = detect_layout(names)
    assert found.name == layout
    assert set(CANONICAL_JOINTS) <= set(mapping) and set(mapping.values()) <= set(names)


def test_unknown_skeleton_is_an_input_error():
    with pytest.raises(DualgaitInputError, match="unknown skeleton"):
        detect_layout(["a", "b"], "x.bvh")
