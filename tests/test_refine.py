"""A person's silhouette cut out again at the video's full size (track/refine.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from dualgait.track.background import channel_max, channel_min, channel_quartiles, full_median, shrink
from dualgait.track.people import PackedMask, PeopleSettings, find_people
from dualgait.track.refine import RefineSettings, cut_out

FULL = (720, 1280)  # (width, height): a phone video standing up
SCALE = 480 / 1280  # the working size's share of it


def _scene(rng: np.random.Generator, w: int, h: int) -> np.ndarray:
    return cv2.GaussianBlur(rng.integers(70, 180, (h, w, 3), dtype=np.uint8), (21, 21), 0)


def _walker_mask(w: int, h: int, x: int, foot: int, height: int, stride: float) -> np.ndarray:
    """A figure with its legs ``stride`` of its height apart at the feet: the gap between them is
    what a working-size mask closes."""
    m = np.zeros((h, w), np.uint8)
    head, hip = height // 14, foot - int(0.47 * height)
    cv2.circle(m, (x, foot - height + head), head, 1, -1)
    cv2.rectangle(m, (x - height // 10, foot - height + 2 * head), (x + height // 10, hip), 1, -1)
    half = int(stride * height / 2)
    for s in (half, -half):
        cv2.line(m, (x, hip), (x + s, foot), 1, max(2, height // 16))
    return m.astype(bool)


def _working_mask(mask: np.ndarray) -> np.ndarray:
    """The mask as the working size sees it, closed as :func:`track.people.candidates` closes it."""
    size = (round(mask.shape[1] * SCALE), round(mask.shape[0] * SCALE))
    small = shrink(mask.astype(np.uint8) * 255, size) > 127
    return cv2.morphologyEx(small.astype(np.uint8), cv2.MORPH_CLOSE,
                            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))).astype(bool)


def _box_crop(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ys, xs = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    box = np.array([xs[0], ys[0], xs[-1] + 1 - xs[0], ys[-1] + 1 - ys[0]], float)
    return box, mask[ys[0]:ys[-1] + 1, xs[0]:xs[-1] + 1]


def _pasted(box: np.ndarray, crop: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape, bool)
    x, y = int(box[0]), int(box[1])
    out[y:y + crop.shape[0], x:x + crop.shape[1]] = crop
    return out


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _cut(frame, background, truth):
    """Cut ``truth``'s working mask out of ``frame`` (its light the background's: 20 levels)."""
    q = channel_quartiles(shrink(frame, (round(FULL[0] * SCALE), round(FULL[1] * SCALE))))
    box, guide = _box_crop(_working_mask(truth))
    return cut_out(frame, q, q, background.astype(np.float32), box, guide, SCALE, 20.0)


@pytest.fixture
def walker_frame():
    rng = np.random.default_rng(3)
    background = _scene(rng, *FULL)
    truth = _walker_mask(*FULL, x=360, foot=900, height=120, stride=0.5)
    frame = background.copy()
    frame[truth] = (40, 40, 200)
    return background, frame, truth


def test_the_full_size_cut_out_opens_the_legs_the_working_mask_merged(walker_frame):
    background, frame, truth = walker_frame
    box, guide = _box_crop(_working_mask(truth))
    scaled = cv2.resize(guide.astype(np.uint8), (round(box[2] / SCALE), round(box[3] / SCALE)),
                        interpolation=cv2.INTER_NEAREST).astype(bool)
    working = _pasted(box / SCALE, scaled, truth.shape)
    cut = _pasted(*_cut(frame, background, truth), truth.shape)
    closed = working & ~truth  # the working mask's background: mostly between the legs
    assert (cut & closed).sum() < 0.2 * closed.sum()  # 11 of 244 px
    assert _iou(cut, truth) > 0.97 and _iou(cut, truth) > _iou(working, truth) + 0.08  # 0.996, 0.877


def test_a_cast_shadow_at_the_feet_is_left_out(walker_frame):
    background, frame, truth = walker_frame
    shadow = np.zeros(truth.shape, np.uint8)
    cv2.ellipse(shadow, (400, 902), (70, 6), 0, 0, 360, 1, -1)
    shadow = shadow.astype(bool) & ~truth
    frame[shadow] = (frame[shadow] * 0.7).astype(np.uint8)  # the ground, darker: same chromaticity
    box, crop = _cut(frame, background, truth | shadow)  # MOG2's band may have taken some shadow in
    cut = _pasted(box, crop, truth.shape)
    assert (cut & shadow).sum() < 0.1 * shadow.sum()
    assert _iou(cut, truth) > 0.85


def test_clothes_the_colour_of_the_scene_keep_the_working_mask(walker_frame):
    background, _, truth = walker_frame
    box, crop = _cut(background.copy(), background, truth)  # nothing differs from the background
    ref_box, guide = _box_crop(_working_mask(truth))
    assert crop.sum() == pytest.approx(guide.sum() / SCALE ** 2, rel=0.1)
    assert box[3] == pytest.approx(ref_box[3] / SCALE, abs=2 / SCALE)


def test_the_median_stays_uint8_and_ignores_a_passer_by():
    rng = np.random.default_rng(0)
    scene = _scene(rng, 64, 48)
    frames = [scene.copy() for _ in range(7)]
    frames[2][10:30, 20:30] = 255  # someone passing in two of seven frames
    frames[3][12:32, 24:34] = 0
    med = full_median(frames)
    assert med.dtype == np.uint8 and np.array_equal(med, scene)


def test_find_people_cuts_a_large_video_s_walker_out_at_full_size(tmp_path):
    rng = np.random.default_rng(1)
    background = _scene(rng, *FULL)
    path, n, truths, frames = tmp_path / "tall.avi", 50, [], []
    for i in range(n):
        truth = _walker_mask(*FULL, x=150 + 9 * i, foot=900, height=130, stride=0.45 * abs(np.sin(i * 0.3)))
        f = background.copy()
        f[truth] = (40, 40, 200)
        frames.append(f)
        truths.append(truth)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, FULL)
    for f in frames:
        writer.write(f)
    writer.release()

    def mean_iou(settings: PeopleSettings) -> float:
        people = find_people(path, settings, progress=False)
        p = people.default_person()
        ious = [_iou(p.frame_mask(i, FULL), truths[f]) for i, f in enumerate(p.frames) if p.usable[i]]
        assert len(ious) >= 0.8 * n
        return float(np.mean(ious))

    full, working = mean_iou(PeopleSettings()), mean_iou(PeopleSettings(refine=None))
    assert full > 0.85 and full > working + 0.05  # 0.88 against 0.79 (MJPG's blocks at the edges)


@pytest.mark.parametrize("field, value", [("band_px", 0), ("sigmas", -1), ("shadow_range", (0.9, 0.5)),
                                          ("min_share", 1.5), ("noise_step", 0)])
def test_refine_settings_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        RefineSettings(**{field: value}).validate()


def test_a_packed_mask_is_small_and_comes_back_whole():
    rng = np.random.default_rng(2)
    mask = _walker_mask(123, 301, x=60, foot=290, height=270, stride=0.4)
    mask[rng.integers(0, 301, 50), rng.integers(0, 123, 50)] = True  # speckle: no run-length luck
    packed = PackedMask.pack(mask)
    assert np.array_equal(packed.unpack(), mask)
    assert len(packed.bits) < mask.size / 8 / 2  # deflated: well under the bits alone
    assert PackedMask.pack(np.zeros((0, 7), bool)).unpack().shape == (0, 7)


def test_dark_grey_clothes_above_the_feet_are_no_shadow():
    """Grey trousers over grey pavement are the background only darker, as a shadow is: within
    the person and above the feet they stay."""
    rng = np.random.default_rng(4)
    background = np.full((FULL[1], FULL[0], 3), 128, np.uint8) + rng.integers(0, 3, (FULL[1], FULL[0], 1),
                                                                              dtype=np.uint8)
    truth = _walker_mask(*FULL, x=360, foot=900, height=120, stride=0.5)
    frame = background.copy()
    frame[truth] = (40, 40, 200)
    legs = truth.copy()
    legs[:900 - int(0.47 * 120)] = False
    frame[legs] = (background[legs] * 0.69).astype(np.uint8)  # mid-grey: 88 on 128
    cut = _pasted(*_cut(frame, background, truth), truth.shape)
    above_feet = legs.copy()
    above_feet[900 - int(0.12 * 120):] = False
    assert (cut & above_feet).sum() > 0.9 * above_feet.sum()
    assert _iou(cut, truth) > 0.85  # 0.87: the grey feet go as shadow (0.70 when the whole band's did)


def test_the_full_size_frames_stay_few_when_the_video_hides_its_length(tmp_path, monkeypatch):
    """A video whose header gives no frame count is sampled at every frame; the full-size copies
    kept for the median still stay within ``full_median_frames``."""
    import dualgait.track.background as bg

    path = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 360))
    scene = _scene(np.random.default_rng(5), 640, 360)
    for _ in range(40):
        writer.write(scene)
    writer.release()
    real_open, seen = bg.open_video, []

    def no_count(p):
        capture, fps, _, size = real_open(p)
        return capture, fps, 0, size

    monkeypatch.setattr(bg, "open_video", no_count)
    monkeypatch.setattr(bg, "full_median", lambda frames: seen.append(len(frames)) or frames[0])
    settings = bg.BackgroundSettings(full_median_frames=5)
    pre = bg.prepass(path, settings)
    assert pre.full_background is not None and 3 <= seen[0] <= 5
    seen.clear()
    assert bg.prepass(path, settings, full_size=False).full_background is None and not seen


@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.float64])
def test_channel_extremes_are_numpy_s_reductions(dtype):
    rng = np.random.default_rng(5)
    image = (rng.random((37, 23, 3)) * 255).astype(dtype)
    np.testing.assert_array_equal(channel_max(image), image.max(axis=2))
    np.testing.assert_array_equal(channel_min(image), image.min(axis=2))
    assert channel_max(image).dtype == dtype
    gray = image[..., 0]
    assert channel_max(gray) is gray and channel_min(gray) is gray
