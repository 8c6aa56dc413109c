"""Silhouette input: image folders, videos by background subtraction, broken frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.render.characters import default_characters
from dualgait.render.errors import DualgaitInputError
from dualgait.render.sequence import SequenceCamera, render_sequence
from dualgait.track.observe import from_arrays, from_folder, from_video, load_observation


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq")
    render_sequence(default_motions()[5], default_characters()[0], out, SequenceCamera(view_deg=90),
                    fps=25, progress=False)
    masks = np.stack([cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) > 127
                      for p in sorted((out / "frames").glob("*.png"))])
    return out, masks


def _video(path, masks, fps=25, corrupt=()):
    """A textured static scene (MJPG) with the walker in a flat colour; ``corrupt`` frames get blobs."""
    rng = np.random.default_rng(0)
    h, w = masks.shape[1:]
    background = cv2.GaussianBlur(rng.integers(40, 200, (h, w, 3), dtype=np.uint8), (21, 21), 0)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for i, m in enumerate(masks):
        frame = background.copy()
        frame[m] = (30, 140, 230)
        if i in corrupt:
            for _ in range(40):
                x, y = rng.integers(0, w), rng.integers(0, h)
                cv2.circle(frame, (int(x), int(y)), 6, (255, 255, 255), -1)
        writer.write(frame)
    writer.release()


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def test_folder_of_images_is_read_in_order(sequence):
    out, masks = sequence
    obs = from_folder(out / "frames", fps=25)
    np.testing.assert_array_equal(obs.masks, masks)
    assert not obs.flags and obs.valid.all()


def test_video_silhouettes_by_background_subtraction(sequence, tmp_path):
    _, masks = sequence
    path = tmp_path / "walk.avi"
    _video(path, masks)
    # MJPG blocks smear the boundary by a pixel or two of a ~25 px wide figure; KNN, whose
    # test is a colour distance, also loses limbs over background of the walker's colour
    for method, bar in (("mog2", 0.85), ("knn", 0.75)):
        obs = from_video(path, method)
        assert obs.masks.shape == masks.shape and obs.fps == pytest.approx(25)
        scores = [iou(a, b) for a, b in zip(obs.masks, masks)]
        assert np.median(scores) > bar, (method, np.median(scores))
        assert len(obs.flags) <= 0.1 * len(masks)


def test_broken_frames_are_flagged_not_fatal(sequence, tmp_path):
    _, masks = sequence
    bad = masks.copy()
    bad[3] = False  # an empty frame
    rng = np.random.default_rng(1)
    bad[7] = rng.random(bad[7].shape) < 0.02  # noise only
    bad[9, :, : bad.shape[2] // 2] = False  # half the person missing and a second blob
    bad[9, 10:30, 10:400] = True
    obs = from_arrays(bad, fps=25)
    assert {3, 7} <= set(obs.flags) and "no person" in obs.flags[3]
    assert 9 in obs.flags or iou(obs.masks[9], masks[9]) < 0.6
    assert obs.valid.sum() >= len(masks) - 3


def test_truncated_video_flags_missing_frames(sequence, tmp_path):
    _, masks = sequence
    path = tmp_path / "walk.avi"
    _video(path, masks, corrupt={5, 6})
    data = path.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    obs = load_observation(cut)
    assert 0 < obs.valid.sum() < len(masks)
    missing = [i for i, why in obs.flags.items() if "missing" in why or "no person" in why]
    assert missing and max(missing) >= int(0.6 * len(masks)) - 2


def test_unusable_inputs_are_clear_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DualgaitInputError, match="no silhouette images"):
        from_folder(tmp_path / "empty")
    (tmp_path / "x.avi").write_bytes(b"not a video")
    with pytest.raises(DualgaitInputError, match="x.avi"):
        load_observation(tmp_path / "x.avi")
    with pytest.raises(DualgaitInputError, match="input must be"):
        load_observation(tmp_path / "x.txt")


def test_a_far_walker_in_a_large_frame_is_a_person():
    """Usability does not scale with the image: a walker 80 px tall in a portrait phone frame
    (0.1 % of its pixels) is used, a speck of noise is not."""
    from dualgait.track.observe import check_silhouette

    frame = np.zeros((1280, 720), bool)
    cv2.ellipse(frame.view(np.uint8), (360, 700), (9, 40), 0, 0, 360, 1, -1)  # 80 x 18 px
    assert frame.sum() < 0.002 * frame.size
    assert check_silhouette(frame) is None
    speck = np.zeros((1280, 720), bool)
    speck[700:712, 360:366] = True
    assert check_silhouette(speck).startswith("no person")
