"""The tracker: Eq. 13's fast evaluation, SJD-MCMC's pieces, tracking accuracy, bad input, the CLI."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.cli import main
from dualgait.render.characters import default_characters
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.sequence import SequenceCamera, render_sequence
from dualgait.track.appearance import AppearanceModel, observation_loglik
from dualgait.track.circular import TAU, periodic_lookup
from dualgait.track.evaluate import evaluate, load_truth, map_skeleton, procrustes
from dualgait.track.globalmotion import CameraTrack, load_camera
from dualgait.track.observe import from_arrays, from_folder, from_video
from dualgait.track.result import load_result, save_result
from dualgait.track.sjd import (
    GaitModes,
    SJDSettings,
    diffusion_log_acceptance,
    jump_log_acceptance,
    segmental_probability,
    sjd_mcmc,
    wrapped_normal_logpdf,
)
from dualgait.track.tracker import GaitTracker


@pytest.fixture(scope="module")
def observed(tracking_sequence):
    obs = from_folder(tracking_sequence / "frames", 30)
    return obs, load_camera(tracking_sequence / "truth.npz", len(obs.masks)), \
        load_truth(tracking_sequence / "truth.npz")


def test_fast_likelihood_equals_direct_synthesis(tracking_model):
    """Tables and contractions give Eq. 13 of the fully synthesized appearance (float32 rounding)."""
    model, _ = tracking_model
    app = AppearanceModel(model, sigma=0.75)
    rng = np.random.default_rng(0)
    y = app.synthesize(1.0, 45.0, np.array([0.5, 0.3, 0.2]), 2.0) + rng.normal(0, 1, app.basis.shape[0])
    obs = app.observe(y)
    w, nu = np.array([0.2, 0.5, 0.3]), 1.3
    iv, ip = 7, 11  # grid cell: view 35 deg, phase 11 * 5 deg
    view, phase = app.view_grid[iv], app.phase_grid[ip]

    def direct(phase, view, w, nu):
        syn = app.synthesize(phase, view, w, nu)
        return -np.mean((y - syn) ** 2) / (2 * 0.75 ** 2)

    table = app.pose_view_table(obs, app.given_shape_gait(app.shape_coef(w), app.gait_coef(nu)))
    assert table[iv, ip] == pytest.approx(direct(phase, view, w, nu), rel=1e-3)
    qg = app.given_view_shape_pose(app.view_coef(view), app.shape_coef(w), app.pose_features(phase))
    gait = app.gait_loglik_table(obs, qg)
    assert gait[100] == pytest.approx(direct(phase, view, w, app.gait_grid[100]), rel=1e-3)
    m = app.given_shape_gaits(app.shape_coef(w), app.gait_coef(np.array([0.0, nu])))[1]  # as initialization
    assert app.pose_view_table(obs, m)[iv, ip] == pytest.approx(table[iv, ip], rel=1e-5)  # float32 maps
    # the gait likelihood from the maps at the pose grid's phases: exact at a grid phase, and
    # between two, the two maps interpolated (within a small share of the table's spread)
    v_coef, s_coef = app.view_coef(view), app.shape_coef(w)
    at_grid = app.gait_loglik_table(obs, app.given_view_shape_phase(v_coef, s_coef, phase))
    assert at_grid == pytest.approx(gait, rel=1e-5)
    between = phase + 0.5 * TAU / len(app.phase_grid)
    exact = app.gait_loglik_table(obs, app.given_view_shape_pose(v_coef, s_coef, app.pose_features(between)))
    grid = app.gait_loglik_table(obs, app.given_view_shape_phase(v_coef, s_coef, between))
    assert np.abs((grid - grid.max()) - (exact - exact.max())).max() < 0.05 * np.ptp(exact)
    # the gait map at a gait angle from its spline piece's maps is the core read at that point
    from_pieces = app.given_gait_angle(nu)
    np.testing.assert_allclose(from_pieces, app.given_gait(app.gait_coef(nu)), rtol=0,
                               atol=1e-5 * np.abs(from_pieces).max())
    qs = app.fix_view_pose(app.given_gait(app.gait_coef(nu)), app.view_coef(view), app.pose_features(phase))
    shape = app.shape_loglik(obs, qs, w[None])
    assert shape[0] == pytest.approx(direct(phase, view, w, nu), rel=1e-3)
    c = rng.normal(0, 5, obs.y_basis.shape)  # Eq. 13 of any coefficients: the basis expansion's MSE
    assert observation_loglik(obs, c, 0.75) == pytest.approx(
        -np.mean((y - app.basis @ c) ** 2) / (2 * 0.75 ** 2), rel=1e-9)
    # interpolation between cells is exact at the cells and bounded between them
    mid = periodic_lookup(table, np.array(iv + 0.5), np.array(float(ip)))
    assert min(table[iv, ip], table[iv + 1, ip]) <= mid <= max(table[iv, ip], table[iv + 1, ip])


def test_gait_piece_maps_are_bounded(tracking_model, monkeypatch):
    """The pieces' maps kept come to at most GAIT_PIECES_MAX_BYTES (the least recently used go
    first); a model whose one piece would overflow it reads the core, with the same map."""
    import dualgait.track.appearance as appearance

    model, _ = tracking_model
    app = AppearanceModel(model)
    _, rs, _, L, rd = app.ranks
    one = 4 * rs * app.ranks[0] * L * rd * 4  # bytes of one piece's maps
    monkeypatch.setattr(AppearanceModel, "GAIT_PIECES_MAX_BYTES", 2 * one)
    appearance._GAIT_PIECES.pop(model, None)
    nus = (model.visual_manifold.knots[:-1] + model.visual_manifold.knots[1:]) / 2  # one per piece
    maps = [app.given_gait_angle(nu).copy() for nu in nus]
    assert len(appearance._GAIT_PIECES[model]) == 2
    monkeypatch.setattr(AppearanceModel, "GAIT_PIECES_MAX_BYTES", one - 1)
    exact = AppearanceModel(model)
    for nu, m in zip(nus, maps):
        np.testing.assert_allclose(exact.given_gait_angle(nu), m, rtol=0, atol=1e-5 * np.abs(m).max())


def test_sjd_pieces():
    assert segmental_probability(0.0, 0.3) == pytest.approx(1.0)
    assert segmental_probability(np.pi, 0.3, beta=0.8) == pytest.approx(0.8)
    assert segmental_probability(np.pi / 2, 0.3) == pytest.approx(np.exp(-(np.pi / 2) ** 2 / 0.18))
    modes = GaitModes.uniform(4)
    # Eq. 18 with equal posteriors: the ratio of the proposal densities at the old and new sample
    expected = float(wrapped_normal_logpdf(0.1, 0.0, modes.delta[0])
                     - wrapped_normal_logpdf(3.0, modes.mu[2], modes.delta[2]))
    assert jump_log_acceptance(-1.0, -1.0, 0.1, 0, 3.0, 2, modes) == pytest.approx(expected)
    assert diffusion_log_acceptance(-1.0, -3.0) == 2.0
    modes.update(1, modes.mu[1] + 0.4, t=1, c=0.05, delta_min=0.02)
    assert modes.mu[1] == pytest.approx(np.pi / 2 + 0.2)
    before = modes.delta[1]
    modes.update(1, modes.mu[1], t=40, c=0.05, delta_min=0.02)
    assert 0.02 <= modes.delta[1] < before


def test_sjd_mcmc_jumps_to_the_better_mode():
    """Started in the lesser of two modes at a contact pose, jumps find the greater one."""
    def logpost(nu):
        return float(np.logaddexp(-0.5 * ((nu - 1.0) / 0.1) ** 2, 3.0 - 0.5 * ((nu - 4.0) / 0.1) ** 2))

    res = sjd_mcmc(1.0, 0, GaitModes.uniform(4), logpost, p_seg=1.0, delta_d=0.2,
                   settings=SJDSettings(burn_in=60, thinning=2, n_samples=40), rng=np.random.default_rng(0))
    assert abs(res.nu_hat - 4.0) < 0.15 and len(res.samples) == 40
    stay = sjd_mcmc(1.0, 0, GaitModes.uniform(4), logpost, p_seg=0.0, delta_d=0.05,
                    settings=SJDSettings(), rng=np.random.default_rng(0))
    assert abs(stay.nu_hat - 1.0) < 0.15  # diffusion alone, far from a contact, stays local


def test_tracker_recovers_a_new_walk(tracking_model, observed):
    """A gait and a body never seen in training, camera orbiting: pose, view and kinematics recovered."""
    model, _ = tracking_model
    obs, camera, truth = observed
    for cam in (camera, None):
        result = GaitTracker(model, algorithm="alg3", random_state=0).track(obs, camera=cam)
        r = evaluate(result, truth, model)
        assert r["view_error_deg"] < 15 and r["phase_error_deg"] < 20
        assert r["err1_mm"] <= 1.5 * r["leb_mm"]  # measured 18.3 vs LEB 16.7 (calibrated)
        assert r["err1_mm"] < r["oracle_mean_gait_mm"]  # 29.7: the gait estimate carries information
    assert r["frames"] == len(obs.masks) and np.isfinite(result.joints).all()
    assert "err2_mm" not in r  # no calibration, no global error


def _first(camera: CameraTrack, n: int) -> CameraTrack:
    return CameraTrack(camera.K[:n], camera.R[:n], camera.t[:n], camera.image_size)


@pytest.mark.parametrize("algorithm", ["alg1", "alg2", "alg3", "alg4"])
def test_every_algorithm_runs_and_repeats_for_a_seed(algorithm, tracking_model, observed):
    model, _ = tracking_model
    obs, camera, _ = observed
    short, camera = from_arrays(obs.masks[:40], 30), _first(camera, 40)
    a, b = (GaitTracker(model, algorithm=algorithm, n_particles=60, random_state=5)
            .track(short, camera=camera) for _ in range(2))
    for name in ("phase", "view_deg", "shape_weights", "gait_angle", "hip3d", "joints"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert np.isfinite(getattr(a, name)).all(), name
    if algorithm == "alg2":  # offline, with the gait fixed
        assert np.ptp(a.gait_angle) == 0 and (a.gait_std == 0).all()
    if algorithm in ("alg3", "alg4"):
        assert a.meta["modes"] is not None and 1 <= len(a.meta["modes"]["mu"]) <= 4
    else:
        assert a.meta["modes"] is None


def test_alg4_uses_the_modes_alg3_learned(tracking_model, observed):
    model, _ = tracking_model
    obs, camera, _ = observed
    short, camera = from_arrays(obs.masks[:40], 30), _first(camera, 40)
    t3, t4 = (GaitTracker(model, algorithm=alg, n_particles=60, random_state=5) for alg in ("alg3", "alg4"))
    t3.track(short, camera=camera)
    t4.track(short, camera=camera)
    np.testing.assert_array_equal(t3.modes_.mu, t4.modes_.mu)  # alg4's first pass is alg3's
    used = t3.modes_.visits > 0
    assert used.any() and t3.modes_.visits.sum() == 40  # one mode per frame took the estimate
    assert (t3.modes_.delta[used] < GaitModes.uniform(4).delta[used]).all()  # and narrowed
    assert (t3.modes_.delta[~used] == GaitModes.uniform(4).delta[~used]).all()


@pytest.mark.parametrize("algorithm, particles, calibrated",
                         [("alg3", 60, False), ("alg3", 60, True), ("alg3", 200, False),
                          ("alg4", 100, False)])
def test_restarts_keep_the_run_with_the_most_evidence(algorithm, particles, calibrated, tracking_model,
                                                      observed):
    """``n_init=3``: three runs from generators drawn from the seed, each what one run from its
    generator gives (with a camera, its hip filter's crops too; alg4, its own alg3 pass), and the
    result is the one whose last pass's log evidence is the highest; with pose hypotheses (200
    particles: 4 groups) too."""
    from dualgait.track.tracker import restart_generators

    model, _ = tracking_model
    short, camera = from_arrays(observed[0].masks[:40], 30), _first(observed[1], 40) if calibrated else None
    kw = dict(algorithm=algorithm, n_particles=particles)
    result = GaitTracker(model, n_init=3, random_state=5, **kw).track(short, camera=camera)
    runs = [GaitTracker(model, random_state=g, **kw).track(short, camera=camera)
            for g in restart_generators(np.random.default_rng(5), 3)]
    evidence = [r.meta["log_evidence"] for r in runs]
    assert result.meta["restarts"] == {"log_evidence": evidence, "kept": int(np.argmax(evidence))}
    assert len(set(evidence)) == 3 and runs[0].meta["restarts"] is None
    kept = runs[int(np.argmax(evidence))]
    for name in ("phase", "view_deg", "shape_weights", "gait_angle", "joints", "hip3d"):
        np.testing.assert_array_equal(getattr(result, name), getattr(kept, name), err_msg=name)
    assert result.meta["log_evidence"] == max(evidence) and result.calibrated == calibrated
    assert (result.meta["hypotheses"] is not None) == (particles >= 100)
    if algorithm == "alg4":
        np.testing.assert_array_equal(result.meta["modes"]["mu"], kept.meta["modes"]["mu"])


def test_no_usable_frame_is_an_input_error(tracking_model):
    model, _ = tracking_model
    blank = from_arrays(np.zeros((6, 120, 80), bool), 30, source="blank.mp4")
    with pytest.raises(DualgaitInputError, match="blank.mp4.*no usable silhouette"):
        GaitTracker(model, algorithm="alg3", random_state=np.random.default_rng(0)).track(blank)


def test_corrupted_video_is_tracked_with_frames_flagged(tracking_model, tmp_path):
    """Empty frames, noise blobs and a truncated file: the tracker finishes, the frames flagged."""
    model, _ = tracking_model
    render_sequence(default_motions()[12], default_characters()[4], tmp_path / "seq",
                    SequenceCamera(view_deg=70), fps=30, progress=False)  # a static camera
    masks = from_folder(tmp_path / "seq" / "frames").masks[:60]
    h, w = masks.shape[1:]
    rng = np.random.default_rng(0)
    background = cv2.GaussianBlur(rng.integers(40, 200, (h, w, 3), dtype=np.uint8), (21, 21), 0)
    path = tmp_path / "walk.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (w, h))
    for i, m in enumerate(masks):
        frame = background.copy()
        if i not in (10, 11):  # 10, 11: nobody in the scene
            frame[m] = (30, 140, 230)
        if i in (20, 21):  # a noise blob across the walker
            rows = np.flatnonzero(m.any(axis=1))
            y = int(rows.mean())
            frame[y - 30:y + 30, w // 10: 9 * w // 10] = rng.integers(200, 256, (60, 8 * w // 10, 3))
        writer.write(frame)
    writer.release()
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * 0.8)])  # cut the file: its last frames cannot be decoded
    obs = from_video(path)
    assert {10, 11, 20, 21} <= set(obs.flags) and max(obs.flags) == len(obs.masks) - 1
    result = GaitTracker(model, algorithm="alg3", n_particles=100, random_state=0).track(obs)
    assert result.n_frames == len(obs.masks)
    assert not result.valid[[10, 11, 20, 21, -1]].any() and result.valid.sum() >= 40
    for name in ("phase", "view_deg", "gait_angle", "joints", "shape_weights"):
        assert np.isfinite(getattr(result, name)).all(), name
    # bridged frames keep walking forward: the phase advances through the gap
    assert 0 < (result.phase[12] - result.phase[9]) % TAU < np.pi


def test_frames_before_the_first_usable_one_walk_backwards(tracking_model, observed):
    model, _ = tracking_model
    obs, _, _ = observed
    masks = obs.masks[:40].copy()
    masks[:5] = False  # nobody in the first five frames
    tracker = GaitTracker(model, algorithm="alg1", n_particles=60, random_state=0)
    result = tracker.track(from_arrays(masks, 30))
    assert not result.valid[:5].any() and result.valid[5:].all()
    step = (np.diff(result.phase[:6]) + np.pi) % TAU - np.pi  # the same positive step each frame
    assert (step > 0).all() and np.ptp(step) < 1e-9
    assert (result.view_deg[:5] == result.view_deg[5]).all()


def test_track_and_evaluate_commands(tracking_model, tracking_sequence, tmp_path, capsys):
    _, model_path = tracking_model
    out = tmp_path / "result"
    assert main(["track", str(model_path), str(tracking_sequence / "frames"), "--out", str(out),
                 "--camera", str(tracking_sequence / "truth.npz"), "--particles", "150", "--restarts", "2",
                 "--elevation", "40", "--quiet"]) == 0
    said = capsys.readouterr()
    assert "frames/s" in said.out
    assert "trained at 0 deg elevation and the camera looks down 40 deg" in said.err  # the 0 deg model
    for name in ("result.npz", "estimated.bvh", "latents.csv", "plots/latents.png", "plots/sjd.png",
                 "silhouettes/00000.png"):
        assert (out / name).is_file(), name
    result = load_result(out)
    assert result.meta["elevation_deg"] == 40.0  # given to the tracker (with a camera, no prior uses it)
    bvh = read_bvh(out / "estimated.bvh")
    assert bvh.n_frames == result.n_frames and bvh.fps == pytest.approx(30.0)
    assert result.calibrated and np.isfinite(result.hip3d).all()
    restarts = result.meta["restarts"]
    assert len(restarts["log_evidence"]) == 2 and max(restarts["log_evidence"]) == result.meta["log_evidence"]
    assert main(["evaluate", str(out), "--truth", str(tracking_sequence / "truth.npz"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("err1_mm", "err2_mm", "mpjpe_mm", "pa_mpjpe_mm", "view_error_deg", "gait_error_deg",
                "leb_mm", "oracle_mean_gait_mm"):
        assert np.isfinite(report[key]), key
    assert len(report["err1_per_joint_mm"]) == 15 and report["pa_mpjpe_mm"] <= report["mpjpe_mm"]
    saved = json.loads((out / "evaluation.json").read_text())
    assert len(saved["per_frame"]["err1_mm"]) == result.n_frames
    assert (out / "plots" / "skeletons.png").is_file() and (out / "plots" / "errors.png").is_file()


@pytest.mark.parametrize("argv, what", [
    (["track", "MISSING.npz", "FRAMES", "--out", "OUT"], "MISSING.npz"),
    (["track", "MODEL", "nowhere.txt", "--out", "OUT"], "nowhere.txt"),
    (["track", "MODEL", "FRAMES", "--out", "OUT", "--particles", "2"], "--particles"),
    (["track", "MODEL", "FRAMES", "--out", "OUT", "--restarts", "0"], "--restarts"),
    (["track", "MODEL", "FRAMES", "--out", "OUT", "--elevation", "100"], "--elevation"),
    (["track", "MODEL", "FRAMES", "--out", "OUT", "--fps", "-5"], "--fps"),
    (["track", "MODEL", "FRAMES", "--out", "OUT", "--init", "nan", "90"], "--init"),
    (["track", "MODEL", "FRAMES", "--out", "OUT", "--camera", "BADCAM"], "badcam.npz"),
    (["track", "MODEL", "BLANK", "--out", "OUT"], "no usable silhouette"),
    (["evaluate", "FRAMES", "--truth", "TRUTH"], "no result.npz"),
    (["evaluate", "RESULT", "--truth", "BADCAM"], "not a sequence truth file"),
])
def test_bad_input_is_one_line_and_exit_2(argv, what, tracking_model, tracking_sequence, tmp_path, capsys):
    np.savez(tmp_path / "badcam.npz", K=np.eye(2), R=np.eye(3), t=np.zeros(3))
    (tmp_path / "blank").mkdir()
    for i in range(4):
        cv2.imwrite(str(tmp_path / "blank" / f"{i:03d}.png"), np.zeros((60, 40), np.uint8))
    result = tmp_path / "result"
    tracker = GaitTracker(tracking_model[0], algorithm="alg1", n_particles=20, random_state=0)
    save_result(tracker.track(from_folder(tracking_sequence / "frames")), result)
    subst = {"MODEL": str(tracking_model[1]), "FRAMES": str(tracking_sequence / "frames"),
             "OUT": str(tmp_path / "out"), "TRUTH": str(tracking_sequence / "truth.npz"),
             "MISSING.npz": str(tmp_path / "MISSING.npz"), "nowhere.txt": str(tmp_path / "nowhere.txt"),
             "BADCAM": str(tmp_path / "badcam.npz"), "BLANK": str(tmp_path / "blank"), "RESULT": str(result)}
    assert main([subst.get(a, a) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists()


def test_result_roundtrip_and_metrics(tracking_model, observed, tmp_path):
    model, _ = tracking_model
    obs, camera, truth = observed
    result = GaitTracker(model, algorithm="alg1", n_particles=60, random_state=1).track(obs, camera=camera)
    save_result(result, tmp_path / "r")
    back = load_result(tmp_path / "r")
    np.testing.assert_allclose(back.joints_world, result.joints_world)
    assert back.meta["algorithm"] == "alg1" and back.camera is not None
    # the skeleton mapping keeps directions and sets lengths; Procrustes aligns a turned, scaled copy
    lengths = np.linspace(0, 0.5, 15)
    mapped = map_skeleton(result.joints, lengths)
    assert np.linalg.norm(mapped[:, 2] - mapped[:, 1], axis=-1) == pytest.approx(lengths[2])
    turn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    np.testing.assert_allclose(procrustes(1.3 * result.joints @ turn.T + 0.2, result.joints),
                               result.joints, atol=1e-9)


def test_truth_keeps_its_fractional_heel_strikes(tracking_sequence):
    """Cycle bounds are fractional frames (heel strikes between samples): a reader that rounds
    them shifts the true phase, and the oracle and phase error with it."""
    stored = np.load(tracking_sequence / "truth.npz")["cycles"].reshape(-1, 2)
    truth = load_truth(tracking_sequence / "truth.npz")
    assert (stored % 1 != 0).any()
    np.testing.assert_array_equal(truth.cycles, stored)


def test_result_kinematics_are_the_gait_posterior_mean_over_a_window(tracking_model):
    """The kinematic gait coefficient of a frame is the mean over the gait samples of the frames
    around it; a frame without samples counts its point estimate; a window of 1 is the point."""
    from types import SimpleNamespace

    from dualgait.track.tracker import smoothed_kinematic_gait

    model, _ = tracking_model
    trace = SimpleNamespace(gait=np.array([1.0, 1.5, 2.0, 2.5]),
                            accepted=[np.array([0.9, 1.1]), np.array([1.4, 1.6, 1.5]), np.empty(0),
                                      np.array([2.4])])
    np.testing.assert_array_equal(smoothed_kinematic_gait(model, trace, 1), model.kappa_of_angle(trace.gait))
    per_frame = np.stack([model.kappa_of_angle(np.array([0.9, 1.1])).mean(0),
                          model.kappa_of_angle(np.array([1.4, 1.6, 1.5])).mean(0),
                          model.kappa_of_angle(np.array([2.0]))[0], model.kappa_of_angle(np.array([2.4]))[0]])
    got = smoothed_kinematic_gait(model, trace, 3)
    scale = np.abs(per_frame).max()  # samples binned at 0.25 deg: equal to a small share of the scale
    np.testing.assert_allclose(got[1], per_frame[:3].mean(0), rtol=0, atol=1e-3 * scale)
    edge = (2 * per_frame[0] + per_frame[1]) / 3  # the first frame repeated at the edge
    np.testing.assert_allclose(got[0], edge, rtol=0, atol=1e-3 * scale)


def test_a_model_records_the_elevation_it_was_trained_at(tracking_model, tmp_path):
    from dualgait.cli.track import elevation_note
    from dualgait.model.dual import load_model

    model, path = tracking_model
    assert model.elevation_deg == 0.0 and load_model(path).elevation_deg == 0.0
    with np.load(path) as f:  # a file saved before models recorded it
        arrays = dict(f)
    meta = json.loads(str(arrays["meta"]))
    del meta["elevation_deg"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    assert load_model(tmp_path / "old.npz").elevation_deg is None
    assert elevation_note("m.npz", 0.0, 15.0) is None  # within the tolerance
    assert "--elevation 30" in elevation_note("m.npz", 0.0, 30.0)
    assert "does not record" in elevation_note("m.npz", None, 30.0)
