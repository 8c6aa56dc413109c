"""The real-footage benchmark: its scoring pieces, and its quick version on the shared CASIA-B data."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench" / "real_footage.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("real_footage", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["real_footage"] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("real_footage", None)


def test_view_convention_and_mirror_error(bench):
    assert bench.casia_to_dualgait(36, left=True) == 36.0
    assert bench.casia_to_dualgait(36, left=False) == 324.0
    assert bench.casia_to_dualgait(0, left=False) == 0.0
    assert bench.view_errors(150.0, 30.0) == pytest.approx((120.0, 0.0))  # the front/back mirror
    assert bench.view_errors(350.0, 10.0) == pytest.approx((20.0, 20.0))
    raw, mirror = bench.view_errors(np.array([95.0, 270.0]), np.array([90.0, 270.0]))
    assert raw == pytest.approx(2.5) and mirror == pytest.approx(2.5)


def test_view_drift_folds_each_frame_to_the_truth_s_side_of_the_mirror(bench):
    view = np.linspace(30.0, 60.0, 10)
    view[[1, 8]] = 180.0 - view[[1, 8]]  # two frames on the mirror view
    early, late = bench.view_drift(view, 54.0)  # first and last 2 frames
    assert early == pytest.approx(np.mean([view[0], 180.0 - view[1]]) - 54.0)
    assert late == pytest.approx(np.mean([180.0 - view[8], view[9]]) - 54.0)
    assert bench.view_drift(np.array([358.0, 4.0]), 0.0, share=0.5) == pytest.approx((-2.0, 4.0))
    assert np.isnan(bench.view_drift(np.zeros(0), 90.0)[0])


def test_prior_error_reads_a_view_scan_modulo_its_mirror(bench):
    """The image motion's prior is one view: its error is raw. A view scan's is around its path and
    the path's mirror alike: its error is the nearer one's."""
    from types import SimpleNamespace

    from dualgait.track.dynamics import IMAGE_MOTION, VIEW_SCAN

    centre = np.array([150.0, 150.0, np.nan, 40.0])
    true = np.array([30.0, 35.0, 30.0, 60.0])
    for kind, expected in ((IMAGE_MOTION, 115.0), (VIEW_SCAN, 5.0)):  # medians of (120, 115, 20), (0, 5, 20)
        result = SimpleNamespace(view_prior={"view_prior_deg": centre}, valid=np.ones(4, bool),
                                 meta={"view_prior": {"kind": kind, "frames": 3}})
        assert bench.prior_error(result, true) == pytest.approx((expected, 3))
    none = SimpleNamespace(view_prior=None, valid=np.ones(4, bool), meta={"view_prior": None})
    assert np.isnan(bench.prior_error(none, true)[0])


def test_cadence_from_phase_and_from_leg_width(bench):
    fps, steps_per_min = 25.0, 110.0
    t = np.arange(100)
    phase = (t * 2 * np.pi * steps_per_min / 120.0 / fps) % (2 * np.pi)
    assert bench.cadence_from_phase(phase, np.ones(100, bool), fps) == pytest.approx(110.0)
    masks = np.zeros((100, 64, 64), bool)  # legs opening and closing once per step
    width = 6 + 10 * np.abs(np.sin(np.pi * t * steps_per_min / 60.0 / fps))
    for i, w in enumerate(width.round().astype(int)):
        masks[i, :, 32 - w:32 + w] = True
    assert bench.cadence_from_legs(masks, fps) == pytest.approx(110.0, rel=0.05)
    assert np.isnan(bench.cadence_from_legs(np.ones((100, 64, 64), bool), fps))  # no period at all


def test_quick_benchmark_on_casiab(bench, shared_data, tmp_path, capsys):
    out = tmp_path / "real_footage.md"
    assert bench.main(["--quick", "--data", str(shared_data), "--cache", str(tmp_path / "cache"),
                       "--out", str(out), "--sheets", str(tmp_path / "sheets")]) == 0
    printed = capsys.readouterr().out
    text = out.read_text()
    assert "| view | sequences | raw error (deg) | mirror error (deg)" in printed
    assert "| offset first / last fifth (deg) | moved (deg) |" in printed
    assert "python bench/real_footage.py --quick --seed 0" in text
    rows = [line.split(" | ") for line in text.splitlines() if "`dualgait track" in line]
    assert len(rows) == 8  # 001 nm-01 at 000/090/180, bg-01 and cl-01 at 090; 011 nm-01 at 000/090/180
    assert all("--seed 0" in r[-1] for r in rows)
    front_back = [float(r[4]) for r in rows if r[0].endswith(("/000", "/180"))]
    assert len(front_back) == 4 and np.mean(np.array(front_back) <= 15) >= 0.75
    cadence = np.array([float(r[7]) for r in rows])
    # a human walking range; the quick mode's 60 particles over 40 frames leave one case in eight
    # (a side view, legs-swapped poses alike) near its edge, on either side as rounding changes
    walking = (cadence >= 70) & (cadence <= 150)
    assert walking.sum() >= 7 and ((cadence >= 40) & (cadence <= 200)).all()
    assert "see the walker's **left** side" in text or "see the walker's **right** side" in text
    if bench.composites_supported():
        assert "| case | seed | roi (frame: x y w h) | ERR-I video (mm)" in text
        assert "| measure | all cases | 3 distractors | issue 13's target |" in text
    else:
        assert "composites: needs render sequence --background" in text
    sheets = sorted((tmp_path / "sheets").glob("casiab_*.png"))
    assert [p.name for p in sheets] == ["casiab_001_bg-01.png", "casiab_001_cl-01.png",
                                        "casiab_001_nm-01.png", "casiab_011_nm-01.png"]
    sheet = cv2.imread(str(sheets[2]), cv2.IMREAD_GRAYSCALE)
    assert sheet is not None and sheet.shape[0] >= 3 * 80 and (sheet == 255).any()
    models = sorted(p.name for p in (tmp_path / "cache" / "models").glob("*.npz"))
    assert len(models) == (2 if bench.composites_supported() else 1), models  # CASIA-B's, a left-out one


def _composite_layout(seq, tracking_sequence, n=60):
    """A sequence folder of the agreed ``render sequence --background`` layout, made from the first
    ``n`` frames of a plain rendered sequence: the walker in a flat colour over a textured scene
    (video.mp4), masks/, and truth.npz with per-frame ``visible``. The walker is shifted across the
    image (and the cameras' principal points with it), as a static camera sees it cross: right to
left, as a camera that sees the walker's left side (views 60-100 deg) sees them."""
    files = sorted((tracking_sequence / "frames").glob("*.png"))[:n]
    shift = np.linspace(200, -200, n).round().astype(int)  # right to left: the walker's left side seen
    masks = [np.roll(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) > 127, dx, axis=1)
             for p, dx in zip(files, shift)]
    for sub in ("frames", "masks"):
        (seq / sub).mkdir(parents=True)
        for p, m in zip(files, masks):
            cv2.imwrite(str(seq / sub / p.name), m.astype(np.uint8) * 255)
    h, w = masks[0].shape
    rng = np.random.default_rng(1)
    scene = cv2.GaussianBlur(rng.integers(40, 200, (h, w, 3), dtype=np.uint8), (21, 21), 0)
    writer = cv2.VideoWriter(str(seq / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
    for m in masks:
        frame = scene.copy()
        frame[m] = (30, 140, 230)
        writer.write(frame)
    writer.release()
    with np.load(tracking_sequence / "truth.npz") as t:
        total = len(t["joints"])
        truth = {k: t[k][:n] if t[k].ndim and len(t[k]) == total else t[k] for k in t.files}
    truth["cycles"] = truth["cycles"][truth["cycles"][:, 1] <= n]
    truth["K"] = truth["K"].copy()
    truth["K"][:, 0, 2] += shift
    assert len(truth["cycles"])
    truth["visible"] = np.array([m.any() for m in masks], float)
    truth["cut"] = np.array([m[:, 0].any() or m[:, -1].any() for m in masks])
    boxes = np.full((1, n, 4), np.nan)
    for i, m in enumerate(masks):
        ys, xs = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        boxes[0, i] = xs[0], ys[0], xs[-1] + 1, ys[-1] + 1
    truth["people_box"] = boxes
    np.savez(seq / "truth.npz", **truth)


def test_composite_scoring_on_the_agreed_layout(bench, tracking_model, tracking_sequence, tmp_path):
    case = {"walk": "07_03", "background": tmp_path / "scene.png", "elevation": 0.0, "distractors": 0,
            "seed": 5, "view": 60.0, "size": (640, 480), "focal": 640.0, "distance": 6.8}  # as the layout
    seq = tmp_path / "cache" / "composites" / f"07_03_scene_e0_d0-s5-v{bench.COMPOSITE_RENDERS}"
    _composite_layout(seq, tracking_sequence)
    row = bench.run_composite(case, {0.0: tracking_model[0]}, Path("char.glb"), tmp_path / "cache",
                              tmp_path, bench.QUICK, tmp_path / "sheets")
    for flag in ("render sequence", "--static-view 60.0", "--elevation 0", "--background", "--seed 5",
                 "--distractors 0", "--size 640 480"):
        assert flag in row["command"], flag
    assert row["frames"] == len(list((seq / "frames").glob("*.png")))
    assert row["frames"] == 60 and row["visible"] == 60
    assert row["used"] >= row["used_clean"] - 3 and row["used_clean"] >= 0.5 * row["frames"]
    assert row["bad_iou"] <= 0.05 * row["visible"]  # a flat walker on a textured scene is found
    assert 0 < row["err1_clean"] < 150 and 0 < row["err1_video"] < 150
    assert row["err1_video"] < 1.3 * row["err1_clean"]  # nearly the same silhouettes: 17.8, 18.9 mm
    assert 0 <= row["mirror_deg"] <= row["raw_deg"] <= 15  # the image motion agrees with the view: 5 deg
    # the prior it was given, on most frames used, near the true view
    assert row["prior_frames"] >= 0.8 * row["used"] and row["prior_deg"] <= 15, (row["prior_deg"],
                                                                                 row["prior_frames"])
    assert row["switches"] == 0 and row["subject_share"] == 1.0  # one walker, followed throughout
    assert row["used_unoccluded"] >= 0.8 * row["unoccluded"] > 0
    # one walker crossing at one distance: no elevation measured, so no second track
    assert np.isnan(row["elevation_est"]) and np.isnan(row["err1_video_measured"])
    assert row["elevation"] == 0.0
    assert (tmp_path / "sheets" / "composite_07_03_scene_e0_d0.png").is_file()
