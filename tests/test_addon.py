"""The Blender add-on under the bpy module: import, overlay, latents, retargeting, errors, packaging."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from dualgait.cli import main

from tests.addon_fixtures import FLAGGED, make_result
from tests.helpers import CHAIN_BVH

REPO = Path(__file__).resolve().parents[1]
GODOT = "characters/extra/godot_male_base_mesh/male_base_mesh.glb"
COLLECTIONS = ("objects", "armatures", "actions", "cameras", "meshes", "materials", "images")


@pytest.fixture(scope="module")
def tracked(tmp_path_factory, tracking_model):
    """(result folder, truth.npz) of a short rendered walk, tracked (see tests/addon_fixtures.py)."""
    return make_result(tmp_path_factory.mktemp("addon_result"), tracking_model[0])


@pytest.fixture(scope="module")
def arrays(tracked):
    with np.load(tracked[0] / "result.npz") as d:
        out = {k: d[k] for k in d.files}
    with np.load(tracked[1]) as d:
        out["truth"] = d["joints"]
    return out


@pytest.fixture
def blank(bpy):
    """An empty scene with the add-on registered."""
    from dualgait import blender_addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    blender_addon.register()
    return bpy


def _import(bpy, tracked, **options):
    result, truth = tracked
    options.setdefault("truth_path", str(truth))
    assert bpy.ops.import_anim.dualgait_result(filepath=str(result), **options) == {"FINISHED"}
    return bpy.context.scene.dualgait


def _import_rig(bpy, path):
    before = {o.session_uid for o in bpy.data.objects}
    assert bpy.ops.import_scene.gltf(filepath=str(path), loglevel=50, disable_bone_shape=True) == \
        {"FINISHED"}
    return next(o for o in bpy.data.objects if o.session_uid not in before and o.type == "ARMATURE")


def _sample(bpy, armatures, joints, times):
    """World joint positions (T, J, 3), Blender frame, per armature: ``joints(ob, name)`` gives one."""
    from dualgait.blender_addon.layouts import CANONICAL_JOINTS

    scene = bpy.context.scene
    out = [[] for _ in armatures]
    for t in times:
        scene.frame_set(int(t), subframe=float(t % 1))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for k, arm in enumerate(armatures):
            ob = arm.evaluated_get(depsgraph)
            out[k].append([np.array(joints(ob, c)) for c in CANONICAL_JOINTS])
    return [np.array(o) for o in out]


def _to_blender(points):
    return np.asarray(points) @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]).T


def _snapshot(bpy):
    scene = bpy.context.scene
    blocks = {c: sorted(b.name for b in getattr(bpy.data, c)) for c in COLLECTIONS}
    actions = {o.name: o.animation_data.action.name if o.animation_data and o.animation_data.action
               else None for o in bpy.data.objects}
    settings = (scene.render.fps, scene.render.fps_base, scene.frame_start, scene.frame_end,
                scene.camera.name if scene.camera else None)
    return blocks, actions, settings


def test_bone_maps_are_a_copy_of_the_projects(bpy):
    from dualgait.blender_addon.layouts import MAPS_DIR, builtin_maps

    ours = sorted(p.name for p in MAPS_DIR.glob("*.json"))
    assert ours == sorted(p.name for p in (REPO / "assets" / "bone_maps").glob("*.json"))
    for name in ours:
        assert json.loads((MAPS_DIR / name).read_text()) == \
            json.loads((REPO / "assets" / "bone_maps" / name).read_text()), name
    assert list(builtin_maps()) == ["cmu_mb", "daz", "mixamo", "rigify"]


def test_bone_maps_resolve_as_the_render_package(bpy):
    from dualgait.blender_addon.layouts import detect
    from dualgait.render.motion.skeletons import detect_layout

    cmu = ["Hips", "LHipJoint", "RHipJoint", "Spine1", "Head", "LeftArm", "LeftForeArm", "LeftHand",
           "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg",
           "RightLeg", "RightFoot", "LeftToeBase"]
    mixamo = [f"mixamorig2:{n}" for n in cmu if "Joint" not in n and n != "Spine1"] + ["mixamorig2:Spine2"]
    rigify = [f"DEF-{n}" for n in ("spine", "spine.003", "spine.005", "upper_arm.L", "forearm.L", "hand.L",
                                   "upper_arm.R", "forearm.R", "hand.R", "thigh.L", "shin.L", "foot.L",
                                   "thigh.R", "shin.R", "foot.R", "toe.L")]
    for names in (cmu, mixamo, rigify):
        ours, theirs = detect(names), detect_layout(names)
        assert ours[0].name == theirs[0].name and ours[1] == theirs[1]


def test_import_gives_an_action_with_the_results_frames_and_fps(blank, tracked, arrays):
    settings = _import(blank, tracked, observation="BOTH")
    scene = blank.context.scene
    est, n = settings.estimate, len(arrays["phase"])
    action = est.animation_data.action
    assert tuple(action.frame_range) == (1.0, float(n))
    assert scene.render.fps / scene.render.fps_base == pytest.approx(float(arrays["fps"]))
    assert (scene.frame_start, scene.frame_end) == (1, n)
    assert est["dg_frames"] == n and est["dg_role"] == "estimate"
    assert settings.truth is not None and settings.truth["dg_role"] == "truth"
    assert scene.camera is not None and scene.camera.data.background_images[0].image is not None
    assert (scene.render.resolution_x, scene.render.resolution_y) == tuple(arrays["image_size"])
    kinds = sorted(o.type for o in blank.data.objects)
    assert kinds == ["ARMATURE", "ARMATURE", "CAMERA", "MESH", "MESH", "MESH"]  # + sticks, plane


def test_bones_sit_on_the_results_joints_within_a_centimetre(blank, tracked, arrays):
    from dualgait.blender_addon.truth import joint_position

    settings = _import(blank, tracked)
    frames = np.arange(0, len(arrays["phase"]), 4)
    est, true = _sample(blank, [settings.estimate, settings.truth], joint_position, frames + 1)
    err = np.linalg.norm(est - _to_blender(arrays["joints_world"][frames]), axis=2)
    assert err.max() < 0.01, f"estimate: max {err.max() * 1000:.3f} mm"
    err = np.linalg.norm(true - _to_blender(arrays["truth"][frames]), axis=2)
    assert err.max() < 0.01, f"truth: max {err.max() * 1000:.3f} mm"


def test_a_bvh_truth_is_timed_to_the_scene(blank, tracked):
    """The 120 fps source walk as the truth: its 240 frames span the result's 60 at 30 fps."""
    from dualgait.blender_addon.truth import joint_position

    settings = _import(blank, tracked, truth_path="")
    assert blank.ops.dualgait.import_truth(filepath=str(tracked[0].parent / "walk.bvh")) == {"FINISHED"}
    true = settings.truth
    assert true.name == "result truth" and true["dg_role"] == "truth"
    start, end = true.animation_data.action.frame_range
    assert start == 1 and end == pytest.approx(1 + 239 / 4, abs=0.01)
    (tru,) = _sample(blank, [true], joint_position, [1, 16, 31])
    thigh = np.linalg.norm(tru[:, 10] - tru[:, 9], axis=-1)  # a rigid bone of a real-size skeleton
    assert np.ptp(thigh) < 1e-3 and 0.3 < thigh[0] < 0.6


def test_latents_are_keyed_per_frame_and_summarised(blank, tracked, arrays):
    from dualgait.blender_addon.panel import frame_summary

    est = _import(blank, tracked).estimate
    err1 = json.loads((tracked[0] / "evaluation.json").read_text())["per_frame"]["err1_mm"]
    reason = json.loads(str(arrays["meta"]))["flags"][str(FLAGGED)]
    assert not arrays["valid"][FLAGGED] and reason
    shapes = json.loads(est["dg_shape_names"])
    for f in (0, FLAGGED, 33):
        blank.context.scene.frame_set(f + 1)
        assert est["dg_phase"] == pytest.approx(arrays["phase"][f], abs=1e-5)
        assert est["dg_view"] == pytest.approx(np.radians(arrays["view_deg"][f]), abs=1e-5)
        assert est["dg_gait_angle"] == pytest.approx(arrays["gait_angle"][f], abs=1e-5)
        assert est["dg_valid"] == float(arrays["valid"][f])
        for k, name in enumerate(shapes):
            assert est[f"dg_shape_{name}"] == pytest.approx(arrays["shape_weights"][f, k], abs=1e-5)
        lines = "\n".join(frame_summary(est, f + 1))
        if err1[f] is None:  # evaluate writes null (strict JSON) where it could not score a frame
            assert est["dg_err1_mm"] == -1.0 and "ERR-I  not evaluated" in lines
        else:  # it scores every frame, a flagged one too
            assert est["dg_err1_mm"] == pytest.approx(err1[f], abs=1e-3)
            assert f"ERR-I  {err1[f]:.0f} mm" in lines
        if f == FLAGGED:
            assert f"Flagged: {reason}" in lines
        else:
            assert "Flagged" not in lines
        assert f"View  {arrays['view_deg'][f]:.0f}" in lines
    assert est.id_properties_ui("dg_phase").as_dict()["subtype"] == "ANGLE"
    assert est["dg_err1_mm_mean"] == pytest.approx(np.mean([v for v in err1 if v is not None]), abs=1e-3)


def test_a_null_error_is_keyed_as_not_evaluated(blank, tracked, tmp_path):
    """Strict JSON writes a NaN error as null: keyed -1, shown "not evaluated", left out of the mean."""
    from dualgait.blender_addon.panel import frame_summary

    result = tmp_path / "result"
    shutil.copytree(tracked[0], result)
    report = json.loads((result / "evaluation.json").read_text())
    err1 = report["per_frame"]["err1_mm"]
    err1[FLAGGED] = None
    (result / "evaluation.json").write_text(json.dumps(report, allow_nan=False))
    est = _import(blank, (result, tracked[1])).estimate
    blank.context.scene.frame_set(FLAGGED + 1)
    lines = "\n".join(frame_summary(est, FLAGGED + 1))
    assert est["dg_err1_mm"] == -1.0
    assert "ERR-I  not evaluated" in lines and "Flagged: " in lines
    blank.context.scene.frame_set(FLAGGED + 2)
    assert est["dg_err1_mm"] == pytest.approx(err1[FLAGGED + 1], abs=1e-3)
    assert est["dg_err1_mm_mean"] == pytest.approx(np.mean([v for v in err1 if v is not None]), abs=1e-3)


def test_panel_draws(blank, tracked):
    from dualgait.blender_addon.panel import DUALGAIT_PT_panel

    class Layout:  # records what draw() asks for
        def __init__(self):
            self.calls = []

        def __getattr__(self, name):
            def call(*args, **kwargs):
                self.calls.append((name, args, kwargs))
                if name == "panel":
                    return Layout(), Layout()
                return self
            return call

    class Panel:
        layout = Layout()

    DUALGAIT_PT_panel.draw(Panel, blank.context)  # before an import: a hint
    _import(blank, tracked)
    Panel.layout = Layout()
    DUALGAIT_PT_panel.draw(Panel, blank.context)
    assert any(c[0] == "operator" for c in Panel.layout.calls)


def test_camera_reproduces_the_recorded_one(blank, tracked, arrays):
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    _import(blank, tracked, observation="PLANE")
    scene = blank.context.scene
    width, height = (int(v) for v in arrays["image_size"])
    plane = next(o for o in blank.data.objects if o.get("dg_role") == "silhouettes")
    for f in (0, 29, 59):
        scene.frame_set(f + 1)
        cam = scene.camera.evaluated_get(blank.context.evaluated_depsgraph_get())
        K, R, t = arrays["K"][f], arrays["R"][f], arrays["t"][f]
        points = arrays["joints_world"][f]
        c = points @ R.T + t
        uv = c[:, :2] / c[:, 2:] * np.diag(K)[:2] + K[:2, 2]
        ours = []
        for p in _to_blender(points):
            v = world_to_camera_view(scene, cam, Vector(p))
            ours.append((v.x * width, (1 - v.y) * height))
        assert np.abs(np.array(ours) - uv).max() < 0.01
        corners = [world_to_camera_view(scene, cam, plane.matrix_world @ v.co) for v in plane.data.vertices]
        np.testing.assert_allclose(sorted((round(v.x, 6), round(v.y, 6)) for v in corners),
                                   [(0, 0), (0, 1), (1, 0), (1, 1)], atol=1e-5)


def _retarget_and_compare(bpy, tracked, rig_path, bone_map):
    """Retarget the estimate onto the rig at ``rig_path``; return the measures the tests check."""
    from dualgait.blender_addon.truth import joint_position
    from dualgait.render.characters import load_character
    from dualgait.render.motion.bvh import read_bvh
    from dualgait.render.motion.fk import forward_kinematics
    from dualgait.render.retarget import build_bone_map, retarget

    settings = _import(bpy, tracked, truth_path="", observation="NONE", sticks=False)
    rig = _import_rig(bpy, rig_path)
    assert bpy.ops.dualgait.retarget(source=settings.estimate.name, target=rig.name,
                                     bone_map=bone_map) == {"FINISHED"}
    info = json.loads(rig["dg_retarget"])
    canon, scale = info["canonical"], info["scale"]

    def rig_joint(ob, c):
        return ob.matrix_world @ ob.pose.bones[canon[c]].head

    frames = np.arange(1, 61)
    est, = _sample(bpy, [settings.estimate], joint_position, frames)
    tgt, = _sample(bpy, [rig], rig_joint, frames)
    tgt /= scale
    character = load_character(rig_path)
    motion = read_bvh(tracked[0] / "estimated.bvh")
    # the render package's leg ratio: the character's legs over the estimate's skeleton's (the
    # tracker's reference skeleton, not the rendered walk's)
    assert scale == pytest.approx(build_bone_map(motion, character, forward_kinematics(motion).unit_m).scale,
                                  rel=1e-3)
    theirs = retarget(motion, character).positions
    theirs = _to_blender(theirs[:, [character.joint(c) for c in CANON15]]) / scale
    half = np.arange(1, 60.01, 0.5)
    est_half, = _sample(bpy, [settings.estimate], joint_position, half)
    tgt_half, = _sample(bpy, [rig], rig_joint, half)
    return est, tgt, theirs, est_half, tgt_half, scale


CANON15 = ("hip", "chest", "head", "lshoulder", "lelbow", "lhand", "rshoulder", "relbow", "rhand",
           "lthigh", "lknee", "lfoot", "rthigh", "rknee", "rfoot")
LIMBS = [(9, 10), (10, 11), (12, 13), (13, 14), (3, 4), (4, 5), (6, 7), (7, 8)]


def _limb_steps(points):
    """Per limb segment, the angle (deg) its direction turns from one sample to the next."""
    out = []
    for a, b in LIMBS:
        d = points[:, b] - points[:, a]
        d /= np.linalg.norm(d, axis=1)[:, None]
        out.append(np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1, 1))))
    return np.array(out)


def _check_retarget(est, tgt, theirs, est_half, tgt_half, legs_absolute):
    # the render package's retargeting, up to where the root sits (hip-relative, scaled): < 1 mm
    rel = (tgt - tgt[:, :1]) - (theirs - theirs[:, :1])
    assert np.linalg.norm(rel, axis=2).max() < 1e-3
    # each joint's path follows the estimate's within 3 cm once the rigs' anatomical offsets (its
    # constant displacement from the estimate's joint: where each rig puts hips, shoulders) are removed
    follow = np.linalg.norm((tgt - tgt.mean(axis=0)) - (est - est.mean(axis=0)), axis=2)
    assert follow.mean(axis=0).max() < 0.03, np.round(follow.mean(axis=0) * 100, 1)
    # the thighs' midpoint is where the estimate's is (scaled); legs absolute when proportions agree
    mid = lambda p: (p[:, 9] + p[:, 12]) / 2  # noqa: E731
    assert np.linalg.norm(mid(tgt) - mid(est), axis=1).max() < 1e-4
    legs = np.linalg.norm(tgt[:, 9:] - est[:, 9:], axis=2)
    if legs_absolute:
        assert legs.mean(axis=0).max() < 0.03, np.round(legs.mean(axis=0) * 100, 1)
    # feet on the floor where the estimate's are; stance feet slide no more than the estimate's
    # (a tracked estimate's stance foot slides a little: stance is where it moves at less than
    # half the walker's speed)
    feet = [11, 14]
    assert abs(tgt[:, feet, 2].min() - est[:, feet, 2].min()) < 0.03
    walker = np.linalg.norm(np.diff(est[:, 0, :2], axis=0), axis=1).mean() * 30
    assert walker > 0.5  # it walks
    for k in feet:
        v_est = np.linalg.norm(np.diff(est[:, k, :2], axis=0), axis=1) * 30
        v_tgt = np.linalg.norm(np.diff(tgt[:, k, :2], axis=0), axis=1) * 30
        stance = v_est < walker / 2
        assert stance.sum() > 10 and v_tgt[stance].mean() < v_est[stance].mean() + 0.1
    # no flips between keys: at half frames limbs turn as smoothly as the estimate's
    assert _limb_steps(tgt_half).max() < _limb_steps(est_half).max() + 3.0


def test_retarget_onto_a_shipped_character(blank, tracked):
    measures = _retarget_and_compare(blank, tracked, REPO / "assets" / "characters" / "male_average.glb",
                                     "AUTO")
    assert 1.0 < measures[-1] < 1.25  # legs x1.140 (the tracker's reference skeleton)
    _check_retarget(*measures[:-1], legs_absolute=True)


def test_retarget_onto_the_rigify_character(blank, tracked, shared_data):
    measures = _retarget_and_compare(blank, tracked, shared_data / GODOT, "rigify")
    assert 1.0 < measures[-1] < 1.3  # legs x1.174
    _check_retarget(*measures[:-1], legs_absolute=False)


def test_retarget_onto_a_copy_of_itself_is_the_identity(blank, tracked):
    """A BVH-imported target (Euler channels in each joint's order) reproduces the source exactly."""
    from dualgait.blender_addon.truth import joint_position

    settings = _import(blank, tracked, truth_path="", observation="NONE", sticks=False)
    est = settings.estimate
    blank.ops.import_anim.bvh(filepath=str(tracked[0] / "estimated.bvh"), global_scale=0.5 * 0.056444,
                              rotate_mode="NATIVE", axis_forward="-Z", axis_up="Y")
    copy = blank.context.view_layer.objects.active
    copy.animation_data_clear()
    copy.location = (3.0, 0.0, 0.0)
    assert blank.ops.dualgait.retarget(source=est.name, target=copy.name) == {"FINISHED"}
    assert copy.pose.bones["LeftUpLeg"].rotation_mode not in ("QUATERNION", "AXIS_ANGLE")
    a, b = _sample(blank, [est, copy], joint_position, np.arange(1, 61, 3))
    assert np.abs(b / 0.5 - a).max() < 1e-4  # the half-size copy walks the same path, scaled


def test_bone_map_saved_as_json_loads_back(blank, tracked, shared_data, tmp_path):
    from dualgait.blender_addon.layouts import load_map
    from dualgait.render.motion.skeletons import layout_from_json

    settings = _import(blank, tracked, truth_path="", observation="NONE", sticks=False)
    rig = _import_rig(blank, shared_data / GODOT)
    settings.target, settings.bone_map = rig, "rigify"
    path = tmp_path / "godot.json"
    assert blank.ops.dualgait.save_bone_map(filepath=str(path)) == {"FINISHED"}
    theirs = layout_from_json(path).resolve([b.name for b in rig.data.bones])
    assert theirs == load_map(path).resolve([b.name for b in rig.data.bones])
    assert theirs["hip"] == "spine" and theirs["lknee"] == "shin.L" and theirs["rtoe"] == "toe.R"
    settings.bone_map, settings.map_path = "FILE", str(path)
    assert blank.ops.dualgait.retarget() == {"FINISHED"}  # the panel's settings
    assert json.loads(rig["dg_retarget"])["bone_map"] == rig.name


def test_bad_inputs_are_operator_errors_and_leave_the_scene_as_it_was(blank, tracked, tmp_path):
    _import(blank, tracked, truth_path="", observation="NONE", sticks=False)
    rig = _import_rig(blank, REPO / "assets" / "characters" / "female_average.glb")
    before = _snapshot(blank)
    with pytest.raises(RuntimeError, match="no result.npz"):
        blank.ops.import_anim.dualgait_result(filepath=str(tmp_path))
    unknown = tmp_path / "unknown.bvh"
    unknown.write_text(CHAIN_BVH)
    with pytest.raises(RuntimeError, match="unknown skeleton"):
        blank.ops.import_anim.dualgait_result(filepath=str(tracked[0]), truth_path=str(unknown))
    with pytest.raises(RuntimeError, match="unknown skeleton"):
        blank.ops.dualgait.import_truth(filepath=str(unknown))
    no_legs = tmp_path / "no_legs.json"
    no_legs.write_text(json.dumps({"name": "arms", "joints": {"chest": "Spine1", "head": "Head"}}))
    with pytest.raises(RuntimeError, match="bone map lacks hip.*lthigh"):
        blank.ops.dualgait.retarget(target=rig.name, bone_map="FILE", map_path=str(no_legs))
    with pytest.raises(RuntimeError, match="finds no bone for hip"):
        blank.ops.dualgait.retarget(target=rig.name, bone_map="rigify")
    with pytest.raises(RuntimeError, match="no object named"):
        blank.ops.dualgait.retarget(target="nobody")
    assert _snapshot(blank) == before


def test_a_failure_half_way_removes_what_was_built(blank, tracked, monkeypatch):
    import dualgait.blender_addon.importer as importer
    import dualgait.blender_addon.retarget as retarget
    from dualgait.blender_addon.errors import AddonInputError

    real_truth, real_channels = importer.truth.import_truth, retarget._channels

    def truth_then_fail(*args, **kwargs):
        real_truth(*args, **kwargs)
        raise AddonInputError(None, "injected failure after the truth")

    rig = _import_rig(blank, REPO / "assets" / "characters" / "female_average.glb")
    before = _snapshot(blank)
    monkeypatch.setattr(importer.truth, "import_truth", truth_then_fail)
    with pytest.raises(RuntimeError, match="injected failure"):
        _import(blank, tracked, observation="BOTH")
    assert _snapshot(blank) == before
    monkeypatch.undo()
    est = _import(blank, tracked, truth_path="").estimate
    before = _snapshot(blank)
    calls = []

    def fail_on_the_tenth_bone(*args):
        calls.append(1)
        if len(calls) == 10:
            raise AddonInputError(None, "injected failure while keying")
        return real_channels(*args)

    monkeypatch.setattr(retarget, "_channels", fail_on_the_tenth_bone)
    with pytest.raises(RuntimeError, match="injected failure"):
        blank.ops.dualgait.retarget(source=est.name, target=rig.name)
    assert _snapshot(blank) == before
    assert rig.animation_data is None


def test_an_uncalibrated_result_walks_in_place_with_a_virtual_camera(blank, tmp_path, tracking_model):
    from dualgait.blender_addon.estimate import ANKLE_HEIGHT_M
    from dualgait.blender_addon.truth import joint_position
    from dualgait.render.motion.bvh import read_bvh

    result, _ = make_result(tmp_path, tracking_model[0], calibrated=False)
    with np.load(result / "result.npz") as d:
        joints, view, unit = d["joints"], d["view_deg"], json.loads(str(d["meta"]))["unit_m"]
    bvh = read_bvh(result / "estimated.bvh")
    root = bvh.values[:, [bvh.skeleton.channels[0].index(f"{a}position") for a in "XYZ"]] * unit
    assert np.ptp(root, axis=0).max() < 1e-6  # in place
    assert blank.ops.import_anim.dualgait_result(filepath=str(result / "result.npz"),
                                                 observation="BOTH") == {"FINISHED"}
    est = blank.context.scene.dualgait.estimate
    assert not est["dg_calibrated"] and "dg_err1_mm" not in est
    frames = np.arange(0, 60, 6)
    ours, = _sample(blank, [est], joint_position, frames + 1)
    expected = _to_blender(joints[frames] + root[0]) + [0, 0, est.location.z]
    assert np.linalg.norm(ours - expected, axis=2).max() < 0.01
    assert ours[:, [11, 14], 2].min() == pytest.approx(ANKLE_HEIGHT_M, abs=0.02)
    scene = blank.context.scene
    for f in (0, 40):
        scene.frame_set(f + 1)
        cam = scene.camera.evaluated_get(blank.context.evaluated_depsgraph_get()).matrix_world.translation
        hip = est.evaluated_get(blank.context.evaluated_depsgraph_get()).pose.bones["Hips"].head
        d = cam - est.matrix_world @ hip
        assert np.degrees(np.arctan2(d.x, -d.y)) % 360 == pytest.approx(view[f], abs=0.1)


def test_unregister_then_register_twice(blank, tracked):
    from dualgait import blender_addon

    menu = blank.types.TOPBAR_MT_file_import
    blender_addon.unregister()
    assert "dualgait" not in blank.types.Scene.bl_rna.properties
    assert not hasattr(blank.types, "DUALGAIT_PT_panel")
    assert not hasattr(blank.types, "IMPORT_ANIM_OT_dualgait_result")
    assert blender_addon.menu_func_import not in menu._dyn_ui_initialize()
    blender_addon.unregister()  # a second unregister is harmless
    blender_addon.register()
    blender_addon.register()
    assert [f for f in menu._dyn_ui_initialize() if f is blender_addon.menu_func_import] == \
        [blender_addon.menu_func_import]
    assert _import(blank, tracked).estimate is not None


def test_addon_build_makes_a_zip_blenders_validator_accepts(bpy, tmp_path, capsys):
    from dualgait.cli.addon import TAGS, TOOL, blender_root

    out = tmp_path / "dualgait.zip"
    assert main(["addon", "build", "--out", str(out)]) == 0
    assert "validated" in capsys.readouterr().out
    root = blender_root()
    run = subprocess.run([sys.executable, str(root / TOOL), "validate", str(out),
                          f"--valid-tags={root / TAGS}"], capture_output=True, text=True)
    assert run.returncode == 0 and "Success" in run.stdout, run.stdout + run.stderr
    with zipfile.ZipFile(out) as z:
        names = set(z.namelist())
        assert {"blender_manifest.toml", "__init__.py", "retarget.py"} <= names
        assert not any("__pycache__" in n for n in names)
        for path in (REPO / "assets" / "bone_maps").glob("*.json"):
            assert z.read(f"bone_maps/{path.name}") == path.read_bytes()


INSTALL = """
import sys, bpy
zip_path, result = sys.argv[-2:]
assert bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                enable_on_install=True) == {"FINISHED"}
assert "bl_ext.user_default.dualgait" in sys.modules
assert bpy.ops.import_anim.dualgait_result(filepath=result) == {"FINISHED"}
print("estimate:", bpy.context.scene.dualgait.estimate.name)
"""


def test_the_zip_installs_as_an_extension_and_imports_a_result(bpy, tracked, tmp_path):
    """In a throw-away Blender (its user folders in tmp_path), as a user would install it."""
    out = tmp_path / "dualgait.zip"
    assert main(["addon", "build", "--out", str(out)]) == 0
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")}
    run = subprocess.run([sys.executable, "-c", INSTALL, str(out), str(tracked[0])], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and "estimate: result estimate" in run.stdout, run.stdout + run.stderr
    assert (tmp_path / "user" / "extensions" / "user_default" / "dualgait" / "bone_maps").is_dir()


def test_addon_commands_need_bpy(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "bpy" else real(name, *a))
    assert main(["addon", "build", "--out", str(tmp_path / "x.zip")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dualgait: error:") and "bpy" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.zip").exists()


def test_addon_preview_shows_the_estimate_over_the_silhouette(bpy, tracked, tmp_path, capsys):
    result, truth = tracked
    out = tmp_path / "preview.png"
    assert main(["addon", "preview", str(result), "--out", str(out), "--frame", "20",
                 "--truth", str(truth)]) == 0
    assert "frame 20" in capsys.readouterr().out
    image = cv2.imread(str(out)).astype(int)  # BGR
    b, g, r = image[..., 0], image[..., 1], image[..., 2]
    mask = cv2.imread(str(result / "silhouettes" / "00020.png"), cv2.IMREAD_GRAYSCALE) > 127
    assert image.shape[:2] == mask.shape
    green = (g > 180) & (g > r + 60) & (g > b + 60)  # linear (0.1, 0.85, 0.2) shows as sRGB (89, 237, 124)
    red = (r > 180) & (r > g + 60) & (r > b + 60)
    white, dark = (b > 200) & (g > 200) & (r > 200), (b < 40) & (g < 40) & (r < 40)
    assert green.sum() > 500 and red.sum() > 500  # the estimate and the truth are drawn
    assert white[mask].mean() > 0.3 and white[~mask].sum() < 0.01 * white.sum()  # the silhouette shows
    assert (~dark)[mask].mean() > 0.99  # nothing of the silhouette is lost
    near = cv2.dilate(mask.astype(np.uint8), np.ones((25, 25), np.uint8)) > 0
    assert green[near].sum() > 0.95 * green.sum()  # the estimate sits on the silhouette
    for k in (19, 21):  # and it is this frame's silhouette, not a neighbour's
        other = cv2.imread(str(result / "silhouettes" / f"{k:05d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        assert (white & ~other).sum() > 20 * (white & ~mask).sum() + 50


def test_addon_preview_of_a_folder_without_a_result_is_an_error(bpy, tmp_path, capsys):
    assert main(["addon", "preview", str(tmp_path), "--out", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    assert "no result.npz" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.png").exists()
