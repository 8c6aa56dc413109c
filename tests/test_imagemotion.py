"""The view a static camera's image motion implies (track.imagemotion) and its use as a prior."""

import dataclasses

import numpy as np
import pytest
from dualgait.track.circular import angle_diff
from dualgait.track.imagemotion import MotionViewSettings, local_slopes, motion_view

FPS, FOCAL, SIZE, STATURE = 30.0, 900.0, (1280, 720), 1.7


def _rotate(v: np.ndarray, deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([np.cos(a) * v[0] - np.sin(a) * v[1], np.sin(a) * v[0] + np.cos(a) * v[1]])


def crossing(view_deg: float, start=(1.5, 8.0), speed=1.3, seconds=3.0, swing=0.03, seed=0):
    """A walker on the ground seen by a pinhole camera at the origin looking along +Z, starting
    at ``start`` (X, Z metres) and first seen at ``view_deg`` (dualgait's: 0 walking towards the
    camera, 90 seen from the left). Returns crop centres, box heights (with the stride's swing
    and pixel noise) and the true view of every frame."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FPS)) / FPS
    p0 = np.array(start)
    heading = _rotate(-p0 / np.linalg.norm(p0), -view_deg)  # the camera direction turned by -view
    pos = p0 + speed * t[:, None] * heading
    to_camera = -pos / np.linalg.norm(pos, axis=1, keepdims=True)
    true = np.degrees(np.arctan2(heading[0] * to_camera[:, 1] - heading[1] * to_camera[:, 0],
                                 (heading * to_camera).sum(axis=1))) % 360
    x = FOCAL * pos[:, 0] / pos[:, 1] + SIZE[0] / 2 + rng.normal(0, 1.5, len(t))
    h = FOCAL * STATURE / pos[:, 1] * (1 + swing * np.sin(2 * np.pi * t / 0.55)) + rng.normal(0, 1, len(t))
    centres = np.column_stack([x, np.full(len(t), SIZE[1] / 2)])
    return centres, h, true


def test_local_slopes_are_least_squares_slopes_over_the_window():
    rng = np.random.default_rng(1)
    t = np.arange(40) / 10
    y = 3.0 * t + rng.normal(0, 0.1, 40)
    valid = rng.random(40) > 0.2
    slope, se, n = local_slopes(t, y, valid, 5)
    for i in (0, 17, 39):
        w = valid & (np.abs(np.arange(40) - i) <= 5)
        fit = np.polyfit(t[w], y[w], 1)
        resid = y[w] - np.polyval(fit, t[w])
        np.testing.assert_allclose(slope[i], fit[0], rtol=1e-9)
        spread = ((t[w] - t[w].mean()) ** 2).sum()
        np.testing.assert_allclose(se[i], np.sqrt(resid @ resid / (w.sum() - 2) / spread), rtol=1e-6)
        assert n[i] == w.sum()
    assert np.all(np.abs(slope - 3) < 5 * se)


@pytest.mark.parametrize("view", [20.0, 60.0, 120.0, 160.0, 250.0, 300.0])
def test_the_image_motion_gives_the_view(view):
    """With the true focal length within 10 deg (the swing and pixel noise), and the spread covers
    the error; the floor keeps it at least 20 deg."""
    centres, h, true = crossing(view)
    est, sigma = motion_view(centres, h, np.ones(len(h), bool), FPS, SIZE, focal=FOCAL)
    ok = np.isfinite(est)
    assert ok.mean() > 0.95
    err = np.abs(angle_diff(est[ok], true[ok], 360.0))
    assert np.median(err) < 6 and err.max() < 15, err.max()
    assert (sigma[ok] >= 20).all() and (err < 2 * sigma[ok]).all()


@pytest.mark.parametrize("view", [35.0, 145.0, 215.0, 325.0])
def test_a_wrong_focal_length_never_takes_the_view_to_its_mirror(view):
    """The focal length guessed 1.5 x off either way stretches the view towards 90 or away, but
    the walker still comes closer or goes away: every frame is nearer the view than its mirror."""
    centres, h, true = crossing(view)
    for focal in (FOCAL / 1.5, FOCAL * 1.5):
        est, _ = motion_view(centres, h, np.ones(len(h), bool), FPS, SIZE, focal=focal)
        ok = np.isfinite(est)
        assert ok.mean() > 0.95
        mirror = (180.0 - true) % 360
        err = np.abs(angle_diff(est[ok], true[ok], 360))
        assert (err < np.abs(angle_diff(est[ok], mirror[ok], 360))).all()


def test_no_prior_without_motion_or_frames():
    centres, h, _ = crossing(60.0, speed=0.0)  # standing: swing and noise only
    est, sigma = motion_view(centres, h, np.ones(len(h), bool), FPS, SIZE, focal=FOCAL)
    assert np.isnan(est).all() and np.isnan(sigma).all()
    centres, h, _ = crossing(60.0)
    few = np.zeros(len(h), bool)
    few[:4] = True
    assert np.isnan(motion_view(centres, h, few, FPS, SIZE)[0]).all()
    with pytest.raises(ValueError, match="focal_factor"):
        motion_view(centres, h, np.ones(len(h), bool), FPS, SIZE,
                    settings=MotionViewSettings(focal_factor=0.5))


def test_prior_only_for_footage_from_a_static_camera(tracking_model, tmp_path):
    """A static render sequence's frames (its record says so), a video, or a folder said to be
    static get the prior; a plain folder, pre-cropped silhouettes or a calibrated track do not."""
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters
    from dualgait.render.sequence import SequenceCamera, render_sequence
    from dualgait.track.appearance import AppearanceModel
    from dualgait.track.frames import prepare_frames
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import from_folder

    model, _ = tracking_model
    seq = tmp_path / "seq"
    render_sequence(default_motions()[12], default_characters()[4], seq,
                    SequenceCamera(static_view_deg=50.0, distance=7.0, size=(640, 360), focal_px=500.0),
                    fps=30, progress=False)
    app, rng = AppearanceModel(model, 0.75), np.random.default_rng(0)
    static = from_folder(seq / "frames", 30.0)
    assert static.origin.static_camera
    with np.load(seq / "truth.npz") as t:
        true = t["view_deg"]
    frames = prepare_frames(app, static, None, rng, motion=MotionViewSettings())
    ok = np.isfinite(frames.view_prior)
    assert ok.mean() > 0.8
    assert np.median(np.abs(angle_diff(frames.view_prior[ok], true[ok], 360.0))) < 20
    prior = frames.view_prior_at(int(np.flatnonzero(ok)[0]))
    assert not prior.calibrated and prior.sigma_deg >= 20
    plain = dataclasses.replace(static, origin=dataclasses.replace(static.origin, static_camera=False))
    assert prepare_frames(app, plain, None, rng, motion=MotionViewSettings()).view_prior is None
    assert prepare_frames(app, static, None, rng, motion=None).view_prior is None
    calibrated = prepare_frames(app, static, load_camera(seq / "truth.npz", len(static.masks)), rng,
                                motion=MotionViewSettings())
    assert calibrated.view_prior_sigma is None and calibrated.view_prior_at(5).calibrated


def test_which_sequence_cameras_stay_put():
    """A render sequence's camera is static unless it orbits the walker; a record without one
    is not known to be static."""
    from dataclasses import asdict

    from dualgait.render.sequence import SequenceCamera, static_camera

    def record(camera: SequenceCamera) -> dict:
        return {"settings": {"camera": asdict(camera)}}

    assert static_camera(record(SequenceCamera(view_deg=45.0)))
    assert static_camera(record(SequenceCamera(static_view_deg=50.0)))
    assert static_camera(record(SequenceCamera(camera_at=(0.0, 1.5, 6.0))))
    assert not static_camera(record(SequenceCamera(view_deg=60.0, orbit_deg_s=30.0)))
    assert not static_camera(None) and not static_camera({"settings": {}})


def elevated_crossing(view_deg: float, elevation_deg: float, ground=(1.5, 8.0), speed=1.3, seconds=3.0,
                      seed=0):
    """As :func:`crossing`, from a camera looking down ``elevation_deg`` at the walker's hip where
    the walk starts (ground X, Z metres): the box is the projected head to feet, the centre the
    projected hip, bobbing 2 cm with each step, both with 1 px of noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FPS)) / FPS
    p0 = np.array(ground)
    heading = _rotate(-p0 / np.linalg.norm(p0), -view_deg)
    pos = p0 + speed * t[:, None] * heading
    to_camera = -pos / np.linalg.norm(pos, axis=1, keepdims=True)
    true = np.degrees(np.arctan2(heading[0] * to_camera[:, 1] - heading[1] * to_camera[:, 0],
                                 (heading * to_camera).sum(axis=1))) % 360
    e = np.radians(elevation_deg)
    eye = np.array([0.0, 0.9 + np.linalg.norm(p0) * np.tan(e), 0.0])
    fwd, up = np.array([0.0, -np.sin(e), np.cos(e)]), np.array([0.0, np.cos(e), np.sin(e)])

    def project(y: float) -> np.ndarray:
        d = np.column_stack([pos[:, 0], np.full(len(t), y), pos[:, 1]]) - eye
        z = d @ fwd
        return np.column_stack([FOCAL * d[:, 0] / z + SIZE[0] / 2, SIZE[1] / 2 - FOCAL * (d @ up) / z])

    bob = 0.02 * np.cos(4 * np.pi * t / 1.1)
    head, hip, feet = project(STATURE), project(0.9 + bob), project(0.0)
    noise = rng.normal(0, 1.0, (len(t), 3))
    return hip + noise[:, :2], feet[:, 1] - head[:, 1] + noise[:, 2], true


@pytest.mark.parametrize("view", [0.0, 30.0, 60.0, 150.0, 180.0, 210.0, 330.0])
def test_an_elevated_camera_s_image_motion_gives_the_view_with_its_elevation(view):
    """From 40 deg above, a walker coming closer is foreshortened more, which hides their growth:
    taken for level the prior leans towards side-on by 15-60 deg; told the elevation (5 deg off,
    the focal length 20 % off) it reads the path on the ground within 10 deg."""
    centres, h, true = elevated_crossing(view, 40.0)
    ok = np.ones(len(h), bool)
    told, sigma = motion_view(centres, h, ok, FPS, SIZE, focal=1.2 * FOCAL, elevation_deg=35.0)
    level, _ = motion_view(centres, h, ok, FPS, SIZE, focal=1.2 * FOCAL)
    err_told = np.abs(angle_diff(told, true, 360.0))
    err_level = np.abs(angle_diff(level, true, 360.0))
    assert np.isfinite(told).mean() > 0.9  # walking at the camera too: the path, not the growth
    assert np.nanmedian(err_told) < 10.0 and np.nanmedian(err_level) > np.nanmedian(err_told) + 5.0


def test_motion_view_refuses_an_elevation_beyond_85_deg():
    centres, h, _ = crossing(60.0)
    with pytest.raises(ValueError, match="elevation_deg"):
        motion_view(centres, h, np.ones(len(h), bool), FPS, SIZE, elevation_deg=90.0)
