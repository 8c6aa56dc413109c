"""Static world cameras, per-frame visibility and RGB composites from ``render sequence``."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.render.camera import static_eye
from dualgait.render.characters import default_characters
from dualgait.render.sequence import SceneSpec, SequenceCamera, render_sequence

MOTION = default_motions()[0]
CHARACTER = next(p for p in default_characters() if p.name.startswith("female_average"))
FPS = 10.0  # a short sequence: 35 frames of the default gait
MIN_IOU = 0.97


def _read(folder: Path) -> np.ndarray:
    return np.array([cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) > 127
                     for p in sorted(folder.glob("*.png"))])


def _video(path: Path) -> np.ndarray:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame[:, :, ::-1])
    cap.release()
    return np.array(frames)


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a & b).sum(axis=(-2, -1)) / np.maximum((a | b).sum(axis=(-2, -1)), 1)


@pytest.fixture(scope="module")
def background(tmp_path_factory) -> Path:
    """A textured 'street' image: grey-green gradient with seeded blotches (no shared data)."""
    rng = np.random.default_rng(3)
    h, w = 240, 320
    y = np.linspace(0, 1, h)[:, None, None]
    img = (np.array([90, 120, 80]) * (1 - y) + np.array([150, 150, 140]) * y) * np.ones((1, w, 1))
    img += cv2.GaussianBlur(rng.normal(0, 25, (h, w, 3)), (0, 0), 4)
    path = tmp_path_factory.mktemp("bg") / "street.png"
    cv2.imwrite(str(path), np.clip(img, 0, 255).astype(np.uint8))
    return path


@pytest.fixture(scope="module")
def crossing(tmp_path_factory):
    """A side-on static camera 4 m away with a narrow lens: the walker enters and leaves."""
    out = tmp_path_factory.mktemp("crossing")
    spec = SequenceCamera(static_view_deg=90, distance=4.0, height_m=1.2, size=(320, 240),
                          focal_px=300.0)
    render_sequence(MOTION, CHARACTER, out, spec, fps=FPS, progress=False)
    return out, dict(np.load(out / "truth.npz"))


def test_static_camera_hip_moves_across_the_image_and_view_is_the_geometry(crossing):
    out, truth = crossing
    n = truth["K"].shape[0]
    assert truth["R"].shape == (n, 3, 3) and truth["t"].shape == (n, 3)
    assert np.ptp(truth["R"], axis=0).max() == 0 and np.ptp(truth["t"], axis=0).max() == 0
    assert truth["image_size"].tolist() == [320, 240]
    # the projected hip crosses most of the image, monotonically (the walk is straight)
    x = truth["hip2d"][:, 0]
    assert np.ptp(x) > 0.8 * 320 and np.all(np.diff(x) * np.sign(x[-1] - x[0]) > 0)
    # the hip the truth projects is where the silhouette is
    frames = _read(out / "frames")
    mid = n // 2
    cols = np.flatnonzero(frames[mid].any(axis=0))
    assert cols[0] < x[mid] < cols[-1]
    # view angle: the camera's bearing from the hip less the direction the walker moves
    eye = -np.einsum("fji,fj->fi", truth["R"], truth["t"])
    hip = truth["hip3d"]
    bearing = np.degrees(np.arctan2(eye[:, 0] - hip[:, 0], eye[:, 2] - hip[:, 2]))
    step = hip[-1] - hip[0]
    walking = np.degrees(np.arctan2(step[0], step[2]))
    geometric = (bearing - walking) % 360
    err = (truth["view_deg"] - geometric + 180) % 360 - 180
    assert np.abs(err).max() < 6.0, "view_deg against bearing minus walking direction"
    assert abs(truth["view_deg"][mid] - 90) < 1e-6, "the asked view at the middle of the walk"
    assert np.ptp(truth["view_deg"]) > 30, "a static camera sees the view change along the path"


def test_visibility_truth_records_leaving_and_cut_frames(crossing):
    out, truth = crossing
    frames = _read(out / "frames")
    area = frames.sum(axis=(1, 2))
    edge = frames[:, 0].any(1) | frames[:, -1].any(1) | frames[:, :, 0].any(1) | frames[:, :, -1].any(1)
    assert np.array_equal(truth["cut"], edge) and truth["cut"][0] and truth["cut"][-1]
    assert not truth["cut"][len(area) // 2]
    assert np.array_equal(truth["in_image"], area > 0)
    inside = ~truth["cut"]
    assert np.allclose(truth["visible"][inside], 1.0)
    # a walker half out of the image is seen in part, not counted as whole
    assert truth["visible"][-1] < 0.8 and truth["visible"][0] < 0.9
    assert np.all((truth["visible"] > 0) & (truth["visible"] <= 1))
    for f in (0, len(area) // 2, len(area) - 1):
        rows, cols = np.flatnonzero(frames[f].any(1)), np.flatnonzero(frames[f].any(0))
        assert truth["box"][f].tolist() == [cols[0], rows[0], cols[-1] + 1, rows[-1] + 1]
    # the share seen against the silhouette on a sensor three times as wide and tall
    from dualgait.render.backends.raster import render_masks
    from dualgait.render.camera import Camera
    from dualgait.render.characters import load_character
    from dualgait.render.people import walk_motion
    from dualgait.render.retarget import retarget
    from dualgait.render.skinning import ground, skin

    character = load_character(CHARACTER)
    pose = ground(character, retarget(walk_motion(MOTION, FPS)[1], character))
    ends = [0, len(area) - 1]
    verts = skin(character, pose)[ends]
    K = truth["K"][0].copy()
    K[:2, 2] += [320, 240]
    big = Camera(K, truth["R"][0], truth["t"][0], 960, 720)
    whole = render_masks(verts, character.faces, [big, big], closed=True).sum(axis=(1, 2))
    assert np.allclose(truth["visible"][ends], area[ends] / whole, rtol=0.02)
    assert truth["people_visible"].shape == (1, len(area))
    assert np.array_equal(truth["people_visible"][0], truth["visible"])
    assert truth["subject"] == 0 and truth["people_motion"].tolist() == [MOTION.stem]


def test_elevated_camera_and_subject_size(tmp_path):
    spec = SequenceCamera(static_view_deg=30, distance=8.0, elevation_deg=35.0, size=(320, 240),
                          subject_px=120.0)
    render_sequence(MOTION, CHARACTER, tmp_path, spec, fps=FPS, progress=False)
    truth = np.load(tmp_path / "truth.npz")
    mid = truth["K"].shape[0] // 2
    assert abs(truth["elevation_deg"][mid] - 35.0) < 1e-6
    eye = -truth["R"][mid].T @ truth["t"][mid]
    d = eye - truth["hip3d"]
    along = np.degrees(np.arcsin(d[:, 1] / np.linalg.norm(d, axis=1)))
    assert np.allclose(truth["elevation_deg"], along) and np.ptp(along) > 5, "changes along the path"
    assert abs(truth["view_deg"][mid] - 30.0) < 1e-6
    # the optical axis looks down 35 deg at the hip at the middle of the walk
    assert abs(np.degrees(np.arcsin(-truth["R"][mid, 2, 1])) - 35.0) < 1e-6
    mask = _read(tmp_path / "frames")[mid]
    rows = np.flatnonzero(mask.any(axis=1))
    # the foreshortening from above is in the focal length; a walking pose stands a little
    # lower than the rest pose's stature, and the feet reach out in front and behind
    assert 0.9 * 120 < rows[-1] - rows[0] + 1 < 1.08 * 120


def _elevated_frames(n: int = 3):
    """A few frames of the walk and the elevated static cameras of ``render sequence``."""
    from dualgait.render.characters import load_character
    from dualgait.render.motion.local import walking_heading
    from dualgait.render.people import walk_motion
    from dualgait.render.retarget import retarget
    from dualgait.render.sequence import sequence_cameras
    from dualgait.render.skinning import ground, skin

    character = load_character(CHARACTER)
    _, motion = walk_motion(MOTION, FPS)
    pose = ground(character, retarget(motion, character))
    hip = pose.positions[:, character.joint("hip")]
    spec = SequenceCamera(static_view_deg=120, distance=7.0, elevation_deg=30.0, size=(200, 150),
                          focal_px=400.0)
    cams = sequence_cameras(hip, walking_heading(motion), FPS, spec, character.stature)
    pick = np.linspace(5, len(cams) - 6, n).astype(int)
    return skin(character, pose)[pick], character.faces, [cams[k] for k in pick]


def test_elevated_camera_bpy_agrees_with_raster(bpy):
    from dualgait.render.backends import get_backend

    vertices, faces, cams = _elevated_frames()
    ours = get_backend("bpy")(vertices, faces, cams, closed=True)
    ref = get_backend("raster")(vertices, faces, cams, closed=True)
    assert ref.sum(axis=(1, 2)).min() > 500
    assert iou(ours, ref).min() >= MIN_IOU, iou(ours, ref)


def test_elevated_camera_pyrender_agrees_with_raster():
    if importlib.util.find_spec("pyrender") is None:
        if os.environ.get("DUALGAIT_REQUIRE_PYRENDER") == "1":
            pytest.fail("pyrender is required here (DUALGAIT_REQUIRE_PYRENDER=1) but missing")
        pytest.skip("pyrender not available")
    from dualgait.render.backends import get_backend

    vertices, faces, cams = _elevated_frames()
    try:
        ours = get_backend("pyrender")(vertices, faces, cams, closed=True)
    except ImportError as err:  # no OSMesa/EGL library
        if os.environ.get("DUALGAIT_REQUIRE_PYRENDER") == "1":
            raise
        pytest.skip(f"the pyrender backend ({err})")
    ref = get_backend("raster")(vertices, faces, cams, closed=True)
    assert iou(ours, ref).min() >= MIN_IOU, iou(ours, ref)


def test_zbuffer_coverage_is_the_silhouette():
    """The colour path's per-person coverage equals the silhouette rasterizer's masks."""
    from dualgait.render.backends.raster import render_fragments, render_masks

    vertices, faces, cams = _elevated_frames()
    masks = render_masks(vertices, faces, cams, closed=True)
    for v, c, m in zip(vertices, cams, masks):
        frags = render_fragments(v, faces, np.zeros(len(faces), int), 1, c,
                                 outward=np.ones(len(faces), bool))
        assert iou(frags.coverage[0], m) >= 0.995
        assert frags.pixel.size == m.sum() and np.allclose(frags.bary.sum(axis=1), 1)
        assert np.all(frags.bary >= -1e-6) and np.all(frags.depth > 5.0)


@pytest.fixture(scope="module")
def composite(tmp_path_factory, background):
    out = tmp_path_factory.mktemp("composite")
    spec = SequenceCamera(static_view_deg=70, distance=7.0, elevation_deg=20.0, size=(320, 240),
                          subject_px=110.0)
    scene = SceneSpec(background=str(background), noise=0.0, blur=0.0, drift=0.0)
    render_sequence(MOTION, CHARACTER, out, spec, fps=FPS, progress=False, scene=scene)
    return out


def test_composite_true_mask_is_the_rendered_mask(composite, background):
    frames, masks = _read(composite / "frames"), _read(composite / "masks")
    video = _video(composite / "video.mp4")
    assert video.shape == (len(frames), 240, 320, 3) == masks.shape + (3,)
    sheet = cv2.imread(str(composite / "preview.png"))
    assert sheet.shape == (480, 4 * 320, 3)
    assert iou(masks, frames).min() >= 0.995, "no occluder: the visible mask is the silhouette"
    bg = cv2.imread(str(background))[:, :, ::-1].astype(float)
    diff = np.abs(video.astype(float) - bg).mean(axis=-1)
    k = len(frames) // 2
    inner = cv2.erode(masks[k].astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    far = cv2.dilate(masks[k].astype(np.uint8), np.ones((41, 41), np.uint8)) == 0
    assert diff[k][inner].mean() > 20, "the walker is drawn over the background"
    assert diff[k][far].mean() < 4, "away from the walker (and its shadow) the background stays"


def test_distractors_truth_is_complete(tmp_path, background):
    spec = SequenceCamera(static_view_deg=90, distance=7.0, elevation_deg=15.0, size=(320, 240),
                          subject_px=110.0)
    scene = SceneSpec(background=str(background), distractors=3, seed=2)
    info = render_sequence(MOTION, CHARACTER, tmp_path, spec, fps=FPS, progress=False,
                           scene=scene)
    assert info["people"] == 4
    truth = np.load(tmp_path / "truth.npz")
    n = truth["K"].shape[0]
    assert truth["people_joints"].shape == (4, n, 15, 3)
    assert np.isfinite(truth["people_joints"]).all()
    assert np.array_equal(truth["people_joints"][0], truth["joints"])
    assert truth["people_motion"][0] == MOTION.stem and len(set(truth["people_motion"])) >= 2
    vis, box = truth["people_visible"], truth["people_box"]
    assert vis.shape == (4, n) and box.shape == (4, n, 4)
    assert np.all((vis >= 0) & (vis <= 1))
    assert np.array_equal(np.isnan(box).any(-1), vis == 0)
    assert (vis[1:] > 0).any(axis=1).all(), "every distractor crosses the view"
    hips = truth["people_joints"][:, :, 0]
    heading = np.arctan2(*(hips[:, -1] - hips[:, 0])[:, [0, 2]].T)  # whole-walk direction, atan2(dx, dz)
    off = np.degrees(np.abs(np.angle(np.exp(1j * (heading[1:] - heading[0])))))
    assert (off >= 55).all(), off  # they cross the subject's path (60 deg, less a cycle's sway)
    # they walk smoothly for the whole sequence (a repeated cycle leaves no jump)
    steps = np.linalg.norm(np.diff(truth["people_joints"][:, :, 0], axis=1), axis=-1)
    assert steps.max() < 2.2 / FPS
    # they pass both in front of and behind the subject
    eye = -truth["R"][0].T @ truth["t"][0]
    depth = np.linalg.norm(truth["people_joints"][:, :, 0] - eye, axis=-1)
    nearer = (depth[1:] < depth[0]).mean(axis=1)
    assert nearer.max() > 0.5 and nearer.min() < 0.5
    # the subject's visible mask is its silhouette less what hides it
    frames, masks = _read(tmp_path / "frames"), _read(tmp_path / "masks")
    assert not (masks & ~frames).any()
    whole = ~truth["cut"] & (frames.sum(axis=(1, 2)) > 0)
    ratio = masks.sum(axis=(1, 2))[whole] / frames.sum(axis=(1, 2))[whole]
    assert np.allclose(ratio, truth["visible"][whole], atol=0.01)


def test_same_seed_same_video_bytes(tmp_path, background):
    spec = SequenceCamera(static_view_deg=60, distance=6.0, elevation_deg=25.0, size=(160, 120),
                          subject_px=70.0)
    runs = {}
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        scene = SceneSpec(background=str(background), distractors=1, seed=seed)
        render_sequence(MOTION, CHARACTER, tmp_path / name, spec, fps=5.0, progress=False,
                        scene=scene)
        runs[name] = (tmp_path / name / "video.mp4").read_bytes()
    assert runs["a"] == runs["b"]
    assert runs["a"] != runs["c"]
    ta, tb = (np.load(tmp_path / n / "truth.npz") for n in "ab")
    assert ta.files == tb.files
    for k in ta.files:  # NaN boxes count as equal
        np.testing.assert_array_equal(ta[k], tb[k], err_msg=k)


def test_video_background_loops(tmp_path, background):
    """A 4-frame background video under a 35-frame walk: its frames are used in turn, looping."""
    src = cv2.imread(str(background))
    path = tmp_path / "bg.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 240))
    for k in range(4):
        writer.write(np.clip(src.astype(int) + 30 * k - 45, 0, 255).astype(np.uint8))
    writer.release()
    from dualgait.render.background import Background

    bg = Background(path, 160, 120)
    frames = [bg.next() for _ in range(9)]
    bg.close()
    assert frames[0].shape == (120, 160, 3)
    assert np.array_equal(frames[0], frames[4]) and np.array_equal(frames[1], frames[5])
    assert np.abs(frames[0].astype(int) - frames[1]).mean() > 5


def test_cli_renders_a_composite_and_refuses_bad_flags(tmp_path, background, capsys):
    from dualgait.cli import main

    base = ["render", "sequence", "--motion", str(MOTION), "--character", str(CHARACTER),
            "--fps", "10", "--size", "160", "120"]
    assert main(base + ["--static-view", "90", "--elevation", "20", "--distance", "7",
                        "--subject-px", "80", "--background", str(background),
                        "--distractors", "1", "--distractor-characters",
                        str(CHARACTER.parent), "--out", str(tmp_path / "seq")]) == 0
    assert (tmp_path / "seq" / "video.mp4").stat().st_size > 1000
    assert len(list((tmp_path / "seq" / "masks").glob("*.png"))) == 35
    truth = np.load(tmp_path / "seq" / "truth.npz")
    assert truth["people_joints"].shape[0] == 2
    assert truth["people_character"][1] in {p.name[:-len("_rig.npz")] for p in default_characters()}
    # rendered again without a background: no composite is left to contradict the new truth
    assert main(base + ["--static-view", "90", "--out", str(tmp_path / "seq")]) == 0
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["frames", "sequence.json", "truth.npz"]
    assert main(base + ["--camera-at", "0", "1.5", "8", "--look-at", "0", "1", "0",
                        "--out", str(tmp_path / "world")]) == 0
    world = np.load(tmp_path / "world" / "truth.npz")
    assert np.allclose(-world["R"][0].T @ world["t"][0], [0, 1.5, 8])
    capsys.readouterr()
    for bad in (["--noise", "2"], ["--static-view", "0", "--height", "9", "--distance", "2"],
                ["--look-at", "0", "0", "0"], ["--background", str(tmp_path / "none.png")],
                ["--background", str(background), "--blur", "-1"]):
        assert main(base + bad + ["--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("dualgait: error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "bad").exists()


def test_static_eye_places_the_camera():
    target = np.array([1.0, 0.9, -2.0])
    eye = static_eye(target, np.radians(30), 90.0, 5.0, elevation_deg=20.0)
    assert np.isclose(np.linalg.norm(eye - target), 5.0)
    assert np.isclose(np.degrees(np.arcsin((eye - target)[1] / 5.0)), 20.0)
    d = eye - target
    assert np.isclose(np.degrees(np.arctan2(d[0], d[2])), 120.0)
    eye = static_eye(target, 0.0, 0.0, 5.0, height_m=3.0)
    assert np.isclose(eye[1], 3.0) and np.isclose(np.linalg.norm(eye - target), 5.0)
    with pytest.raises(ValueError, match="height_m"):
        static_eye(target, 0.0, 0.0, 1.0, height_m=5.0)
    with pytest.raises(ValueError, match="exactly one"):
        static_eye(target, 0.0, 0.0, 5.0)


def test_body_parts_follow_the_skeleton():
    from dualgait.render.characters import load_character
    from dualgait.render.footage import HAIR, PARTS, SHOES, SKIN, TOP, body_parts, random_palette

    for path in default_characters()[:2]:
        c = load_character(path)
        part = body_parts(c)
        assert part.shape == (len(c.vertices),) and set(np.unique(part)) == set(range(len(PARTS)))
        y = c.vertices[:, 1] / c.stature
        assert np.median(y[part == SHOES]) < 0.06 and np.median(y[part == HAIR]) > 0.93
        assert 0.55 < np.median(y[part == TOP]) < 0.85
        reach = np.abs(c.vertices[:, 0])  # T-pose: the fingertips are farthest out
        assert np.all(part[reach > np.quantile(reach, 0.99)] == SKIN)
        face = (c.vertices[:, 2] > c.joint_heads[c.joint("head"), 2] + 0.05) & (y > 0.9)
        assert face.sum() > 10 and (part[face] == SKIN).mean() > 0.9
    a, b = (random_palette(np.random.default_rng(s)) for s in (0, 1))
    assert a.shape == (len(PARTS), 3) and not np.allclose(a, b)
    assert np.allclose(a, random_palette(np.random.default_rng(0)))
