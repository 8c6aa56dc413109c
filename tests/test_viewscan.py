"""The walk's view scanned over all of its silhouettes (track/viewscan.py)."""

from __future__ import annotations

import numpy as np
import pytest
import threadpoolctl
from dualgait.model.dual import load_model
from dualgait.render.errors import DualgaitInputError
from dualgait.render.silhouette import opengait_silhouette
from dualgait.track.appearance import AppearanceModel
from dualgait.track.circular import TAU, angle_diff, circular_mean
from dualgait.track.dynamics import CALIBRATED, VIEW_SCAN
from dualgait.track.frames import prepare_frames, scan_walk, sideways
from dualgait.track.globalmotion import extent_crops
from dualgait.track.observe import Observation, from_folder, load_observation
from dualgait.track.tracker import GaitTracker
from dualgait.track.viewscan import ScanPath, ViewScanSettings, scan_path, view_path


@pytest.fixture(scope="module")
def app(tracking_model):
    return AppearanceModel(tracking_model[0])


def _crops(obs: Observation) -> Observation:
    """The walk as OpenGait's pretreatment crops it: pre-cropped, height-normalized 64 x 64."""
    masks = np.stack([opengait_silhouette(m) > 127 for m in obs.masks])
    return Observation(masks, obs.fps, {}, "crops", precropped=True)


def _mirror_error(estimate, truth) -> np.ndarray:
    """View error modulo the silhouette mirror (180 deg - view), deg."""
    return np.minimum(np.abs(angle_diff(estimate, truth, 360.0)),
                      np.abs(angle_diff(estimate, 180.0 - np.asarray(truth), 360.0)))


def test_the_tables_of_many_frames_are_each_frames_table(app):
    weights = np.full(app.shape_prototypes.shape[0], 1.0 / app.shape_prototypes.shape[0])
    nu = app.model.gait_angle_of(1)
    obs = [app.observe(app.synthesize(k * TAU / 7, 40.0 * k, weights, nu)) for k in range(5)]
    m = app.given_shape_gait(app.shape_coef(weights), app.gait_coef(app.model.gait_angle_of(2)))
    tables = app.pose_view_tables(obs, m)
    assert tables.shape == (5, len(app.view_grid), len(app.phase_grid))
    for o, table in zip(obs, tables):
        np.testing.assert_allclose(table, app.pose_view_table(o, m), rtol=1e-9, atol=1e-9)


def test_the_training_gaits_maps_are_made_once_per_model_and_grid(tracking_model):
    """Every walk's first frame searches the training gaits: their maps and their tables' norms
    are made once for the model (shared, read-only, on one BLAS thread whoever asks first), and a
    table from the kept norms is the table a tracker makes from the map."""
    app = AppearanceModel(load_model(tracking_model[1]))  # nothing kept for it yet
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):  # asked first outside a tracker
        kept = app.training_gait_maps()
    assert AppearanceModel(app.model, app.sigma).training_gait_maps() is kept
    assert kept.maps.shape[0] == kept.norms.shape[0] == kept.angles.shape[0] == app.model.n_gaits
    assert not (kept.maps.flags.writeable or kept.norms.flags.writeable)
    other = AppearanceModel(app.model, app.sigma, n_view=36)
    assert other.training_gait_maps().norms.shape[1] == 36  # another grid: its own norms
    weights = np.full(app.shape_prototypes.shape[0], 1.0 / app.shape_prototypes.shape[0])
    obs = app.observe(app.synthesize(1.0, 40.0, weights, app.model.gait_angle_of(1)))
    g = 3
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):  # as kept (track.blas)
        made_here = app.pose_view_table(obs, kept.maps[g])
    np.testing.assert_array_equal(app.pose_view_table(obs, kept.maps[g], kept.norms[g]), made_here)
    np.testing.assert_allclose(kept.maps[g], app.given_shape_gaits(
        app.mean_shape_coef(), app.gait_coef(kept.angles[g:g + 1]))[0], rtol=1e-6, atol=1e-6)


def test_the_path_follows_a_turning_view_through_an_outlier_frame():
    """A view turning at 30 deg/s, its frames' likelihood peaked (4 deg) around it; one frame
    favours the opposite view by 20 nats. The path stays on the turn, within a grid cell: a
    180 deg step in 1/15 s costs far more than that frame's evidence."""
    grid = np.arange(72) * 5.0
    times = np.arange(40) / 15.0
    true = 60.0 + 30.0 * times
    emissions = -0.5 * (angle_diff(grid[None], true[:, None], 360.0) / 4.0) ** 2
    emissions[20] = np.maximum(emissions[20], 20.0 - 0.5 * (angle_diff(grid, 240.0, 360.0) / 4.0) ** 2)
    paths, scores = view_path(np.stack([emissions, emissions[:, ::-1]]), times, grid, rate_deg_s=45.0)
    assert paths.shape == (2, 40) and np.isfinite(scores).all()
    assert np.abs(angle_diff(grid[paths[0]], true, 360.0)).max() <= 5.0
    # the second, the views reversed (views 355 - v), found at once: its own path
    assert np.abs(angle_diff(grid[paths[1]], 355.0 - true, 360.0)).max() <= 5.0
    np.testing.assert_allclose(scores[0], scores[1])


def test_the_scan_follows_an_orbiting_camera(app, tracking_sequence):
    """The tracking sequence's camera orbits at 20 deg/s (60 to 135 deg), its frames cropped as
    OpenGait's: the scanned path is the prior, spread ``sigma_deg``, and follows the orbit within
    the mirror. The full frames get none."""
    from dualgait.track.evaluate import load_truth

    full = from_folder(tracking_sequence / "frames", 30)
    assert prepare_frames(app, full, None, np.random.default_rng(0),
                          scan=ViewScanSettings()).view_prior is None
    obs = _crops(full)
    frames = prepare_frames(app, obs, None, np.random.default_rng(0), scan=ViewScanSettings())
    assert frames.view_prior_kind == VIEW_SCAN
    ok = np.isfinite(frames.view_prior)
    assert ok[frames.valid].all()
    np.testing.assert_array_equal(frames.view_prior_sigma[ok], ViewScanSettings().sigma_deg)
    prior = frames.view_prior_at(int(np.flatnonzero(ok)[0]))
    assert prior.mirrored and prior.sigma_deg == ViewScanSettings().sigma_deg
    error = _mirror_error(frames.view_prior[ok], load_truth(tracking_sequence / "truth.npz").view_deg[ok])
    assert np.median(error) < 10.0 and error.max() < 25.0  # measured: 6.0 and 16.7


def test_too_few_frames_are_no_scan(app, tracking_sequence):
    frames = prepare_frames(app, from_folder(tracking_sequence / "frames", 30), None,
                            np.random.default_rng(0))
    observed, times = frames.appearances[:4], np.arange(4) / 30.0
    assert scan_path(app, [observed], times, ViewScanSettings(min_frames=5)) is None
    path, crop = scan_path(app, [observed, observed[::-1]], times, ViewScanSettings(min_frames=4))
    assert isinstance(path, ScanPath) and crop in (0, 1) and path.view_deg.shape == (4,)
    with pytest.raises(ValueError, match="every crop"):
        scan_path(app, [observed, observed[:3]], times, ViewScanSettings(min_frames=4))


def test_the_path_covers_the_usable_frames_only():
    path = ScanPath(np.array([350.0, 370.0, 380.0]))
    at = path.at(np.array([2, 4, 6]), first=1, last=7, n_frames=10)
    np.testing.assert_array_equal(np.isnan(at), [True, False, False, False, False, False, False, False,
                                                 True, True])
    np.testing.assert_allclose(at[1:8], [350.0, 350.0, 0.0, 10.0, 15.0, 20.0, 20.0])  # wrapped


def test_the_crop_offset_the_scan_chooses_recentres_the_walk(app, tracking_sequence):
    """The sequence's silhouettes cropped a tenth of a stature off centre: of the offsets tried,
    the scan takes the one that undoes it, and finds the path of the crops as they were."""
    obs = from_folder(tracking_sequence / "frames", 30)
    geo = app.geometry()
    centres, heights = extent_crops(obs.masks, obs.valid, geo.hip_ratio, geo.height_ratio)

    usable = np.flatnonzero(np.isfinite(heights))

    def scanned(at: np.ndarray, shifts: tuple[float, ...]) -> tuple[np.ndarray, float]:
        return scan_walk(app, obs.masks, at, heights, usable, 30.0, ViewScanSettings(shifts=shifts))

    plain, _ = scanned(centres, (0.0,))
    view, shift = scanned(sideways(centres, heights, 0.1), (-0.1, 0.0, 0.1))
    assert shift == -0.1
    ok = np.isfinite(plain)
    np.testing.assert_array_equal(np.isfinite(view), ok)
    assert ok.sum() > 100 and np.abs(angle_diff(view[ok], plain[ok], 360.0)).max() <= 5.0


def test_the_result_says_where_its_view_prior_came_from(tracking_model, tracking_sequence):
    from dualgait.track.globalmotion import load_camera

    model, _ = tracking_model
    obs = from_folder(tracking_sequence / "frames", 30)
    crops = _crops(obs)
    crops = Observation(crops.masks[:24], 30.0, {}, "crops", precropped=True)
    scanned = GaitTracker(model, n_particles=40, random_state=0).track(crops)
    assert scanned.meta["view_prior"] == {"kind": VIEW_SCAN, "frames": 24}
    assert GaitTracker(model, n_particles=40, view_scan=None, random_state=0).track(
        crops).meta["view_prior"] is None
    assert GaitTracker(model, n_particles=40, random_state=0).track(  # full frames: none
        obs.masks[:24], fps=30).meta["view_prior"] is None
    camera = load_camera(tracking_sequence / "truth.npz", len(obs.masks))
    calibrated = GaitTracker(model, n_particles=40, random_state=0).track(obs, camera=camera)
    assert calibrated.meta["view_prior"]["kind"] == CALIBRATED


def test_the_result_keeps_the_view_prior_it_was_given(tracking_model, tracking_sequence, tmp_path):
    """Centre and spread per frame, as the frames gave them to the filter (a scan's own spread, a
    calibration's ``view_prior_deg``), through the result folder and back, and drawn behind the
    view in the latents plot; none without a prior."""
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.plots import _plot_view_prior
    from dualgait.track.result import load_result
    from dualgait.track.settings import TrackerSettings

    model, _ = tracking_model
    obs = from_folder(tracking_sequence / "frames", 30)
    crops = _crops(obs)
    crops = Observation(crops.masks[:24], 30.0, {}, "crops", precropped=True)
    app = AppearanceModel(model)
    given = prepare_frames(app, crops, None, np.random.default_rng(0), scan=ViewScanSettings())
    scanned = GaitTracker(model, n_particles=40, random_state=0).track(crops)
    np.testing.assert_allclose(scanned.view_prior["view_prior_deg"], given.view_prior)
    np.testing.assert_array_equal(scanned.view_prior["view_prior_std"], ViewScanSettings().sigma_deg)
    back = load_result(scanned.save(tmp_path / "scanned"))
    for key in ("view_prior_deg", "view_prior_std"):
        np.testing.assert_array_equal(back.view_prior[key], scanned.view_prior[key])
    arrays = dict(np.load(tmp_path / "scanned" / "result.npz"))
    del arrays["view_prior_std"]  # a damaged file: the centres without their spreads
    np.savez(tmp_path / "scanned" / "result.npz", **arrays)
    with pytest.raises(DualgaitInputError, match="corrupted result: view_prior_deg without view_prior_std$"):
        load_result(tmp_path / "scanned")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    _plot_view_prior(ax, np.arange(24), back)
    assert len(ax.collections) == 2  # the scan allows the view and its mirror
    assert ax.get_legend_handles_labels()[1] == [f"prior: {VIEW_SCAN}"]
    plt.close(fig)

    camera = load_camera(tracking_sequence / "truth.npz", len(obs.masks))
    calibrated = GaitTracker(model, n_particles=40, random_state=0).track(obs, camera=camera)
    # offline, the hip track's geometric view on every frame, at the calibrated spread
    error = np.abs(angle_diff(calibrated.view_prior["view_prior_deg"],
                              np.load(tracking_sequence / "truth.npz")["view_deg"], 360.0))
    assert np.median(error) < 5 and error.max() < 15, (np.median(error), error.max())  # 1.6, 8.8
    np.testing.assert_array_equal(calibrated.view_prior["view_prior_std"], TrackerSettings().view_prior_deg)
    plain = GaitTracker(model, n_particles=40, random_state=0).track(obs.masks[:24], fps=30)
    assert plain.view_prior is None
    assert load_result(plain.save(tmp_path / "plain", plots=False)).view_prior is None


def test_the_scan_settles_casiab_walks_the_filter_alone_gets_wrong(shared_data, tracking_model):
    """Real silhouettes of two CASIA-B subjects at six oblique views (nm-01), tracked with the
    small test model (alg1, 100 particles): the view modulo the mirror is nearer the truth with
    the scan and no walk is far off (measured: mean 14.4 deg, worst 27, against 23.1 and 86)."""
    model, _ = tracking_model
    root = shared_data / "real" / "casiab"
    errors = {True: [], False: []}
    for subject in ("011", "012"):
        for view in ("036", "054", "072", "108", "126", "144"):
            obs = load_observation(root / subject / "nm-01" / view)
            for scan in (True, False):
                result = GaitTracker(model, algorithm="alg1", n_particles=100, random_state=0,
                                     view_scan=ViewScanSettings() if scan else None).track(obs)
                estimate = circular_mean(result.view_deg[result.valid], period=360.0)
                errors[scan].append(float(_mirror_error(estimate, float(view))))
    assert np.mean(errors[True]) < 18.0 and max(errors[True]) < 35.0
    assert np.mean(errors[True]) < np.mean(errors[False]) - 5.0


@pytest.mark.parametrize("settings, match", [
    (ViewScanSettings(rate_deg_s=0.0), "rate_deg_s"),
    (ViewScanSettings(sigma_deg=float("nan")), "sigma_deg"),
    (ViewScanSettings(frame_step=0), "frame_step"),
    (ViewScanSettings(min_frames=True), "min_frames"),
    (ViewScanSettings(chunk_frames=2.5), "chunk_frames"),
    (ViewScanSettings(max_frames=0), "max_frames"),
    (ViewScanSettings(shifts=()), "shifts"),
    (ViewScanSettings(shifts=(0.0, 0.7)), "shifts"),
])
def test_settings_are_checked(app, settings, match):
    with pytest.raises(ValueError, match=match):
        scan_path(app, [], np.zeros(0), settings)
