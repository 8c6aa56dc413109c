"""Algorithm 1's steps one at a time, on appearances the model itself synthesizes (known state)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from dualgait.track.algorithm1 import (
    FilterContext,
    FilterPass,
    estimate_gait,
    initial_state,
    likelihood_table,
    lookup,
    pose_view_estimate,
    predict,
    refine,
    shape_estimate,
    update,
    update_pose_view,
    update_shape,
    within,
)
from dualgait.track.appearance import AppearanceModel
from dualgait.track.circular import TAU, angle_diff, wrapped_normal_logpdf
from dualgait.track.dynamics import DynamicsNoise, ViewPrior, log_posterior, log_prior
from dualgait.track.gait import FixedGait, RandomWalkGait, SegmentalGait
from dualgait.track.settings import TrackerSettings
from dualgait.track.sjd import GaitModes, SJDSettings
from dualgait.track.tracker import GaitTracker, check_random_state, restart_generators
from dualgait.track.viewscan import ViewScanSettings

TRUE_PHASE, TRUE_VIEW, TRUE_NU = 1.2, 60.0, 2.0


@pytest.fixture(scope="module")
def app(tracking_model):
    return AppearanceModel(tracking_model[0], TrackerSettings().sigma)


@pytest.fixture(scope="module")
def sharp(tracking_model):
    """The same model with a sharp likelihood (sigma 0.1, not 0.75): a few frames decide."""
    return AppearanceModel(tracking_model[0], 0.1)


@pytest.fixture(scope="module")
def truth(app):
    """The model's own appearance at a known state, as the filter observes it."""
    weights = np.full(app.shape_prototypes.shape[0], 1.0 / app.shape_prototypes.shape[0])
    return app.observe(app.synthesize(TRUE_PHASE, TRUE_VIEW, weights, TRUE_NU)), weights


def _ctx(app, seed=0, **settings):
    return FilterContext(
        app,
        dataclasses.replace(TrackerSettings(), **settings),
        DynamicsNoise(),
        np.random.default_rng(seed),
        30.0,
        200,
        init_phase=TRUE_PHASE,
        init_view_deg=TRUE_VIEW,
    )


def _table(app, ctx, obs, weights, nu):
    m = app.given_shape_gait(app.shape_coef(weights), app.gait_coef(nu))
    return likelihood_table(ctx, obs, m, None)


def test_eq14_log_prior_is_the_sum_of_each_variables_factor():
    noise, rng = DynamicsNoise(), np.random.default_rng(0)
    phase, centre = rng.uniform(0, TAU, 50), rng.uniform(0, TAU, 50)
    view, vcentre = rng.uniform(0, 360, 50), rng.uniform(0, 360, 50)
    logits, lcentre = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    expected = wrapped_normal_logpdf(phase, centre, noise.phase + 1e-3) + wrapped_normal_logpdf(
        np.radians(view), np.radians(vcentre), np.radians(noise.view_deg)
    )
    np.testing.assert_array_equal(log_prior(noise, phase=(phase, centre), view=(view, vcentre)), expected)
    np.testing.assert_allclose(
        log_prior(noise, logits=(logits, lcentre)),
        -0.5 * ((logits - lcentre) ** 2).sum(1) / noise.shape_logit**2,
    )
    np.testing.assert_array_equal(log_posterior(np.ones(3), np.arange(3.0)), [1.0, 2.0, 3.0])  # Eq. 12
    with pytest.raises(ValueError, match="at least one"):
        log_prior(noise)


def test_the_process_noise_is_per_second_whatever_the_frame_rate():
    noise = DynamicsNoise()
    assert noise.at_fps(30.0) is noise  # the reference rate: the same noise, the same bits
    slow = noise.at_fps(7.5)  # four times fewer frames: each random walk twice as wide per frame
    assert (slow.phase, slow.view_deg, slow.shape_logit, slow.gait) == pytest.approx(
        (2 * noise.phase, 2 * noise.view_deg, 2 * noise.shape_logit, 2 * noise.gait))
    assert slow.speed == noise.speed and slow.reference_fps == noise.reference_fps
    assert noise.at_fps(120.0).view_deg == pytest.approx(noise.view_deg / 2)
    for bad in (0.0, -5.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="^fps must be a positive number"):
            noise.at_fps(bad)
    with pytest.raises(ValueError, match="^reference_fps must be a positive number"):
        DynamicsNoise(reference_fps=0.0).at_fps(30.0)
    DynamicsNoise(speed=0.0).validate()  # an ablation: each particle keeps the cadence it was drawn with


@pytest.fixture(scope="module")
def fast_orbit(tmp_path_factory):
    """The tests' unseen walk under a camera orbiting at 60 deg/s, rendered at 30 frames/s."""
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters
    from dualgait.render.sequence import SequenceCamera, render_sequence
    from dualgait.track.observe import from_folder

    out = tmp_path_factory.mktemp("fast_orbit")
    render_sequence(default_motions()[12], default_characters()[4], out,
                    SequenceCamera(view_deg=60, orbit_deg_s=60), fps=30, progress=False)
    return from_folder(out / "frames", 30).masks, np.load(out / "truth.npz")["view_deg"]


def test_a_low_frame_rate_follows_a_turning_view(tracking_model, fast_orbit):
    """Every 5th frame (6 frames/s, the view 12 deg further each frame): with the noise per frame
    of 30 frames/s the view walk is too narrow to keep up (27-40 deg off in a scratch run of
    seeds 0-2); taken per second it follows (7-8 deg)."""
    model, _ = tracking_model
    masks, true_view = fast_orbit[0][::5], fast_orbit[1][::5]

    def view_error(noise: DynamicsNoise, seed: int) -> float:
        r = GaitTracker(model, algorithm="alg3", n_particles=100, noise=noise, random_state=seed).track(
            masks, fps=6.0)
        err = np.minimum(np.abs(angle_diff(r.view_deg, true_view, 360.0)),  # modulo the mirror
                         np.abs(angle_diff(180.0 - r.view_deg, true_view, 360.0)))
        return float(np.median(err[r.valid]))

    per_second = [view_error(DynamicsNoise(), seed) for seed in range(3)]
    per_frame = [view_error(DynamicsNoise(reference_fps=6.0), seed) for seed in range(3)]  # no scaling
    assert max(per_second) <= 15.0, per_second
    assert np.mean(per_frame) >= 2 * np.mean(per_second), (per_frame, per_second)


def test_predict_moves_pose_forward_at_its_speed_and_keeps_the_noise_free_centre(app, truth):
    ctx = _ctx(app)
    state, _, _ = initial_state(ctx, truth[0], None)
    before = dataclasses.replace(state)
    predict(state, ctx)
    np.testing.assert_allclose(angle_diff(state.pred_phase, before.phase), state.speed, atol=1e-12)
    assert (state.speed >= ctx.min_speed).all()
    np.testing.assert_array_equal(state.pred_view, before.view)  # the view's centre: no drift
    np.testing.assert_array_equal(state.pred_logits, before.logits)
    step = np.abs(angle_diff(state.phase, state.pred_phase))
    assert 0.5 * DynamicsNoise().phase < step.std() < 2 * DynamicsNoise().phase  # the process noise


def test_update_pose_view_finds_the_pose_and_view_of_the_appearance(app, truth):
    ctx = _ctx(app)
    obs, weights = truth
    state, _, _ = initial_state(ctx, obs, None)
    update_pose_view(state, ctx, _table(app, ctx, obs, weights, TRUE_NU), refine=False)
    phase, view, near = pose_view_estimate(state, ctx.settings)
    assert abs(angle_diff(phase, TRUE_PHASE)) < 0.15 and abs(angle_diff(view, TRUE_VIEW, 360.0)) < 10
    assert near.sum() > 0.5 * len(near)  # most particles in that mode
    # the posterior each particle carries is its table value
    np.testing.assert_allclose(
        state.pv_loglik, lookup(_table(app, ctx, obs, weights, TRUE_NU), state.view, state.phase)
    )


def test_refine_weighs_by_the_new_likelihood_over_the_old(app, truth):
    """The same table again, no MCMC moves: uniform weights, the particles stay as they are."""
    ctx = _ctx(app, mcmc_steps=0)
    obs, weights = truth
    state, _, _ = initial_state(ctx, obs, None)
    table = _table(app, ctx, obs, weights, TRUE_NU)
    update_pose_view(state, ctx, table, refine=False)
    kept = state.phase.copy(), state.view.copy()
    update_pose_view(state, ctx, table, refine=True)
    np.testing.assert_array_equal(state.phase, kept[0])
    np.testing.assert_array_equal(state.view, kept[1])


def test_update_shape_moves_towards_the_shape_of_the_appearance(sharp):
    """Frame after frame (predict, update shape) the weights move to the appearance's shape."""
    app = sharp
    n_shapes = app.shape_prototypes.shape[0]
    target = np.eye(n_shapes)[0] * 0.8 + 0.2 / n_shapes
    obs = app.observe(app.synthesize(TRUE_PHASE, TRUE_VIEW, target, TRUE_NU))
    ctx = _ctx(app, seed=1)
    state, _, _ = initial_state(ctx, obs, None)
    qs = app.fix_view_pose(app.given_gait(app.gait_coef(TRUE_NU)), app.view_coef(TRUE_VIEW),
                           app.pose_features(TRUE_PHASE))
    start = shape_estimate(state)
    for _ in range(10):
        predict(state, ctx)
        update_shape(state, ctx, obs, qs, refine=False)
    end = shape_estimate(state)
    assert end[0] > start[0] + 0.15  # measured 0.2 -> 0.5 on the default characters
    assert np.abs(end - target).sum() < 0.7 * np.abs(start - target).sum()
    assert state.shape_loglik.shape == (ctx.settings.n_shape,)


@pytest.mark.parametrize("kind", ["walk", "sjd"])
def test_estimate_gait_finds_the_gait_of_the_appearance(sharp, truth, kind):
    app = sharp
    ctx = _ctx(app, seed=2)
    obs, weights = truth
    view, shape = app.view_coef(TRUE_VIEW), app.shape_coef(weights)
    table = app.gait_loglik_table(obs, app.given_view_shape_phase(view, shape, TRUE_PHASE))
    best = np.argmax(table) * TAU / len(table)  # the gait the likelihood prefers
    if kind == "walk":
        gait = RandomWalkGait(DynamicsNoise(), ctx.settings)
        gait.start(best + 0.3, np.random.default_rng(3).normal(best + 0.3, 0.3, ctx.settings.n_gait) % TAU)
    else:
        gait = SegmentalGait(GaitModes.uniform(4), True, ctx.settings, SJDSettings(), len(app.gait_grid))
        gait.start(best + 0.3, np.empty(0))
    for _ in range(5):
        step = estimate_gait(ctx, gait, obs, view, shape, TRUE_PHASE)
    assert abs(angle_diff(gait.nu, best)) < 0.25
    assert len(step.accepted) > 0 and np.isfinite(gait.spread)


def test_fixed_gait_stays_and_reports_no_spread(app, truth):
    ctx = _ctx(app)
    gait = FixedGait(1.0)
    step = estimate_gait(ctx, gait, truth[0], None, None, 0.0)  # needs no likelihood at all
    assert gait.nu == 1.0 and gait.spread == 0.0 and step.accepted.tolist() == [1.0]


def test_update_runs_lines_3_to_9_and_refine_lines_7_to_9(app, truth):
    ctx = _ctx(app, seed=4)
    obs, _ = truth
    state, nu0, particles = initial_state(ctx, obs, None)
    gait = RandomWalkGait(DynamicsNoise(), ctx.settings)
    gait.start(nu0, particles)
    step, mode = update(state, ctx, gait, obs, None)
    assert state.pv_loglik is not None and state.shape_loglik is not None and len(step.proposed) > 0
    phase, view, near = pose_view_estimate(state, ctx.settings)
    assert mode[:2] == (phase, view) and np.array_equal(mode[2], near)  # the mode the frame leaves
    assert abs(angle_diff(phase, TRUE_PHASE)) < 0.2 and abs(angle_diff(view, TRUE_VIEW, 360.0)) < 15
    before = state.pv_loglik.copy()
    refine(state, ctx, gait, obs, None)
    assert not np.array_equal(before, state.pv_loglik)  # moved again


def test_a_pass_waits_for_the_first_usable_frame_and_runs_back_over_the_ones_before(app, truth):
    ctx = _ctx(app, seed=5)
    fpass = FilterPass(ctx, RandomWalkGait(DynamicsNoise(), ctx.settings))
    assert fpass.step(None) is None and fpass.step(None) is None
    est = [fpass.step(truth[0]) for _ in range(4)]
    assert all(e.observed for e in est) and fpass.first == 2
    trace = fpass.finish()
    assert len(trace.phase) == 6
    speed = float(np.median(fpass.state.speed))
    np.testing.assert_allclose(
        angle_diff(trace.phase[2], trace.phase[:2]), speed * np.array([2, 1]), atol=1e-12
    )


def test_online_tracking_equals_offline_for_the_same_seed(tracking_model, tracking_sequence):
    from dualgait.track.observe import from_folder

    model, _ = tracking_model
    obs = from_folder(tracking_sequence / "frames", 30)
    masks = obs.masks[:30].copy()
    masks[3] = False  # a frame without the person, bridged
    for alg in ("alg1", "alg3"):
        offline = GaitTracker(model, algorithm=alg, n_particles=60, view_scan=None,  # live has none
                              random_state=7).track(masks, fps=30)
        live = GaitTracker(model, algorithm=alg, n_particles=60, random_state=7).start(fps=30)
        estimates = [live.step(m) for m in masks]
        online = live.finish()
        assert estimates[3] is not None and not estimates[3].observed
        for name in (
            "phase",
            "phase_std",
            "view_deg",
            "view_std",
            "shape_weights",
            "gait_angle",
            "gait_std",
            "valid",
            "joints",
        ):
            np.testing.assert_array_equal(
                getattr(online, name), getattr(offline, name), err_msg=f"{alg} {name}"
            )
        np.testing.assert_array_equal([e.phase for e in estimates], offline.phase)


def test_online_restarts_equal_offline_ones(tracking_model, tracking_sequence):
    """``n_init`` runs live: each frame's estimate is the run with the most evidence so far, and
    the finished result the one :meth:`track` keeps, the run that ends ahead (seed 1: the lead
    changes hands; which run ends ahead moves with the libraries' floating point)."""
    from dualgait.track.observe import from_folder

    model, _ = tracking_model
    masks = from_folder(tracking_sequence / "frames", 30).masks[:30]
    offline = GaitTracker(model, n_particles=60, n_init=2, view_scan=None,  # live has none
                          random_state=1).track(masks, fps=30)
    live = GaitTracker(model, n_particles=60, n_init=2, random_state=1).start(fps=30)
    estimates = [live.step(m) for m in masks]
    online = live.finish()
    restarts = offline.meta["restarts"]
    assert online.meta["restarts"] == restarts
    for name in ("phase", "view_deg", "shape_weights", "gait_angle", "joints"):
        np.testing.assert_array_equal(getattr(online, name), getattr(offline, name), err_msg=name)
    runs = []  # the two runs live on their own
    for g in restart_generators(np.random.default_rng(1), 2):
        single = GaitTracker(model, n_particles=60, random_state=g).start(fps=30)
        runs.append([(single.step(m), single._live.passes[0].state.evidence.max()) for m in masks])
        single.finish()
    lead = [int(np.argmax([r[t][1] for r in runs])) for t in range(len(masks))]
    assert set(lead) == {0, 1} and restarts["kept"] == lead[-1]
    for t, e in enumerate(estimates):
        assert (e.phase, e.view_deg) == (runs[lead[t]][t][0].phase, runs[lead[t]][t][0].view_deg), t


def test_a_live_session_keeps_the_parameters_it_started_with(tracking_model, tracking_sequence):
    """Hyper-parameters set between start() and finish() do not reach that session's result (the
    passes ran with the old ones; scikit-learn's habit): the same result, bit for bit, as an
    untouched session's, its meta the configuration at start. The next session reads the new ones."""
    from dualgait.track.observe import from_folder

    model, _ = tracking_model
    masks = from_folder(tracking_sequence / "frames", 30).masks[:20]

    def session(change: dict):
        tracker = GaitTracker(model, algorithm="alg3", n_particles=60, random_state=7).start(fps=30)
        for m in masks:
            tracker.step(m)
        for key, value in change.items():
            setattr(tracker, key, value)
        return tracker, tracker.finish()

    _, untouched = session({})
    tracker, changed = session({"settings": TrackerSettings(sigma=0.5, gait_smoothing_s=0.0),
                                "algorithm": "alg1", "n_particles": 99, "elevation_deg": 20.0,
                                "random_state": 3})
    for f in dataclasses.fields(untouched):
        if isinstance(getattr(untouched, f.name), np.ndarray):
            np.testing.assert_array_equal(getattr(changed, f.name), getattr(untouched, f.name), f.name)
    assert changed.meta == untouched.meta

    keys = ("algorithm", "particles", "seed", "elevation_deg", "sigma")
    assert [changed.meta[k] for k in keys] == ["alg3", 60, 7, None, 0.75]  # as at start
    assert changed.meta["modes"] is not None
    tracker.start(fps=30)  # the next session
    for m in masks:
        tracker.step(m)
    after = tracker.finish().meta
    assert [after[k] for k in keys] == ["alg1", 99, 3, 20.0, 0.5] and after["modes"] is None


def test_online_tracking_with_a_static_calibration(tracking_model, tracking_sequence):
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import from_folder

    model, _ = tracking_model
    obs = from_folder(tracking_sequence / "frames", 30)
    camera = load_camera(tracking_sequence / "truth.npz", len(obs.masks))
    live = GaitTracker(model, algorithm="alg3", n_particles=60, random_state=0).start(fps=30, camera=camera)
    for m in obs.masks[:20]:
        live.step(m)
    result = live.finish()
    assert result.calibrated and np.isfinite(result.hip3d).all() and result.valid.all()
    truth_hip = np.load(tracking_sequence / "truth.npz")["hip3d"][:20]
    assert np.linalg.norm(result.hip3d - truth_hip, axis=1).mean() < 0.3  # metres, one causal pass
    # the geometric views it was given, as the result records them: none while the walking
    # direction is a guess (its spread above 45 deg: frames 0-4), then ever narrower, near the truth
    assert result.meta["view_prior"] == {"kind": "calibrated camera", "frames": 15}
    prior, spread = result.view_prior["view_prior_deg"], result.view_prior["view_prior_std"]
    assert np.isnan(prior[:5]).all() and np.isnan(spread[:5]).all() and np.isfinite(prior[5:]).all()
    assert spread[5] > 30 > 20 > spread[-5:].max()  # 33.6, then 16-17 deg
    error = np.abs(angle_diff(prior[5:], np.load(tracking_sequence / "truth.npz")["view_deg"][5:20], 360.0))
    assert (error < 1.5 * spread[5:]).all() and np.median(error) < 15  # 0.76 x at most; 9.3 deg


def test_the_hip_filters_direction_spread():
    """The circular standard deviation of the hypotheses' walking directions: none before a frame,
    0 when resampling left copies of one (not NaN: their mean resultant rounds above 1 at this
    direction), sigma for a narrow normal, wide when uniform."""
    from dualgait.track.globalmotion import CameraTrack, HipFilter

    camera = CameraTrack(np.eye(3)[None], np.eye(3)[None], np.zeros((1, 3)), (64, 64))
    hip_filter = HipFilter(camera, 30.0, np.random.default_rng(0), 0.5, 0.9)
    assert hip_filter.direction_spread_deg == np.inf and np.isnan(hip_filter.direction)
    rng = np.random.default_rng(1)
    copies, narrow = np.full(500, 0.6627135678391961), rng.normal(2.0, np.radians(10.0), 500)
    for direction, expected in ((copies, 0.0), (narrow, 10.0)):
        hip_filter.x = np.zeros((500, 6))
        hip_filter.x[:, 3] = direction
        assert hip_filter.direction_spread_deg == pytest.approx(expected, abs=1.0)  # 500 draws: +-0.3
        assert hip_filter.direction == pytest.approx(direction.mean(), abs=0.02)  # the mean: +-0.008 rad
    hip_filter.x[:, 3] = rng.uniform(0, TAU, 500)
    assert hip_filter.direction_spread_deg > 100  # a resultant of ~1/sqrt(500): ~150 deg


def _crossing_walk(n: int = 90, fps: float = 30.0, seed: int = 0):
    """A walker crossing a level camera 6 m away at 1.3 m/s along +x (hip 0.95 m, stature
    1.75 m): the camera, the measured hip, feet and box height (1 px noise) and the true hip."""
    from dualgait.track.globalmotion import CameraTrack

    R = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])  # world Y up, image y down
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    camera = CameraTrack(np.repeat(K[None], n, 0), np.repeat(R[None], n, 0),
                         np.repeat((-R @ np.array([0.0, 1.5, -6.0]))[None], n, 0), np.array([640, 480]))
    x = -2.0 + 1.3 * np.arange(n) / fps
    hip, ground, head = (np.stack([x, np.full(n, h), np.zeros(n)], 1) for h in (0.95, 0.0, 1.75))
    uv, _ = camera.project(np.stack([hip, ground, head], 1))
    uv = uv + np.random.default_rng(seed).normal(0.0, 1.0, uv.shape)
    return camera, uv[:, 0], uv[:, 1], uv[:, 1, 1] - uv[:, 2, 1], hip


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_hip_filter_keeps_more_hypotheses_until_the_direction_is_known(seed):
    """``n_particles_start`` hypotheses while the walking direction is a guess (their directions
    cover the circle), ``n_particles`` from the frame its weighted spread is within
    ``direction_known_deg`` (the 5th: 158, 117, 73, 53, 41 deg), and never more again; the hip
    found within 0.1 m (13-20 mm in mean after the first second, 57 at most), walking along +x."""
    from dataclasses import replace

    from dualgait.track.globalmotion import HipFilter
    from dualgait.track.settings import HipFilterSettings

    camera, hip2d, foot2d, height, truth = _crossing_walk(seed=seed)
    s = HipFilterSettings()
    hip_filter = HipFilter(camera, 30.0, np.random.default_rng(seed), 0.95 / 1.75, 1.0, s)
    sizes, spreads, hips = [], [], []
    for i in range(len(height)):
        spreads.append(hip_filter.direction_spread_deg)
        hips.append(hip_filter.step(i, hip2d[i], foot2d[i], height[i])[0])
        sizes.append(len(hip_filter.x))
    sizes = np.array(sizes)
    assert sizes[0] == s.n_particles_start == 2000 and sizes[-1] == s.n_particles == 500
    first = int(np.argmax(sizes == s.n_particles))
    assert 2 <= first <= 10 and (sizes[first:] == s.n_particles).all() and spreads[first] < 90
    assert np.linalg.norm(np.array(hips)[30:] - truth[30:], axis=1).max() < 0.1
    assert abs(np.degrees(hip_filter.direction) - 90.0) < 10.0
    more = replace(s, n_particles=3000)  # more than the start: that many throughout
    hip_filter = HipFilter(camera, 30.0, np.random.default_rng(seed), 0.95 / 1.75, 1.0, more)
    for i in range(len(height)):
        hip_filter.step(i, hip2d[i], foot2d[i], height[i])
        assert len(hip_filter.x) == 3000


@pytest.mark.parametrize("field, value", [("n_particles", 0), ("n_particles_start", 2.5),
                                          ("n_particles_start", True), ("direction_known_deg", 0.0),
                                          ("direction_known_deg", float("nan"))])
def test_the_hip_filters_settings_are_checked_when_tracking_starts(field, value, tracking_model):
    """A count that is not a positive integer or a direction threshold that is not a positive
    number is refused by name before any work, offline and live."""
    from dualgait.track.settings import HipFilterSettings
    from dualgait.track.tracker import GaitTracker

    HipFilterSettings().validate()
    tracker = GaitTracker(tracking_model[0], hip_filter=HipFilterSettings(**{field: value}))
    with pytest.raises(ValueError, match=f"^{field} must be"):
        tracker.track(np.zeros((3, 64, 48), bool), fps=30.0)
    with pytest.raises(ValueError, match=f"^{field} must be"):
        tracker.start(fps=30.0)


def test_the_hip_filters_weights_are_the_cameras_projection():
    """The hypotheses' weights, worked out column by column, are those of CameraTrack.project's
    pixels and depths (a tilted, turned camera; with and without the stature's box term)."""
    from dualgait.track.circular import normalized
    from dualgait.track.globalmotion import CameraTrack, HipFilter
    from dualgait.track.settings import HipFilterSettings

    rng, s = np.random.default_rng(3), HipFilterSettings()
    a, b = np.radians(25.0), np.radians(-20.0)
    tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    turn = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    R = tilt @ turn @ np.diag([-1.0, -1.0, 1.0])
    K = np.array([[900.0, 0, 300], [0, 880.0, 260], [0, 0, 1]])
    camera = CameraTrack(K[None], R[None], (-R @ np.array([0.5, 3.0, -7.0]))[None], np.array([640, 480]))
    x = np.column_stack([rng.normal(0, 0.5, 300), rng.normal(0, 0.5, 300), rng.normal(0.9, 0.05, 300),
                         np.zeros((300, 3))])
    hip2d, foot2d, h = np.array([310.0, 200.0]), np.array([305.0, 330.0]), 150.0
    for stature in (None, 1.7):
        hip_filter = HipFilter(camera, 30.0, rng, 0.5, 0.9, s, stature)
        hip_filter.x = x
        pts = np.stack([x[:, [0, 2, 1]], x[:, [0, 2, 1]] * [1, 0, 1]], 1).reshape(1, -1, 3)
        uv, depth = camera.project(pts)
        uv = uv.reshape(-1, 2, 2)
        chi2 = (((uv[:, 0] - hip2d) / (np.array(s.hip_scale) * h)) ** 2).sum(1) \
            + (((uv[:, 1] - foot2d) / (np.array(s.foot_scale) * h)) ** 2).sum(1)
        if stature is not None:
            box = K[1, 1] * stature * 0.9 / depth.reshape(-1, 2)[:, 0]
            chi2 = chi2 + ((box - h) / (s.box_scale * h)) ** 2
        weights = hip_filter._weigh(0, hip2d, foot2d, h)
        assert np.allclose(weights, normalized(-0.5 * chi2), rtol=1e-9, atol=1e-300)
        assert (depth > 4).all() and weights.max() > 10 * np.median(weights)  # in front, not flat


def test_systematic_resampling_to_another_count():
    """n indices from the weights: each drawn within one of n times its weight, as many as asked."""
    from dualgait.track.circular import systematic_resample

    rng = np.random.default_rng(0)
    w = rng.random(2000)
    w /= w.sum()
    for n in (2000, 500, 7):
        idx = systematic_resample(w, rng, n)
        assert len(idx) == n and idx.min() >= 0 and idx.max() < len(w)
        assert (np.abs(np.bincount(idx, minlength=len(w)) - n * w) < 1.0 + 1e-9).all()
    assert len(systematic_resample(w, rng)) == len(w)


def test_the_gait_chains_lookup_of_one_angle_is_the_tables():
    """Algorithm 2's chain reads the gait evidence at one angle in plain floats: the same values
    as the vectorized interpolation, on the grid, between its points and across 2 pi."""
    from dualgait.track.circular import TAU
    from dualgait.track.gait import _lookup, _lookup_one

    rng = np.random.default_rng(0)
    table = rng.normal(0, 50, 72)
    angles = np.concatenate([rng.uniform(0, TAU, 200), np.arange(72) * TAU / 72, [TAU - 1e-9]])
    one = np.array([_lookup_one(table.tolist(), float(a)) for a in angles])
    assert np.allclose(one, _lookup(table, angles), rtol=0, atol=1e-9)
    assert one[200:272] == pytest.approx(table) and one[-1] == pytest.approx(table[0], abs=1e-6)


def test_a_live_calibrated_pass_from_any_seed(tracking_model, tracking_sequence):
    """The walking direction on a walk's first frames is the hip filter's guess: taken as the view
    at the calibrated spread it started seeds 1 and 2 far off (view 80 and 34 deg over the first
    half second, ERR-I 26 and 136 mm against 22 from seed 0: alg3, 100 particles); no prior while
    the direction is a guess, then one widened by its spread: all start within 5 deg, 18-20 mm."""
    from dualgait.track.evaluate import evaluate, load_truth
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import from_folder

    model, _ = tracking_model
    obs = from_folder(tracking_sequence / "frames", 30)
    camera = load_camera(tracking_sequence / "truth.npz", len(obs.masks))
    truth = load_truth(tracking_sequence / "truth.npz")
    errors = []
    for seed in range(3):
        live = GaitTracker(model, n_particles=100, random_state=seed).start(fps=30, camera=camera)
        for m in obs.masks:
            live.step(m)
        result = live.finish()
        errors.append(evaluate(result, truth)["err1_mm"])
        start = np.abs(angle_diff(result.view_deg[:15], truth.view_deg[:15], 360.0))
        assert np.median(start) < 15, (seed, start)  # 3.6-4.4 deg (was 80 and 34 for seeds 1, 2)
    assert max(errors) < 22, errors  # 18.2-19.5 mm (was 22.1, 25.7, 135.6)


@pytest.mark.parametrize(
    "params, match",
    [
        ({"n_particles": 2}, "n_particles"),
        ({"n_init": 0}, "n_init"),
        ({"elevation_deg": 90.0}, "elevation_deg"),
        ({"elevation_deg": True}, "elevation_deg"),
        ({"algorithm": "alg9"}, "algorithm"),
        ({"random_state": -1}, "random_state"),
        ({"init_phase": 1.0}, "init_phase"),
        ({"settings": TrackerSettings(sigma=0.0)}, "sigma"),
        ({"settings": TrackerSettings(n_shape=1)}, "n_shape"),
        ({"settings": TrackerSettings(cycle_s=(2.0, 1.0))}, "cycle_s"),
        ({"noise": "loud"}, "noise"),
        ({"noise": DynamicsNoise(view_deg=-1.0)}, "view_deg"),
        ({"noise": DynamicsNoise(reference_fps=float("nan"))}, "reference_fps"),
        ({"view_scan": "on"}, "view_scan"),
        ({"view_scan": ViewScanSettings(sigma_deg=0.0)}, "sigma_deg"),
        ({"view_scan": ViewScanSettings(frame_step=0)}, "frame_step"),
    ],
)
def test_parameters_are_checked_when_tracking_starts(tracking_model, params, match):
    model, _ = tracking_model
    tracker = GaitTracker(model, **params)  # stored as given
    for key, value in params.items():
        assert getattr(tracker, key) is value
    with pytest.raises(ValueError, match=match):
        tracker.track(np.zeros((3, 40, 30), bool))


def test_only_the_online_algorithms_run_online(tracking_model):
    with pytest.raises(ValueError, match="alg1, alg3"):
        GaitTracker(tracking_model[0], algorithm="alg2").start()
    with pytest.raises(ValueError, match="start"):
        GaitTracker(tracking_model[0]).step(np.zeros((4, 4)))


def test_random_state_is_an_int_or_a_generator():
    g = np.random.default_rng(3)
    assert check_random_state(g) is g
    assert check_random_state(3).random() == np.random.default_rng(3).random()
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="random_state"):
            check_random_state(bad)


def _walk(app, view, n, speed=TAU / 30):
    """Appearances the model synthesizes for a walk at a fixed view, the pose advancing."""
    weights = np.full(app.shape_prototypes.shape[0], 1.0 / app.shape_prototypes.shape[0])
    return [app.observe(app.synthesize(TRUE_PHASE + k * speed, view, weights, TRUE_NU)) for k in range(n)]


def test_pose_hypotheses_start_as_images_of_each_other_and_resample_apart(app, truth):
    from dualgait.track.algorithm1 import HYPOTHESES, mirror_view

    ctx = dataclasses.replace(_ctx(app, seed=3), init_phase=None, init_view_deg=None)
    state, _, _ = initial_state(ctx, truth[0], None)
    k = len(HYPOTHESES)
    groups = [np.flatnonzero(state.group == g) for g in range(k)]
    assert [len(g) for g in groups] == [len(state.phase) // k] * k  # 200 particles, 4 groups of 50
    base = groups[0]
    for g, (_, mirrored, shift) in enumerate(HYPOTHESES):
        view = mirror_view(state.view[base]) if mirrored else state.view[base]
        np.testing.assert_allclose(state.view[groups[g]], view)
        np.testing.assert_allclose(np.abs(angle_diff(state.phase[groups[g]], state.phase[base] + shift)), 0,
                                   atol=1e-9)
    table = likelihood_table(ctx, truth[0], app.given_shape_gait(app.shape_coef(truth[1]),
                                                                 app.gait_coef(TRUE_NU)), None)
    update_pose_view(state, ctx, table, refine=False)
    assert [int((state.group == g).sum()) for g in range(k)] == [len(g) for g in groups]  # sizes kept
    assert np.isfinite(state.evidence).all() and len(set(state.evidence.tolist())) == k
    calibrated, _, _ = initial_state(ctx, truth[0], ViewPrior(60.0))  # calibrated: no mirrors, legs swapped
    assert set(calibrated.group.tolist()) == {0, 1} and np.isinf(calibrated.evidence[2:]).all()
    moving, _, _ = initial_state(ctx, truth[0], ViewPrior(60.0, 25.0))  # image motion: all four stay
    assert set(moving.group.tolist()) == set(range(k)) and np.isfinite(moving.evidence).all()


def test_a_view_prior_is_a_normal_of_its_own_spread_on_the_table(app, truth):
    """The calibrated prior's spread is the setting's; the image motion's its own; the view
    scan's is around the view or its mirror (180 - view), whichever is nearer."""
    ctx = _ctx(app, seed=3)
    m = app.given_shape_gait(app.shape_coef(truth[1]), app.gait_coef(TRUE_NU))
    plain = likelihood_table(ctx, truth[0], m, None)
    dv = angle_diff(app.view_grid, 60.0, 360.0)
    for prior, sigma in ((ViewPrior(60.0), ctx.settings.view_prior_deg), (ViewPrior(60.0, 25.0), 25.0)):
        np.testing.assert_allclose(likelihood_table(ctx, truth[0], m, prior),
                                   plain - 0.5 * (dv / sigma)[:, None] ** 2)
    nearer = np.minimum(np.abs(dv), np.abs(angle_diff(app.view_grid, 120.0, 360.0)))
    both = likelihood_table(ctx, truth[0], m, ViewPrior(60.0, 25.0, mirrored=True))
    np.testing.assert_allclose(both, plain - 0.5 * (nearer / 25.0)[:, None] ** 2)
    mirror = int(np.argmin(np.abs(angle_diff(app.view_grid, 120.0, 360.0))))
    np.testing.assert_allclose(both[mirror], plain[mirror])  # the mirror costs nothing


@pytest.mark.parametrize("view", [60.0, 120.0])
def test_the_evidence_picks_the_true_hypothesis(sharp, view):
    """Walks synthesized at 60 and at its mirror 120 deg, uncalibrated: the group of the true pose
    and view wins, the others are left once the evidence separates them, and their posterior is
    tiny."""
    ctx = dataclasses.replace(_ctx(sharp, seed=4, hypothesis_min_s=0.3, hypothesis_decide_nats=12.0),
                              init_phase=None, init_view_deg=None)
    fpass = FilterPass(ctx, RandomWalkGait(DynamicsNoise(), ctx.settings))
    walk = _walk(sharp, view, 30)
    estimates = [fpass.step(obs) for obs in walk]
    trace = fpass.finish()
    assert abs(angle_diff(estimates[-1].view_deg, view, 360.0)) < 15
    truth_phase = TRUE_PHASE + 29 * TAU / 30
    assert abs(angle_diff(estimates[-1].phase, truth_phase)) < 0.5  # not the legs swapped
    assert trace.decided is not None and trace.decided >= 8  # the 9th frame: 0.3 s
    assert fpass.state.group is None and trace.hypotheses[-1].max() == 1.0
    assert ((trace.hypotheses[:trace.decided] > 0).sum(axis=1) > 1).all()  # others open until decided


def test_the_result_reads_the_hypothesis_the_whole_walk_chose(sharp):
    """Kept to the end (the default), every hypothesis has its own estimate each frame; the trace
    reads each frame off the one with the most evidence at the end, the true one."""
    ctx = dataclasses.replace(_ctx(sharp, seed=4), init_phase=None, init_view_deg=None)
    assert ctx.settings.hypothesis_decide_nats == np.inf and ctx.settings.reread_hypothesis
    fpass = FilterPass(ctx, RandomWalkGait(DynamicsNoise(), ctx.settings))
    estimates = [fpass.step(obs) for obs in _walk(sharp, 60.0, 30)]
    trace = fpass.finish()
    final = int(np.argmax(trace.hypotheses[-1]))
    assert trace.decided is None and np.isfinite(np.stack([e.by_hypothesis for e in estimates])).all()
    np.testing.assert_array_equal(trace.phase, [e.by_hypothesis[final, 0] for e in estimates])
    np.testing.assert_array_equal(trace.view, [e.by_hypothesis[final, 2] for e in estimates])
    assert abs(angle_diff(trace.view[-1], 60.0, 360.0)) < 15
    assert abs(angle_diff(trace.phase[-1], TRUE_PHASE + 29 * TAU / 30)) < 0.5


def test_within_a_window_on_the_circle():
    """``within`` is |angle_diff| <= window, by cosines, also across 0 and for windows up to pi."""
    rng = np.random.default_rng(1)
    a = rng.uniform(-10, 10, 200)
    for window in (0.1, np.pi / 4, 2.0, np.pi, 4.0):
        expected = np.abs(angle_diff(a[:, None], a[None, ::3])) <= min(window, np.pi)
        near_edge = np.abs(np.abs(angle_diff(a[:, None], a[None, ::3])) - window) < 1e-9
        np.testing.assert_array_equal(within(a, 3, window)[~near_edge], expected[~near_edge])


def test_a_pass_s_log_evidence_prefers_the_walk_it_explains(sharp):
    """One group (a rough guess given, so no hypotheses kept apart): the pass's log evidence
    accumulates all the same, for ``GaitTracker(n_init=...)`` to compare runs by. Started at the
    true pose it is far above a pass started with the legs swapped, which stays swapped."""
    walk, evidence = _walk(sharp, 60.0, 30), {}
    for name, phase in (("true", TRUE_PHASE), ("swapped", TRUE_PHASE + np.pi)):
        ctx = dataclasses.replace(_ctx(sharp, seed=4), init_phase=phase)
        fpass = FilterPass(ctx, RandomWalkGait(DynamicsNoise(), ctx.settings))
        for obs in walk:
            fpass.step(obs)
        trace = fpass.finish()
        assert fpass.state.group is None and trace.hypotheses is None
        evidence[name] = trace.log_evidence
        off = abs(angle_diff(trace.phase[-1], TRUE_PHASE + 29 * TAU / 30))
        assert off < 0.5 if name == "true" else off > np.pi - 0.5
    assert np.isfinite(evidence["true"]) and evidence["true"] > evidence["swapped"] + 100  # -158 vs -2594
