"""Our linear blend skinning against Blender's Armature modifier on the same retargeted pose."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.render.characters import default_characters, load_character
from dualgait.render.motion.walks import load_walk
from dualgait.render.retarget import retarget
from dualgait.render.skinning import ground, skin

CHARACTERS = ["male_average", "female_short_heavy"]
FRAMES = [0, 7, 15, 22]  # of a 30-pose cycle: both double supports and both swings
TOLERANCE_M = 5e-3


@pytest.fixture(scope="module")
def cycle():
    return load_walk(default_motions()[0]).cycles[0].motion


def _pose_and_skins(character, motion):
    """numpy and Blender skinned vertices (len(FRAMES), V, 3) of the cycle on ``character``."""
    from dualgait.render.blender_rig import blender_skin, character_glb

    pose = ground(character, retarget(motion, character))
    ours = skin(character, pose, dtype=np.float64)[FRAMES]
    theirs = blender_skin(character_glb(character), character, pose, FRAMES)
    return ours, theirs


@pytest.mark.parametrize("name", CHARACTERS)
def test_blender_skinning_agrees_with_numpy(bpy, cycle, name):
    path = next(p for p in default_characters() if p.name == f"{name}_rig.npz")
    character = load_character(path)
    ours, theirs = _pose_and_skins(character, cycle)
    assert theirs.shape == ours.shape == (len(FRAMES),) + character.vertices.shape
    moved = np.linalg.norm(ours - character.vertices, axis=2).max(axis=1)
    assert moved.min() > 0.2, "the pose should move the mesh well away from its rest"
    err = np.linalg.norm(theirs - ours, axis=2).max(axis=1)
    assert err.max() < TOLERANCE_M, f"{name}: max per frame (mm) {(err * 1000).round(3)}"


def test_rotated_glb_character_agrees(bpy, cycle, shared_data):
    """A glTF whose rig load_character turns into our frame (the Godot base mesh)."""
    path = shared_data / "characters/extra/godot_male_base_mesh/male_base_mesh.glb"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    character = load_character(path)
    ours, theirs = _pose_and_skins(character, cycle)
    err = np.linalg.norm(theirs - ours, axis=2).max()
    assert err < TOLERANCE_M, f"godot: max {err * 1000:.3f} mm"


def test_glb_of_an_npz_character():
    from dualgait.render.blender_rig import character_glb

    path = default_characters()[0]
    assert character_glb(load_character(path)) == path.with_name(
        path.name.replace("_rig.npz", ".glb"))
