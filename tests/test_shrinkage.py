"""The walk's gait drawn towards the training gaits' mean (track/shrinkage.py)."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from dualgait.track.appearance import AppearanceModel
from dualgait.track.evaluate import evaluate, load_truth
from dualgait.track.frames import PreparedFrames
from dualgait.track.observe import from_folder
from dualgait.track.settings import TrackerSettings
from dualgait.track.shrinkage import mean_gait_weight, shrunk_gait
from dualgait.track.tracker import GaitTracker, smoothed_kinematic_gait


def _walk_at(app: AppearanceModel, weight: float, n: int = 12, seed: int = 0):
    """Appearances the model itself makes of a walk whose visual gait coefficient is
    ``m + weight (g - m)`` at every frame, and the trace of its tracked pose, view, shape and
    gait (``g`` at the trace's gait angle)."""
    rng = np.random.default_rng(seed)
    model = app.model
    trace = SimpleNamespace(phase=rng.uniform(0, 2 * np.pi, n), view=rng.uniform(0, 360, n),
                            shape=rng.dirichlet(np.ones(len(app.shape_prototypes)), n),
                            gait=np.full(n, rng.uniform(0, 2 * np.pi)))
    mean = model.vggm.gait_coefs_.mean(axis=0)
    appearances = []
    for t in range(n):
        q = app.given_view_shape_phase(app.view_coef(trace.view[t]), app.shape_coef(trace.shape[t]),
                                       trace.phase[t])
        gait = mean + weight * (app.gait_coef(trace.gait[t]) - mean)
        appearances.append(app.observe(app.basis @ (gait @ q)))
    return PreparedFrames(appearances, np.ones(n, dtype=bool)), trace


@pytest.mark.parametrize("weight", [0.0, 0.35, 0.8, 1.0])
def test_the_weight_of_a_walk_between_the_mean_and_its_gait_is_found(tracking_model, weight):
    """Silhouettes the model makes at a gait part-way from the mean to the tracked one give that
    part back (Eq. 13 is quadratic in the gait, so exactly, to rounding)."""
    model, _ = tracking_model
    app = AppearanceModel(model, 0.75)
    frames, trace = _walk_at(app, weight)
    assert mean_gait_weight(app, frames, trace) == pytest.approx(weight, abs=1e-3)
    sharper = AppearanceModel(model, 0.1)  # sigma cancels: no constant of its own
    assert mean_gait_weight(sharper, frames, trace) == pytest.approx(weight, abs=1e-3)


def test_the_weight_stays_between_the_mean_and_the_tracked_gait(tracking_model):
    model, _ = tracking_model
    app = AppearanceModel(model, 0.75)
    for weight, expected in ((1.6, 1.0), (-0.5, 0.0)):
        frames, trace = _walk_at(app, weight)
        assert mean_gait_weight(app, frames, trace) == expected
    frames, trace = _walk_at(app, 0.3)
    unused = PreparedFrames([None] * len(frames.valid), np.zeros(len(frames.valid), dtype=bool))
    assert mean_gait_weight(app, unused, trace) == 1.0  # nothing to go by: the tracked gait
    half = PreparedFrames(frames.appearances[:6] + [None] * 6, np.arange(12) < 6)
    assert mean_gait_weight(app, half, trace) == pytest.approx(0.3, abs=1e-3)  # used frames only


def test_shrunk_gait_is_the_step_from_the_mean():
    mean, kappa = np.array([1.0, 2.0]), np.array([[3.0, 2.0], [1.0, 0.0]])
    np.testing.assert_allclose(shrunk_gait(mean, kappa, 0.25), [[1.5, 2.0], [1.0, 1.5]])
    np.testing.assert_array_equal(shrunk_gait(mean, kappa, 1.0), kappa)


@pytest.fixture(scope="module")
def near_the_mean(tmp_path_factory):
    """A default gait the tracking model never saw whose silhouettes ask for a gait well towards the
    training gaits' mean (weight 0.36 measured), on a character it never saw, camera orbiting."""
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters
    from dualgait.render.sequence import SequenceCamera, render_sequence

    out = tmp_path_factory.mktemp("near_the_mean")
    render_sequence(default_motions()[8], default_characters()[4], out,
                    SequenceCamera(view_deg=60, orbit_deg_s=20), fps=30, progress=False)
    return out


def test_the_tracker_s_kinematics_take_the_weighted_gait(tracking_model, near_the_mean):
    """The weight moves the kinematics only: pose, view, shape and gait are tracked as without it,
    the joints are those of the gait that far from the mean (recorded in the meta), nearer the
    truth here, and live tracking gets the same."""
    model, _ = tracking_model
    obs = from_folder(near_the_mean / "frames", 30)
    off = replace(TrackerSettings(), mean_gait_shrinkage=False)
    a = GaitTracker(model, n_particles=100, random_state=3).track(obs)
    b = GaitTracker(model, n_particles=100, random_state=3, settings=off).track(obs)
    for name in ("phase", "view_deg", "gait_angle", "shape_weights"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    w = a.meta["mean_gait_weight"]
    assert 0.2 <= w <= 0.6 and b.meta["mean_gait_weight"] == 1.0
    truth = load_truth(near_the_mean / "truth.npz")
    assert evaluate(a, truth, model)["err1_mm"] < evaluate(b, truth, model)["err1_mm"]  # 13.7 mm vs 14.0
    window = int(round(TrackerSettings().gait_smoothing_s * obs.fps))
    kappa = smoothed_kinematic_gait(model, a.trace, window)
    mean = model.kggm.gait_coefs_.mean(axis=0)
    for result, weight in ((a, w), (b, 1.0)):
        z = model.kggm.synthesize(shrunk_gait(mean, kappa, weight), a.trace.phase)
        np.testing.assert_allclose(result.rotations, model.space.decode(z), atol=1e-6)
    live = GaitTracker(model, n_particles=100, random_state=3).start(fps=obs.fps)
    for mask in obs.masks:
        live.step(mask)
    c = live.finish()  # live tracking keeps the appearances for the weight too
    assert c.meta["mean_gait_weight"] == w
    np.testing.assert_allclose(c.joints, a.joints, rtol=0, atol=1e-9)
