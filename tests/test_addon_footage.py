"""Real footage back in Blender: an uncalibrated video track over its video, every person as a rig."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from dualgait.cli import main

TRACK = ["--particles", "30", "--algorithm", "alg1", "--quiet"]
DILATE = 0.1  # of the person's pixel height: the silhouette grown by this, to hold the stick figure


@pytest.fixture(scope="module")
def demo1(tmp_path_factory, tracking_model, shared_data):
    """demo1.mp4 (one walker, phone camera, no calibration) copied beside its result, tracked."""
    root = tmp_path_factory.mktemp("demo1")
    video = root / "footage" / "demo1.mp4"
    video.parent.mkdir()
    shutil.copy(shared_data / "real" / "video" / "demo1.mp4", video)
    assert main(["track", str(tracking_model[1]), str(video), "--out", str(root / "footage" / "result"),
                 *TRACK]) == 0
    return root / "footage" / "result", video


@pytest.fixture
def blank(bpy):
    from dualgait import blender_addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    blender_addon.register()
    return bpy


def _arrays(result):
    with np.load(result / "result.npz") as d:
        return {k: d[k] for k in d.files}


def _footage_masks(result, a):
    """The silhouettes (F, H, W) where they lie in the footage, grown by DILATE of the person's height."""
    width, height = json.loads(str(a["meta"]))["source"]["size"]
    out = np.zeros((len(a["phase"]), height, width), bool)
    grow = max(3, int(DILATE * np.nanmedian(a["image_height"]))) | 1
    for f in range(len(out)):
        m = cv2.imread(str(result / "silhouettes" / f"{f:05d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        x, y = np.round(a["image_offset"][f]).astype(int)
        sy, sx = max(0, -y), max(0, -x)
        ey, ex = min(m.shape[0], height - y), min(m.shape[1], width - x)
        out[f, y + sy:y + ey, x + sx:x + ex] = m[sy:ey, sx:ex]
        out[f] = cv2.dilate(out[f].astype(np.uint8), np.ones((grow, grow), np.uint8)) > 0
    return out


def _projected(bpy, armatures, frames):
    """Per armature the canonical joints (T, 15, 2) in pixels through the scene camera, Blender frames."""
    from bpy_extras.object_utils import world_to_camera_view
    from dualgait.blender_addon.layouts import CANONICAL_JOINTS
    from dualgait.blender_addon.truth import joint_position
    from mathutils import Vector

    scene = bpy.context.scene
    w, h = scene.render.resolution_x, scene.render.resolution_y
    out = [[] for _ in armatures]
    for t in frames:
        scene.frame_set(int(t))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        cam = scene.camera.evaluated_get(depsgraph)
        for k, arm in enumerate(armatures):
            ob = arm.evaluated_get(depsgraph)
            pts = [world_to_camera_view(scene, cam, Vector(joint_position(ob, c))) for c in CANONICAL_JOINTS]
            out[k].append([(v.x * w, (1 - v.y) * h) for v in pts])
    return [np.array(o) for o in out]


def _inside(masks, uv):
    """Whether each point (F, J, 2) falls on its frame's mask (F, H, W)."""
    p = np.floor(uv).astype(int)
    f = np.broadcast_to(np.arange(len(uv))[:, None], p.shape[:2])
    ok = (p[..., 0] >= 0) & (p[..., 1] >= 0) & (p[..., 0] < masks.shape[2]) & (p[..., 1] < masks.shape[1])
    hit = np.zeros(p.shape[:2], bool)
    hit[ok] = masks[f[ok], p[ok][:, 1], p[ok][:, 0]]
    return hit


def test_a_video_result_records_its_footage_and_a_fitted_camera(demo1):
    result, video = demo1
    a = _arrays(result)
    meta = json.loads(str(a["meta"]))
    assert "K" not in a and not meta["calibrated"]  # a fitted camera is not a calibration
    assert meta["source"]["kind"] == "video" and meta["source"]["relative"] == "../demo1.mp4"
    assert meta["source"]["size"] == [720, 1280] and meta["source"]["rotation_deg"] == 0
    assert meta["placement"]["focal"] == "assumed"
    frames = a["image_frames"]
    assert np.array_equal(frames, frames[0] + np.arange(len(frames)))  # consecutive video frames
    valid = a["valid"]
    assert np.isfinite(a["image_box"][valid]).all() and np.isnan(a["image_height"][~valid]).all()
    # one static camera, the walk on its ground: the feet near y = 0 where the person is measured
    assert a["fit_K"].shape == (3, 3) and 0.5 < meta["placement"]["camera_height_m"] < 3.0
    assert abs(np.min(a["fit_joints_world"][..., 1]) - 0.08) < 0.01  # ankles an ankle's height up


def test_importing_a_video_result_puts_the_estimate_on_the_person_over_the_video(blank, demo1):
    result, video = demo1
    a = _arrays(result)
    assert blank.ops.import_anim.dualgait_result(filepath=str(result), observation="BACKGROUND") == \
        {"FINISHED"}
    scene = blank.context.scene
    bg = scene.camera.data.background_images[0]
    assert bg.source == "MOVIE_CLIP" and bg.clip is not None
    assert blank.path.abspath(bg.clip.filepath) == str(video.resolve())
    # Blender frame s shows video frame s - frame_start + frame_offset: frame 1 is the result's first
    assert (bg.clip.frame_start, bg.clip.frame_offset) == (1, int(a["image_frames"][0]))
    assert scene.render.fps / scene.render.fps_base == pytest.approx(float(a["fps"]), rel=1e-6)
    assert (scene.render.resolution_x, scene.render.resolution_y) == (720, 1280)
    frames = np.flatnonzero(a["valid"])
    (uv,) = _projected(blank, [scene.dualgait.estimate], frames + 1)
    share = _inside(_footage_masks(result, a)[frames], uv).mean()
    print(f"joints in the dilated silhouette: {share:.1%} of {uv.shape[0] * uv.shape[1]}")
    assert share >= 0.9


def test_a_moved_result_finds_its_video_beside_it(blank, demo1, tmp_path):
    result, video = demo1
    moved = tmp_path / "moved"
    shutil.copytree(result.parent, moved)  # the result folder and its video beside it
    from dualgait.blender_addon.results import read_result

    assert read_result(moved / "result").footage == (moved / "demo1.mp4").resolve()
    assert blank.ops.import_anim.dualgait_result(filepath=str(moved / "result")) == {"FINISHED"}
    clip = blank.context.scene.camera.data.background_images[0].clip
    assert blank.path.abspath(clip.filepath) == str((moved / "demo1.mp4").resolve())


def test_addon_preview_draws_the_estimate_over_the_video_frame(bpy, demo1, tmp_path, capfd):
    """Three frames of the walk (its quartiles): each picture is the video frame with the estimate
    drawn over it, and the drawn estimate lies in the dilated silhouette (pooled over the frames)."""
    result, video = demo1
    a = _arrays(result)
    used = np.flatnonzero(a["valid"])
    inside, drawn_px = 0, 0
    for frame in used[[len(used) // 4, len(used) // 2, 3 * len(used) // 4]]:
        out = tmp_path / f"frame{frame}.png"
        assert main(["addon", "preview", str(result), "--out", str(out), "--frame", str(frame)]) == 0
        printed = capfd.readouterr()
        assert printed.err == "" and len(printed.out.strip().splitlines()) == 1  # one line, no EGL chatter
        assert "over the footage" in printed.out
        image = cv2.imread(str(out)).astype(int)
        capture = cv2.VideoCapture(str(video))
        capture.set(cv2.CAP_PROP_POS_FRAMES, int(a["image_frames"][frame]))
        footage = capture.read()[1].astype(int)
        capture.release()
        b, g, r = image[..., 0], image[..., 1], image[..., 2]
        green = (g > 180) & (g > r + 60) & (g > b + 60)
        assert green.sum() > 300
        drawn = cv2.dilate(green.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        assert np.abs(image - footage)[~drawn].mean() < 2  # elsewhere the picture is the video frame
        inside += int(_footage_masks(result, a)[frame][green].sum())
        drawn_px += int(green.sum())
    print(f"estimate pixels in the dilated silhouette: {inside / drawn_px:.1%} over 3 frames")
    assert inside / drawn_px >= 0.9


@pytest.fixture(scope="module")
def demo4(tmp_path_factory, tracking_model, shared_data):
    """demo4.mp4 (two walkers, one after the other), every person tracked."""
    out = tmp_path_factory.mktemp("demo4") / "people"
    assert main(["track", str(tracking_model[1]), str(shared_data / "real" / "video" / "demo4.mp4"),
                 "--out", str(out), "--all-people", *TRACK]) == 0
    return out


def test_two_people_import_as_two_rigs_following_their_own_people(blank, demo4):
    people = json.loads((demo4 / "people.json").read_text())["people"]
    assert len(people) == 2
    assert blank.ops.import_anim.dualgait_result(filepath=str(demo4), observation="BACKGROUND") == \
        {"FINISHED"}
    arms = sorted((o for o in blank.data.objects if o.get("dg_role") == "estimate"), key=lambda o: o.name)
    assert [o.name for o in arms] == ["person_1 estimate", "person_2 estimate"]
    assert [o["dg_person"] for o in arms] == [1, 2]
    assert len([o for o in blank.data.objects if o.type == "CAMERA"]) == 1  # one camera, one ground
    colours = {tuple(m.diffuse_color) for o in blank.data.objects if o.name.endswith("sticks")
               for m in o.data.materials}
    assert len(colours) == 2
    first = min(p["first_frame"] for p in people)  # Blender frame 1 is the earliest person's first
    scene = blank.context.scene
    assert scene.frame_end == max(p["last_frame"] for p in people) - first + 1
    assert scene.camera.data.background_images[0].clip.frame_offset == first
    for arm, person in zip(arms, people):
        a = _arrays(demo4 / f"person_{person['id']}")
        assert int(a["image_frames"][0]) == person["first_frame"]
        boxes = np.array([f["box"] for f in person["frames"]])  # x, y, w, h per video frame
        (uv,) = _projected(blank, [arm], np.array([f["frame"] for f in person["frames"]]) - first + 1)
        hip = uv[:, 0]
        inside = (hip[:, 0] >= boxes[:, 0]) & (hip[:, 0] <= boxes[:, 0] + boxes[:, 2]) & \
            (hip[:, 1] >= boxes[:, 1]) & (hip[:, 1] <= boxes[:, 1] + boxes[:, 3])
        print(f"person {person['id']}: hip in its box on {inside.mean():.1%} of {len(inside)} frames")
        assert inside.mean() >= 0.95


def test_the_report_shows_each_person_over_the_footage(demo4):
    text = (demo4 / "report.html").read_text()
    assert text.count("<h2>person ") == 2 and text.count("data:image/png;base64,") == 2
    assert "camera fitted to it" in text


def test_each_person_retargets_onto_their_own_rig(blank, demo4):
    from dualgait.blender_addon.truth import joint_position

    from tests.test_addon import REPO, _import_rig, _sample

    assert blank.ops.import_anim.dualgait_result(filepath=str(demo4), observation="NONE") == {"FINISHED"}
    for pid in (1, 2):
        est = blank.data.objects[f"person_{pid} estimate"]
        rig = _import_rig(blank, REPO / "assets" / "characters" / "male_average.glb")
        assert blank.ops.dualgait.retarget(source=est.name, target=rig.name, bone_map="AUTO") == {"FINISHED"}
        info = json.loads(rig["dg_retarget"])
        canon, scale = info["canonical"], info["scale"]
        frames = np.arange(1, 80, 7) + est["dg_start"]
        ours, = _sample(blank, [est], joint_position, frames)
        theirs, = _sample(blank, [rig], lambda ob, c: ob.matrix_world @ ob.pose.bones[canon[c]].head, frames)
        mid = lambda p: (p[:, 9] + p[:, 12]) / 2  # noqa: E731
        # the rig's thighs' midpoint walks the estimate's placed path on the video (scaled by the legs)
        assert np.linalg.norm(mid(theirs) / scale - mid(ours), axis=1).max() < 1e-3


def test_addon_preview_of_two_people_draws_both_over_the_video(bpy, demo4, tmp_path, capsys):
    people = json.loads((demo4 / "people.json").read_text())["people"]
    first = min(p["first_frame"] for p in people)
    both = (max(p["first_frame"] for p in people) + min(p["last_frame"] for p in people)) // 2
    out = tmp_path / "both.png"
    assert main(["addon", "preview", str(demo4), "--out", str(out), "--frame", str(both - first),
                 "--silhouettes"]) == 0
    assert "2 people's estimates" in capsys.readouterr().out
    b, g, r = cv2.imread(str(out)).astype(int).transpose(2, 0, 1)
    green = (g > 180) & (g > r + 60) & (g > b + 60)  # person 1: (0.1, 0.85, 0.2) linear
    blue = (b > 200) & (b > r + 80) & (g > r + 40)  # person 2: (0.1, 0.45, 1.0) linear
    assert green.sum() > 100 and blue.sum() > 100


def _walker_seen(camera_height, pitch_deg, focal, size=(1280, 720), hip_ratio=0.5, n=60):
    """A stand-in result: a walker crossing the view and coming nearer, measured through a known camera."""
    from types import SimpleNamespace

    from dualgait.track.placement import pitched_rotation

    R = pitched_rotation(np.radians(pitch_deg))
    centre = np.array([0.0, camera_height, 0.0])
    joints = np.zeros((n, 15, 3))
    joints[:, 11:15:3, 1] = -0.82  # ankles: the hip 0.9 m above the floor in place
    hip_y = 0.08 + 0.82
    s = np.linspace(0, 1, n)
    hip = np.column_stack([-1.5 + 3 * s, np.full(n, hip_y), 9.0 - 4 * s])
    cam = (hip - centre) @ R.T
    uv = cam[:, :2] / cam[:, 2:] * focal + np.array(size) / 2
    height = focal * hip_y / hip_ratio / cam[:, 2]
    image = {"image_hip": uv, "image_height": height}
    return SimpleNamespace(image=image, joints=joints, meta={"hip_ratio": hip_ratio}), hip


def test_the_fitted_camera_is_the_one_that_saw_the_walker():
    from dualgait.track.placement import fit_camera

    for height, pitch in ((1.4, 15.0), (4.0, 35.0), (0.6, -5.0)):
        walker, _ = _walker_seen(height, pitch, 900.0)
        cam = fit_camera([walker], (1280, 720), focal=900.0)
        assert cam.camera_height_m == pytest.approx(height, abs=0.02) and cam.focal_given
        assert cam.pitch_deg == pytest.approx(pitch, abs=0.25)  # the search's step
    walker, _ = _walker_seen(1.4, 15.0, 900.0)
    with pytest.raises(ValueError, match="focal"):
        fit_camera([walker], (1280, 720), focal=-1.0)


def test_focal_is_the_given_one(demo1):
    from dualgait.track.placement import place_results
    from dualgait.track.result import load_result

    result = load_result(demo1[0])
    camera = place_results([result], focal=1500.0)
    assert result.meta["placement"]["focal"] == "given" and result.placement["fit_K"][0, 0] == 1500.0
    assert camera.K[0, 0] == 1500.0 and camera.K[1, 1] == 1500.0
