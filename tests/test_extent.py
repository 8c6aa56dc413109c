"""Uncalibrated crops: each silhouette's own extent, its rows steadied over the walk (globalmotion.py)."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.render.silhouette import HIP_RATIO, silhouette_extent
from dualgait.track.globalmotion import extent_crops, steady_extents
from dualgait.track.observe import from_folder
from dualgait.track.settings import TrackerSettings

HEIGHT_RATIO = 0.95


def _walker_rows(n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Head and feet rows of a walker coming nearer (160 to 190 px tall), the head bobbing by
    1.2 % of the height twice a cycle, the lowest foot by 0.5 %."""
    t = np.arange(n, dtype=float)
    height = 160 + 30 * t / n
    bottom = np.round(300 + 20 * t / n + 0.005 * height * np.sin(2 * np.pi * t / 15))
    top = np.round(bottom - height + 0.012 * height * np.sin(4 * np.pi * t / 15))
    return top, bottom


def test_only_a_row_that_strays_from_the_frames_around_takes_their_median():
    top, bottom = _walker_rows()
    lost, tall = [0, 10, 11, 30], [45, 59]  # the first and last frames too
    seen_bottom, seen_top = bottom.copy(), top.copy()
    seen_bottom[lost] -= np.round(0.1 * (bottom - top)[lost])  # the feet lost to the floor's colour
    seen_top[tall] -= np.round(0.12 * (bottom - top)[tall])  # someone's legs behind the head
    steady_top, steady_bottom = steady_extents(seen_top, seen_bottom, 15, 0.03)
    height = bottom - top
    assert np.all(np.abs(steady_bottom[lost] - bottom[lost]) <= 0.015 * height[lost])
    assert np.all(np.abs(steady_top[tall] - top[tall]) <= 0.015 * height[tall])
    kept = np.setdiff1d(np.arange(len(top)), lost + tall)
    np.testing.assert_array_equal(steady_bottom[kept], bottom[kept])  # the walk's own bob is kept
    np.testing.assert_array_equal(steady_top[kept], top[kept])
    np.testing.assert_array_equal(steady_extents(seen_top, seen_bottom, 14, 0.03)[1], steady_bottom)
    for window in (0, 1):  # off
        assert steady_extents(seen_top, seen_bottom, window, 0.03)[1] is seen_bottom
    short = steady_extents(seen_top[:2], seen_bottom[:2], 15, 0.03)  # two frames: nothing to judge by
    np.testing.assert_array_equal(short[1], seen_bottom[:2])
    few = steady_extents(np.array([0.0, 0.0, 0.0, 0.0]), np.array([100.0, 100.0, 90.0, 100.0]), 15, 0.03)
    np.testing.assert_array_equal(few[1], [100, 100, 100, 100])  # a window no longer than the walk


def _boxes(top: np.ndarray, bottom: np.ndarray, width: int = 40) -> np.ndarray:
    masks = np.zeros((len(top), 400, 120), bool)
    for i, (a, b) in enumerate(zip(top.astype(int), bottom.astype(int))):
        masks[i, a:b, 30 + i % 7:30 + i % 7 + width] = True
    return masks


def test_without_a_window_the_crops_are_each_silhouettes_own():
    top, bottom = _walker_rows(20)
    masks = _boxes(top, bottom)
    valid = np.ones(len(masks), bool)
    valid[4] = False
    centre, height = extent_crops(masks, valid, HIP_RATIO, HEIGHT_RATIO)
    for i in np.flatnonzero(valid):
        hip, h = silhouette_extent(masks[i], HIP_RATIO)
        assert tuple(centre[i]) == tuple(hip) and height[i] == h / HEIGHT_RATIO  # bit for bit
    assert np.isnan(height[4]) and np.isnan(centre[4]).all()
    steady = extent_crops(masks, valid, HIP_RATIO, HEIGHT_RATIO, steady=(15, 0.03))
    np.testing.assert_array_equal(steady[0], centre)  # nothing strays: nothing changes
    np.testing.assert_array_equal(steady[1], height)
    none = extent_crops(masks, np.zeros(len(masks), bool), HIP_RATIO, HEIGHT_RATIO, steady=(15, 0.03))
    assert np.isnan(none[1]).all() and np.isnan(none[0]).all()


def test_a_rendered_walk_with_its_feet_lost_is_cropped_as_the_frames_around(tracking_sequence):
    obs = from_folder(tracking_sequence / "frames", 30)
    masks, valid = obs.masks.copy(), obs.valid
    rows = [np.flatnonzero(m.any(axis=1)) for m in masks]
    chopped = np.arange(3, len(masks), 6)
    for i in chopped:  # the lowest 8 % of the silhouette gone
        masks[i, rows[i][-1] + 1 - round(0.08 * (rows[i][-1] + 1 - rows[i][0])):] = False
    true_centre, true_height = extent_crops(obs.masks, valid, HIP_RATIO, HEIGHT_RATIO)
    plain_centre, plain_height = extent_crops(masks, valid, HIP_RATIO, HEIGHT_RATIO)
    centre, height = extent_crops(masks, valid, HIP_RATIO, HEIGHT_RATIO, steady=(15, 0.03))
    assert np.all(np.abs(plain_height[chopped] / true_height[chopped] - 1) > 0.07)
    assert np.all(np.abs(height[chopped] / true_height[chopped] - 1) <= 0.025)
    assert np.all(np.abs(centre[chopped, 1] - true_centre[chopped, 1]) <= 0.02 * true_height[chopped])
    others = np.setdiff1d(np.flatnonzero(valid), chopped)
    assert np.mean(height[others] == true_height[others]) >= 0.95


@pytest.mark.parametrize("field, value", [("extent_window_s", -0.5), ("extent_window_s", float("nan")),
                                          ("extent_tolerance", 0.0)])
def test_settings_refuse_a_bad_extent(field, value):
    with pytest.raises(ValueError, match=field):
        TrackerSettings(**{field: value}).validate()


def test_the_box_and_the_centroid_of_a_silhouette():
    """OpenCV's bounding rectangle and the column counts give what the pixel coordinates give:
    the rows and columns spanned, the mean column bit for bit, the extent's hip and height."""
    from dualgait.render.silhouette import column_centroid, silhouette_box
    from dualgait.track.globalmotion import measure_one
    from dualgait.track.settings import HipFilterSettings

    rng, s = np.random.default_rng(0), HipFilterSettings()
    empty = np.zeros((40, 30), bool)
    assert silhouette_box(empty) is None and silhouette_extent(empty) is None
    assert measure_one(empty, 0.5) is None
    assert np.isnan(column_centroid(np.zeros((4, 3), bool)))
    for _ in range(200):  # blobs anywhere, touching the borders too, holes in them
        mask = np.zeros((int(rng.integers(1, 80)), int(rng.integers(1, 80))), bool)
        y, x = int(rng.integers(0, mask.shape[0])), int(rng.integers(0, mask.shape[1]))
        mask[y:y + int(rng.integers(1, 50)), x:x + int(rng.integers(1, 50))] = True
        mask &= rng.random(mask.shape) < 0.7
        if not mask.any():
            continue
        ys, xs = np.nonzero(mask)
        box = silhouette_box(mask)
        assert box == (ys.min(), ys.max() + 1, xs.min(), xs.max() + 1)
        top, bottom, left, right = box
        assert column_centroid(mask[top:bottom, left:right], left) == xs.mean()  # exactly
        (hx, hy), h = silhouette_extent(mask, 0.5)
        assert (hx, hy, h) == (xs.mean() + 0.5, bottom - 0.5 * (bottom - top), bottom - top)
        hip, foot, height = measure_one(mask, 0.5, s)
        upper, low = ys < top + int(s.upper_body * h) + 1, ys >= bottom - max(1, int(s.foot_rows * h))
        assert tuple(hip) == (xs[upper].mean() + 0.5, hy) and tuple(foot) == (xs[low].mean() + 0.5, bottom)
        assert height == h
        for other in (mask.astype(np.uint8) * 255, mask.astype(float), np.pad(mask, 1)[1:-1, 1:-1]):
            assert silhouette_box(other) == box  # any type, any memory layout
    mask = np.zeros((100, 50), bool)  # the hip filter's columns: the upper body's, the lowest rows'
    mask[10:90, 20:30] = True  # a body ...
    mask[10:20, 5:15] = True  # ... its raised arm in the upper body, a foot out behind below
    mask[85:90, 30:45] = True
    hip, foot, h = measure_one(mask, 0.5, s)
    ys, xs = np.nonzero(mask)
    upper = ys < 10 + int(s.upper_body * h) + 1
    low = ys >= 90 - max(1, int(s.foot_rows * h))
    assert (hip[0], foot[0], h) == (xs[upper].mean() + 0.5, xs[low].mean() + 0.5, 80.0)
