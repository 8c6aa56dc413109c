"""The camera's elevation from the people in its scene (track/horizon.py)."""

import numpy as np
import pytest
from dualgait.track.horizon import HorizonSettings, box_height_px, estimate_elevation
from dualgait.track.placement import default_focal, pitched_rotation

SIZE = (768, 576)
FPS = 25.0


def scene_boxes(elevation_deg: float, camera_m: float, focal: float, rng: np.random.Generator,
                n_people: int = 6, seconds: float = 6.0, merged: float = 0.0,
                depth: float = HorizonSettings().depth, heading: float | None = None):
    """Foot rows, box heights, person labels and times of people of 1.6-1.85 m walking straight
    lines on the ground, seen by a pinhole camera (projected through its matrix, not the module's
    formula), the nearest toe ``depth`` statures nearer the camera than the crown; ``merged`` of
    the boxes are 1.6 x too tall (two people as one); ``heading`` (rad, 0 along +x, -pi/2 towards
    the camera) or else a random one each."""
    R = pitched_rotation(np.radians(elevation_deg))
    centre = np.array([0.0, camera_m, 0.0])
    K = np.array([[focal, 0, SIZE[0] / 2], [0, focal, SIZE[1] / 2], [0, 0, 1.0]])
    t = np.arange(int(seconds * FPS)) / FPS
    rows, heights, labels, times = [], [], [], []
    for person in range(n_people):
        stature = rng.uniform(1.6, 1.85)
        # a path through the part of the ground the camera sees: 1.3-4 camera heights ahead
        ahead = camera_m / np.tan(np.radians(elevation_deg) + rng.uniform(-0.25, 0.25)) \
            if elevation_deg > 15 else rng.uniform(4, 12)
        start = np.array([rng.uniform(-3, 3), ahead])
        way = rng.uniform(0, 2 * np.pi) if heading is None else heading
        ground = start + np.outer(t, 1.3 * np.array([np.cos(way), np.sin(way)]))
        heads = np.column_stack([ground[:, 0], np.full(len(t), stature), ground[:, 1]])
        towards = -ground / np.linalg.norm(ground, axis=1, keepdims=True)  # on the ground, to the camera
        feet = np.column_stack([ground + depth * stature * towards, np.zeros(len(t))])[:, [0, 2, 1]]
        (u_f, v_f), (u_h, v_h) = ((K @ (R @ (p - centre).T))[:2] / (R @ (p - centre).T)[2]
                                  for p in (feet, heads))
        seen = (v_f > 0) & (v_f < SIZE[1]) & (v_h > 0) & (u_f > 0) & (u_f < SIZE[0])
        rows.append(v_f[seen])
        heights.append((v_f - v_h)[seen])
        labels.append(np.full(seen.sum(), person))
        times.append(t[seen])
    rows, heights, labels, times = (np.concatenate(v) for v in (rows, heights, labels, times))
    bad = rng.random(len(heights)) < merged
    heights[bad] *= 1.6
    return rows, heights, labels, times


@pytest.mark.parametrize("elevation", [0.0, 20.0, 40.0])
def test_the_people_measure_the_elevation_with_the_focal_length_known(elevation):
    rng = np.random.default_rng(int(elevation))
    camera_m = 1.6 if elevation == 0 else 6.0
    focal = 700.0
    rows, heights, labels, times = scene_boxes(elevation, camera_m, focal, rng, merged=0.1)
    est = estimate_elevation(rows, heights, labels, times, SIZE, focal)
    assert est is not None and est.focal_given and est.focal_spread_deg == 0.0
    # statures spread +-7 % about the mean: over seeds 0-5 the angle came within 1.7 deg (2.1 at
    # seed 40), the camera's height in statures within 10 %
    assert est.elevation_deg == pytest.approx(elevation, abs=2.5)
    assert est.camera_height == pytest.approx(camera_m / 1.725, rel=0.15)
    assert est.horizon_row == pytest.approx(SIZE[1] / 2 - focal * np.tan(np.radians(elevation)),
                                            abs=0.07 * focal)  # 2.5 deg at 40 deg
    assert 0 < est.jackknife_deg < 5.0  # six people decide it
    assert est.n_people == 6 and est.n_groups == 6  # jackknifed over the people


def test_one_walker_going_away_measures_it_over_their_steps():
    rng = np.random.default_rng(7)
    rows, heights, labels, times = scene_boxes(30.0, 6.0, 700.0, rng, n_people=1, seconds=4.0,
                                               heading=np.pi / 2 - 0.3)
    est = estimate_elevation(rows, heights, labels, times, SIZE, 700.0)
    assert est is not None and est.n_people == 1 and est.n_groups == 8  # eight half-second steps
    # noise-free boxes: the camera height's grid (48 steps over 0.4-30 statures) leaves up to 2 deg
    # (seeds 0-7)
    assert est.elevation_deg == pytest.approx(30.0, abs=2.5)
    short = times < 1.5  # under four steps: too little to tell
    assert estimate_elevation(rows[short], heights[short], labels[short], times[short], SIZE, 700.0) is None


def test_a_focal_length_guessed_widens_the_spread_but_not_across_the_truth():
    rng = np.random.default_rng(3)
    focal = default_focal(SIZE) * 1.3  # the lens is longer than the guess
    rows, heights, labels, times = scene_boxes(30.0, 6.0, focal, rng)
    est = estimate_elevation(rows, heights, labels, times, SIZE)
    assert est is not None and not est.focal_given
    assert est.focal_spread_deg > 3.0
    assert abs(est.elevation_deg - 30.0) <= est.spread_deg + 2.0
    assert est.spread_deg == pytest.approx(np.hypot(est.jackknife_deg, est.focal_spread_deg))


def test_the_exact_form_is_the_ground_line_for_a_level_camera():
    rows = np.array([300.0, 400.0, 500.0])
    level = box_height_px(rows, 0.0, 2.0, 600.0, 288.0)
    np.testing.assert_allclose(level, (rows - 288.0) / 2.0)
    assert np.isnan(box_height_px(np.array([100.0]), 0.0, 2.0, 600.0, 288.0)).all()  # above the horizon
    deep = box_height_px(rows, 0.0, 2.0, 600.0, 288.0, depth=0.25)
    assert np.all(deep > level)  # the crown farther away, so nearer the horizon: a taller box
    # ... by the nearer distance's share: crown row cy - f (H - 1) / (D + depth)
    distance = 2.0 * 600.0 / (rows - 288.0)
    np.testing.assert_allclose(deep, (rows - 288.0) - 600.0 * 1.0 / (distance + 0.25))


def test_a_scene_that_does_not_decide_it_gives_none():
    rng = np.random.default_rng(5)
    rows, heights, labels, times = scene_boxes(20.0, 6.0, 700.0, rng)
    assert estimate_elevation(rows[labels == 0][:20], heights[labels == 0][:20], labels[labels == 0][:20],
                              times[labels == 0][:20], SIZE) is None  # 0.8 s: two steps of one person
    flat = np.full(200, 400.0)  # everyone's feet on one row
    assert estimate_elevation(flat, np.full(200, 100.0), np.arange(200) % 5, np.arange(200) / FPS,
                              SIZE) is None
    assert estimate_elevation(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), SIZE) is None


def test_boxes_that_disagree_or_a_camera_beyond_the_range_give_none():
    rng = np.random.default_rng(2)
    rows, heights, labels, times = scene_boxes(30.0, 6.0, 700.0, rng)
    heights_nan = heights.copy()
    heights_nan[::7] = np.nan  # unusable boxes are left out, not fitted
    assert estimate_elevation(rows, heights_nan, labels, times, SIZE, 700.0).jackknife_deg < 2.0
    # statures a further 0.75-1.25 x apart person by person (children among adults): each person
    # left out moves the fit by degrees, a jackknife over 10 deg, no estimate
    mixed = heights * np.array([0.75, 1.0, 1.2, 0.8, 1.25, 1.0])[labels]
    assert estimate_elevation(rows, mixed, labels, times, SIZE, 700.0) is None
    capped = HorizonSettings(elevation_range_deg=(-10.0, 20.0))  # the best fit at the range's end
    assert estimate_elevation(rows, heights, labels, times, SIZE, 700.0, capped) is None


def test_settings_are_validated():
    with pytest.raises(ValueError, match="elevation_range_deg"):
        estimate_elevation(np.zeros(1), np.ones(1), np.zeros(1), np.zeros(1), SIZE,
                           settings=HorizonSettings(elevation_range_deg=(40.0, 10.0)))
    with pytest.raises(ValueError, match="focal"):
        estimate_elevation(np.zeros(1), np.ones(1), np.zeros(1), np.zeros(1), SIZE, focal=-1.0)
    with pytest.raises(ValueError, match="3 grid points"):
        estimate_elevation(np.zeros(1), np.ones(1), np.zeros(1), np.zeros(1), SIZE,
                           settings=HorizonSettings(elevation_step_deg=200.0))
    with pytest.raises(ValueError, match="as long as each other"):
        estimate_elevation(np.zeros(3), np.ones(2), np.zeros(3), np.zeros(3), SIZE)
