"""Characters, retargeting with rest-pose alignment, skinning and grounding."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.render.characters import default_characters, load_character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.artefacts import drop_artefacts
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.cycles import detect_events
from dualgait.render.motion.fk import canonical_positions
from dualgait.render.retarget import build_bone_map, retarget
from dualgait.render.skinning import foot_vertices, ground, skin


@pytest.fixture(scope="module")
def characters():
    return [load_character(p) for p in default_characters()]


@pytest.fixture(scope="module")
def walk():
    return read_bvh(default_motions()[3])


def test_shipped_characters_have_distinct_builds(characters):
    assert len(characters) >= 6
    statures = sorted(c.stature for c in characters)
    assert statures[0] < 1.6 and statures[-1] > 1.9
    for c in characters:
        assert c.closed and set(c.canonical) >= {"hip", "lfoot", "rhand"}
        assert np.isclose(c.vertices[:, 1].min(), 0.0, atol=1e-6)  # feet on the floor
        np.testing.assert_allclose(c.joint_heads[c.joint("hip")][[0, 2]], 0.0, atol=1e-6)
        assert c.joint_heads[c.joint("lthigh")][0] > 0  # left is +X
        assert c.joint_heads[c.joint("ltoe")][2] > c.joint_heads[c.joint("lfoot")][2]  # faces +Z


def test_rest_alignment_turns_limbs_only(characters, walk):
    c = characters[3]
    bm = build_bone_map(walk, c, 0.056444)
    angle = {n: np.degrees(np.arccos(np.clip((np.trace(a) - 1) / 2, -1, 1)))
             for n, a in zip(c.joint_names, bm.alignment)}
    assert 10 < angle["LeftUpLeg"] < 25 and 10 < angle["RightUpLeg"] < 25  # CMU thighs splay
    for torso in ("Hips", "LHipJoint", "LowerBack", "Spine1", "LeftShoulder", "Neck", "Head"):
        assert angle[torso] == 0.0
    assert 0.8 < bm.scale < 1.3


def test_retargeted_limbs_point_where_the_source_limbs_point(characters, walk):
    c = characters[0]
    pose = retarget(walk, c)
    src = canonical_positions(walk)
    names = ["hip", "chest", "head", "lshoulder", "lelbow", "lhand", "rshoulder", "relbow", "rhand",
             "lthigh", "lknee", "lfoot", "rthigh", "rknee", "rfoot"]
    tgt = pose.positions[:, [c.joint(n) for n in names]]
    for a, b in (("lthigh", "lknee"), ("lknee", "lfoot"), ("relbow", "rhand"), ("lshoulder", "lelbow")):
        i, j = names.index(a), names.index(b)
        u, v = src[:, j] - src[:, i], tgt[:, j] - tgt[:, i]
        cos = np.sum(u * v, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0, (a, b)
    # the character keeps its own bone lengths
    rest = np.linalg.norm(c.joint_heads[c.joint("lknee")] - c.joint_heads[c.joint("lthigh")])
    np.testing.assert_allclose(np.linalg.norm(tgt[:, 10] - tgt[:, 9], axis=1), rest, atol=1e-9)


def test_root_motion_scales_with_leg_length(characters, walk):
    small, tall = min(characters, key=lambda c: c.leg_length), max(characters, key=lambda c: c.leg_length)
    travel = [np.ptp(retarget(walk, c).positions[:, c.joint("hip"), 2]) for c in (small, tall)]
    assert travel[1] / travel[0] == pytest.approx(tall.leg_length / small.leg_length, rel=1e-6)


def stance_frames(motion, side: str) -> np.ndarray:
    """Frames from each heel strike of ``side`` to its toe-off (Zeni et al. events).

    Kinematic events fall within about 20 ms of force-plate contact (Zeni et
    al. 2008), so 25 ms are left out at each end.
    """
    ev = detect_events(motion)
    trim = 0.025 * motion.fps
    frames = []
    for hs in ev.heel_strikes[side]:
        to = ev.toe_offs[side][ev.toe_offs[side] > hs]
        if to.size:
            frames += list(range(int(np.ceil(hs + trim)), int(np.floor(to[0] - trim)) + 1))
    return np.array(frames, dtype=int)


@pytest.mark.parametrize("source", ["default", "cmu"])
def test_feet_neither_sink_nor_float_at_contact(characters, walk, cmu_dir_or_none, source):
    motion = walk if source == "default" else drop_artefacts(read_bvh(cmu_dir_or_none / "07_03.bvh"))
    for c in characters[:3]:
        verts = skin(c, ground(c, retarget(motion, c)))
        feet = foot_vertices(c)
        for side in ("l", "r"):
            own = [v for v in feet if c.skin_indices[v, np.argmax(c.skin_weights[v])]
                   in (c.joint(f"{side}foot"), c.joint(f"{side}toe"))]
            low = verts[:, own, 1].min(axis=1)
            stance = stance_frames(motion, side)
            assert stance.size > 0.3 * motion.n_frames
            assert low.min() > -1e-6  # nothing below the floor, ever
            assert low[stance].max() < 0.02, (c.name, side, low[stance].max())


def test_loaders_agree_and_user_rig_loads(characters, shared_data):
    npz = characters[3]
    glb = load_character(str(npz.source).replace("_rig.npz", ".glb"))
    np.testing.assert_allclose(glb.vertices, npz.vertices, atol=1e-5)
    godot = load_character(shared_data / "characters/extra/godot_male_base_mesh/male_base_mesh.glb")
    assert godot.canonical["lthigh"] == "thigh.L" and not godot.closed
    assert abs(godot.stature - 1.945) < 0.01
    pose = ground(godot, retarget(read_bvh(default_motions()[0]), godot))
    assert np.isfinite(skin(godot, pose)).all()


def test_bad_characters_are_input_errors(tmp_path, characters):
    import trimesh

    plain = tmp_path / "plain.glb"
    trimesh.creation.box().export(plain)
    with pytest.raises(DualgaitInputError, match="no skeleton"):
        load_character(plain)
    bad_map = tmp_path / "map.json"
    bad_map.write_text(json.dumps({"name": "mine", "joints": {"hip": "Hips"}}))
    with pytest.raises(DualgaitInputError, match="lacks"):
        load_character(characters[0].source, bone_map=bad_map)
    with pytest.raises(DualgaitInputError, match="no such"):
        load_character(tmp_path / "none.glb")


def test_shipped_bone_maps_are_the_built_in_layouts():
    from pathlib import Path

    from dualgait.render.motion.skeletons import layout_from_json, layout_to_json, layouts
    root = Path(__file__).resolve().parents[1] / "assets" / "bone_maps"
    for lay in layouts():
        assert (root / f"{lay.name}.json").read_text() == layout_to_json(lay)
        assert layout_from_json(root / f"{lay.name}.json") == lay


def test_user_bone_map_drives_a_user_rig(shared_data, tmp_path):
    from pathlib import Path

    rig = shared_data / "characters/extra/godot_male_base_mesh/male_base_mesh.glb"
    mine = json.loads((Path(__file__).resolve().parents[1] / "assets/bone_maps/rigify.json").read_text())
    mine["name"], mine["prefixes"] = "my_rig", [""]
    path = tmp_path / "my_rig.json"
    path.write_text(json.dumps(mine))
    c = load_character(rig, bone_map=path)
    assert c.canonical["head"] == "spine.005"
    del mine["joints"]["lknee"]
    path.write_text(json.dumps(mine))
    with pytest.raises(DualgaitInputError, match="lknee"):
        load_character(rig, bone_map=path)
