"""The walk's gait drawn towards the training gaits' mean (track/shrinkage.py)."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from dualgait.track.appearance import AppearanceModel, factored_loglik
from dualgait.track.frames import PreparedFrames
from dualgait.track.observe import from_folder
from dualgait.track.settings import TrackerSettings
from dualgait.track.shrinkage import mean_gait_weight, shrunk_gait
from dualgait.track.tracker import GaitTracker, smoothed_kinematic_gait


def _walk_at(app: AppearanceModel, weight: float, n: int = 12, seed: int = 0, noise: float = 0.0):
    """Appearances the model itself makes of a walk whose visual gait coefficient is
    ``m + weight (g_t - m)`` at frame t (plus pixel noise of spread ``noise``), and the trace of
    its tracked pose, view, shape and gait (``g_t`` at the trace's gait angle, a different one
    each frame)."""
    rng = np.random.default_rng(seed)
    model = app.model
    trace = SimpleNamespace(phase=rng.uniform(0, 2 * np.pi, n), view=rng.uniform(0, 360, n),
                            shape=rng.dirichlet(np.ones(len(app.shape_prototypes)), n),
                            gait=rng.uniform(0, 2 * np.pi, n))
    mean = model.vggm.gait_coefs_.mean(axis=0)
    appearances = []
    for t in range(n):
        q = app.given_view_shape_phase(app.view_coef(trace.view[t]), app.shape_coef(trace.shape[t]),
                                       trace.phase[t])
        gait = mean + weight * (app.gait_coef(trace.gait[t]) - mean)
        y = app.basis @ (gait @ q)
        appearances.append(app.observe(y + noise * rng.standard_normal(y.shape)))
    return PreparedFrames(appearances, np.ones(n, dtype=bool)), trace


@pytest.mark.parametrize("weight", [0.0, 0.35, 0.8, 1.0])
def test_the_weight_of_a_walk_between_the_mean_and_its_gait_is_found(tracking_model, weight):
    """Silhouettes the model makes at a gait part-way from the mean to the tracked one give that
    part back (Eq. 13 is quadratic in the gait, so exactly, to rounding: ~1e-7 measured)."""
    model, _ = tracking_model
    app = AppearanceModel(model, 0.75)
    frames, trace = _walk_at(app, weight)
    assert mean_gait_weight(app, frames, trace) == pytest.approx(weight, abs=1e-6)


def test_the_weight_maximizes_eq_13_summed_over_the_walk(tracking_model):
    """On noisy appearances the closed form is the best weight of Eq. 13 itself
    (:func:`factored_loglik` summed over the frames), within a step of a fine grid."""
    model, _ = tracking_model
    app = AppearanceModel(model, 0.75)
    frames, trace = _walk_at(app, 0.5, noise=0.5, seed=1)
    mean = model.vggm.gait_coefs_.mean(axis=0)
    grid = np.linspace(0.0, 1.0, 1001)
    total = np.zeros_like(grid)
    for t, obs in enumerate(frames.appearances):
        q = app.given_view_shape_phase(app.view_coef(trace.view[t]), app.shape_coef(trace.shape[t]),
                                       trace.phase[t])
        gaits = mean + grid[:, None] * (app.gait_coef(trace.gait[t]) - mean)
        total += factored_loglik(obs, gaits, q, app.sigma)
    best = grid[np.argmax(total)]
    assert 0.05 < best < 0.95  # inside: the clip plays no part
    assert mean_gait_weight(app, frames, trace) == pytest.approx(best, abs=1e-3)


def test_the_weight_stays_between_the_mean_and_the_tracked_gait(tracking_model):
    model, _ = tracking_model
    app = AppearanceModel(model, 0.75)
    for weight, expected in ((1.6, 1.0), (-0.5, 0.0)):
        frames, trace = _walk_at(app, weight)
        assert mean_gait_weight(app, frames, trace) == expected
    frames, trace = _walk_at(app, 0.3)
    unused = PreparedFrames([None] * len(frames.valid), np.zeros(len(frames.valid), dtype=bool))
    assert mean_gait_weight(app, unused, trace) == 1.0  # nothing to go by: the tracked gait
    other, _ = _walk_at(app, 0.9)  # the same trace, silhouettes at another weight
    used = np.arange(12) < 6
    mixed = PreparedFrames(frames.appearances[:6] + other.appearances[6:], used)
    assert mean_gait_weight(app, mixed, trace) == pytest.approx(0.3, abs=1e-6)  # used frames only
    live = PreparedFrames([None] * 12, used, projections=np.stack([o.y_basis for o in mixed.appearances]))
    assert mean_gait_weight(app, live, trace) == pytest.approx(0.3, abs=1e-6)  # as live tracking keeps them


def test_shrunk_gait_is_the_step_from_the_mean():
    mean, kappa = np.array([1.0, 2.0]), np.array([[3.0, 2.0], [1.0, 0.0]])
    np.testing.assert_allclose(shrunk_gait(mean, kappa, 0.25), [[1.5, 2.0], [1.0, 1.5]])
    np.testing.assert_array_equal(shrunk_gait(mean, kappa, 1.0), kappa)
    # weight 1 is the tracked gait exactly, also where (kappa - mean) + mean rounds off it
    assert shrunk_gait(np.array([0.7]), np.array([0.1]), 1.0)[0] == 0.1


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
    the joints are those of the gait that far from the mean (recorded in the meta), and live
    tracking gets the same."""
    model, _ = tracking_model
    obs = from_folder(near_the_mean / "frames", 30)
    off = replace(TrackerSettings(), mean_gait_shrinkage=False)
    a = GaitTracker(model, n_particles=100, random_state=3).track(obs)
    b = GaitTracker(model, n_particles=100, random_state=3, settings=off).track(obs)
    for name in ("phase", "view_deg", "gait_angle", "shape_weights"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    w = a.meta["mean_gait_weight"]
    assert 0.2 <= w <= 0.6 and b.meta["mean_gait_weight"] == 1.0
    window = int(round(TrackerSettings().gait_smoothing_s * obs.fps))
    kappa = smoothed_kinematic_gait(model, a.trace, window)
    mean = model.kggm.gait_coefs_.mean(axis=0)
    for result, weight in ((a, w), (b, 1.0)):
        z = model.kggm.synthesize(shrunk_gait(mean, kappa, weight), a.trace.phase)
        np.testing.assert_allclose(result.rotations, model.space.decode(z), atol=1e-6)
    live = GaitTracker(model, n_particles=100, random_state=3).start(fps=obs.fps)
    for mask in obs.masks:
        live.step(mask)
    c = live.finish()  # live tracking keeps the frames' projections for the weight too
    assert c.meta["mean_gait_weight"] == w
    np.testing.assert_allclose(c.joints, a.joints, rtol=0, atol=1e-9)
