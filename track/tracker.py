"""The particle filter of Algorithm 1 with SJD-MCMC for the gait (Section VI), and its variants.

Per frame: predict every latent variable by its dynamics; update pose, then
view, then shape by importance weighting and MCMC moves, each given point
estimates of the others; estimate the gait; refine pose, view and shape
given it. Pose and view share particles (a silhouette's pose and view are
ambiguous together, e.g. half a cycle and 180 deg apart); shape and gait
have sample sets of their own. The four variants of Table II:

- ``alg1``: gait as a random walk, no segmental model;
- ``alg2``: alg1 again, offline, with the gait fixed at alg1's estimate;
- ``alg3``: SJD-MCMC with modes learned online;
- ``alg4``: SJD-MCMC again, offline, with the modes alg3 learned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from dualgait.model.dual import DualGaitModel, canonical_indices
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.skeletons import CANONICAL_JOINTS
from dualgait.render.silhouette import normalize_silhouette, signed_distance
from dualgait.track.appearance import Appearance, AppearanceModel
from dualgait.track.circular import (
    TAU,
    angle_diff,
    circular_mean,
    circular_std,
    mode_estimate,
    normalized,
    periodic_lookup,
    systematic_resample,
    wrap,
)
from dualgait.track.dynamics import (
    DynamicsNoise,
    predict_gait,
    predict_pose,
    predict_shape,
    predict_view,
    shape_weights,
)
from dualgait.track.globalmotion import (
    CameraTrack,
    calibrated_crops,
    extent_crops,
    geometric_view_deg,
    localize_hip,
    measure,
)
from dualgait.track.observe import Observation
from dualgait.track.result import TrackResult
from dualgait.track.sjd import GaitModes, SJDSettings, segmental_probability, sjd_mcmc, wrapped_normal_logpdf

ALGORITHMS = ("alg1", "alg2", "alg3", "alg4")
CYCLE_S = (0.8, 1.6)  # gait cycle durations the initial speeds cover (adult walking)


@dataclass
class PassTrace:
    """One filtering pass: estimates and spreads per frame, and what SJD-MCMC did."""

    phase: np.ndarray
    phase_std: np.ndarray
    view: np.ndarray
    view_std: np.ndarray
    shape: np.ndarray
    shape_std: np.ndarray
    gait: np.ndarray
    gait_std: np.ndarray
    modes: np.ndarray  # (F, R, 2) mean and spread of each gait mode, NaN without SJD
    proposed: list[np.ndarray] = field(default_factory=list)  # per frame, Fig. 10(b)
    accepted: list[np.ndarray] = field(default_factory=list)  # per frame, Fig. 10(c)


class GaitTracker:
    """Estimate pose, view, shape and gait from silhouettes with a fitted :class:`DualGaitModel`.

    Parameters
    ----------
    algorithm : {"alg1", "alg2", "alg3", "alg4"}
        The variant of Table II (module docstring).
    n_particles : int
        Pose-and-view particles.
    n_shape : int, n_gait : int
        Shape samples; gait particles of alg1/alg2.
    mcmc_steps : int
        Metropolis-Hastings moves per variable and step of Algorithm 1.
    sigma : float
        Eq. 13's sigma (pixels of the signed distance image).
    n_modes : int
        R, the gait modes of SJD-MCMC (Eq. 16).
    gait_prior : float
        Spread (radians) of the gait prior around the previous estimate (Eq. 14).
    gait_memory : float
        How much of the gait evidence of earlier frames SJD-MCMC keeps, times
        ``1 - P_seg``: the evidence of a half cycle adds up and fades at the
        contact poses, where the gait may jump (alg3, alg4).
    view_prior_deg : float
        With a calibrated camera, the spread of the view prior around the
        view the camera and the hip trajectory imply.
    noise : DynamicsNoise, sjd : SJDSettings
    init_phase, init_view_deg : float, optional
        A rough initial pose and view; without them the first usable frame
        is searched over pose, view and the training gaits.

    Attributes
    ----------
    modes_ : GaitModes
        The modes after tracking (learned by alg3; alg4 jumps among those alg3
        used, starting from the one it used most).
    trace_ : PassTrace
        The final pass, with the SJD samples for plots.
    """

    def __init__(self, algorithm: str = "alg3", *, n_particles: int = 300, n_shape: int = 40,
                 n_gait: int = 60, mcmc_steps: int = 2, sigma: float = 0.75, n_modes: int = 4,
                 gait_prior: float = 0.3, gait_memory: float = 0.97, view_prior_deg: float = 10.0,
                 noise: DynamicsNoise = DynamicsNoise(),
                 sjd: SJDSettings = SJDSettings(), init_phase: float | None = None,
                 init_view_deg: float | None = None):
        self.algorithm = algorithm
        self.n_particles = n_particles
        self.n_shape = n_shape
        self.n_gait = n_gait
        self.mcmc_steps = mcmc_steps
        self.sigma = sigma
        self.n_modes = n_modes
        self.gait_prior = gait_prior
        self.gait_memory = gait_memory
        self.view_prior_deg = view_prior_deg
        self.noise = noise
        self.sjd = sjd
        self.init_phase = init_phase
        self.init_view_deg = init_view_deg

    def track(self, model: DualGaitModel, observation: Observation, rng: np.random.Generator, *,
              camera: CameraTrack | None = None, progress: bool = True) -> TrackResult:
        """Track every frame; flagged frames are bridged by prediction alone."""
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, not {self.algorithm!r}")
        app = AppearanceModel(model, self.sigma)
        valid = observation.valid.copy()
        hip_track = None
        geo = app.geometry()
        if camera is not None:  # the hip filter twice: the second with the view's hip offset and the stature
            if len(camera.K) not in (1, len(observation.masks)):
                raise DualgaitInputError(observation.source, f"{len(observation.masks)} frames but "
                                         f"{len(camera.K)} cameras")
            camera = camera.for_frames(len(observation.masks))
            meas = measure(observation.masks, valid, geo.hip_ratio)
            hip_track = localize_hip(meas, camera, observation.fps, rng, geo.hip_ratio, geo.height_ratio)
            shift = geo.offset(geometric_view_deg(hip_track, camera)) * meas.height_px
            hip_track = localize_hip(meas, camera, observation.fps, rng, geo.hip_ratio, geo.height_ratio,
                                     x_offset=np.nan_to_num(shift), stature=hip_track.stature)
            centres, heights = calibrated_crops(hip_track, camera)
            view_prior = geometric_view_deg(hip_track, camera)
        else:
            view_prior = None
            centres, heights = extent_crops(observation.masks, valid, geo.hip_ratio, geo.height_ratio)
        valid &= np.isfinite(heights)
        if not valid.any():
            raise DualgaitInputError(observation.source, "no usable silhouette in any frame")
        obs = [app.observe(signed_distance(normalize_silhouette(m, c, h, model.appearance_shape)))
               if ok else None for m, c, h, ok in zip(observation.masks, centres, heights, valid)]
        fps = observation.fps
        args = (self, app, fps, rng, view_prior)
        if self.algorithm in ("alg1", "alg2"):
            trace = _Pass(*args, "walk").run(obs, progress, "alg1")
            if self.algorithm == "alg2":
                fixed = circular_mean(trace.gait[valid])
                trace = _Pass(*args, "fixed", fixed_gait=fixed).run(obs, progress, "alg2")
            self.modes_ = GaitModes.uniform(self.n_modes)
        else:
            first = _Pass(*args, "sjd", modes=GaitModes.uniform(self.n_modes), learn=True)
            trace = first.run(obs, progress, "alg3")
            self.modes_ = first.modes
            if self.algorithm == "alg4":
                offline = _Pass(*args, "sjd", modes=first.modes.learned(), learn=False)
                trace = offline.run(obs, progress, "alg4")
        self.trace_ = trace
        return self._result(model, observation, trace, valid, hip_track, camera)

    def _result(self, model: DualGaitModel, observation: Observation, trace: PassTrace,
                valid: np.ndarray, hip_track, camera: CameraTrack | None) -> TrackResult:
        z = model.kinematics(trace.gait, trace.phase)
        rotations = model.space.decode(z)
        joints = model.space.joint_positions(rotations)[:, canonical_indices(model)]
        n = len(trace.phase)
        hip3d = hip_track.hip3d if hip_track is not None else np.full((n, 3), np.nan)
        heading = hip_track.heading if hip_track is not None else np.full(n, np.nan)
        flags = {int(k): v for k, v in observation.flags.items()}
        flags.update({int(i): "no usable crop" for i in np.flatnonzero(~valid) if int(i) not in flags})
        meta = {"algorithm": self.algorithm, "particles": self.n_particles, "sigma": self.sigma,
                "shape_names": list(model.shape_names), "gait_names": list(model.gait_names),
                "flags": {str(k): v for k, v in sorted(flags.items())}, "input": observation.source,
                "stature_m": hip_track.stature if hip_track is not None else None,
                "modes": {"mu": self.modes_.mu.tolist(), "delta": self.modes_.delta.tolist()}
                if self.algorithm in ("alg3", "alg4") else None}
        return TrackResult(observation.fps, trace.phase, trace.phase_std, trace.view, trace.view_std,
                           trace.shape, trace.shape_std, trace.gait, trace.gait_std, valid, rotations,
                           joints, hip3d, heading, model.space.skeleton, model.space.unit_m,
                           CANONICAL_JOINTS, meta, camera.as_arrays() if camera is not None else None)


class _Pass:
    """One forward pass of Algorithm 1 over the frames."""

    def __init__(self, cfg: GaitTracker, app: AppearanceModel, fps: float, rng: np.random.Generator,
                 view_prior: np.ndarray | None, gait: str, fixed_gait: float | None = None,
                 modes: GaitModes | None = None, learn: bool = False):
        self.cfg, self.app, self.rng, self.gait_kind = cfg, app, rng, gait
        self.fixed_gait, self.modes, self.learn = fixed_gait, modes, learn
        self.min_speed = TAU / (2.5 * fps)
        self.speed_range = (TAU / (CYCLE_S[1] * fps), TAU / (CYCLE_S[0] * fps))
        self.n_shapes = app.shape_prototypes.shape[0]
        self.view_prior = view_prior
        self.t_frame = 0
        self.gait_evidence = np.zeros(len(app.gait_grid))

    def _table(self, obs: Appearance, m: np.ndarray) -> np.ndarray:
        """The (view, phase) log-likelihood table, plus the calibrated view prior where there is one."""
        table = self.app.pose_view_table(obs, m)
        if self.view_prior is None:
            return table
        dv = angle_diff(self.app.view_grid, self.view_prior[self.t_frame], 360.0)
        return table - 0.5 * (dv / self.cfg.view_prior_deg)[:, None] ** 2

    # -- initialization -------------------------------------------------------------------------
    def _init(self, obs: Appearance | None) -> None:
        cfg, rng, n = self.cfg, self.rng, self.cfg.n_particles
        self.speed = rng.uniform(*self.speed_range, n)
        self.logits = 0.3 * rng.standard_normal((cfg.n_shape, self.n_shapes))
        mean_shape = self.app.shape_coef(np.full(self.n_shapes, 1.0 / self.n_shapes))
        model = self.app.model
        candidates = np.array([model.gait_angle_of(g) for g in range(model.n_gaits)])
        tables = [self._table(obs, self.app.given_shape_gait(mean_shape, self.app.gait_coef(nu)))
                  for nu in candidates]
        if cfg.init_phase is not None and cfg.init_view_deg is not None:  # around the rough guess
            self.phase = wrap(rng.normal(cfg.init_phase, 0.3, n))
            self.view = wrap(rng.normal(cfg.init_view_deg, 15.0, n), 360.0)
            at = [self._lookup(t, np.array(cfg.init_view_deg), np.array(cfg.init_phase)) for t in tables]
            nu0 = float(candidates[int(np.argmax(at))])
        else:  # search pose x view over the training gaits, keep the best cells of the best gait
            best = int(np.argmax([t.max() for t in tables]))
            nu0, table = float(candidates[best]), tables[best]
            top = np.argsort(table.ravel())[-max(8, table.size // 20):]
            cells = rng.choice(top, n)
            nv, nph = table.shape  # table values sit at the grid points: jitter half a cell each way
            self.view = wrap((cells // nph + rng.random(n) - 0.5) * 360.0 / nv, 360.0)
            self.phase = wrap((cells % nph + rng.random(n) - 0.5) * TAU / nph)
        self.gait_particles = wrap(rng.normal(nu0, 0.3, cfg.n_gait))
        if self.gait_kind == "fixed":
            nu0 = self.fixed_gait
        elif self.modes is not None and not self.learn and self.modes.visits.any():
            nu0 = float(self.modes.mu[int(np.argmax(self.modes.visits))])  # offline: the main mode
        self.nu = float(nu0)
        if self.modes is not None:
            self.mode = self.modes.most_likely(self.nu)
            self.delta_d = float(self.modes.delta[self.mode])
        self.t = 0

    # -- one pass ---------------------------------------------------------------------------------
    def run(self, obs: list[Appearance | None], progress: bool, label: str) -> PassTrace:
        from tqdm import tqdm

        F, S = len(obs), self.n_shapes
        R = len(self.modes.mu) if self.modes is not None else 1
        trace = PassTrace(*(np.zeros(F) for _ in range(4)), np.zeros((F, S)), np.zeros((F, S)),
                          np.zeros(F), np.zeros(F), np.full((F, R, 2), np.nan))
        first = next(o for o in obs if o is not None)
        self.t_first = self.t_frame = next(t for t, o in enumerate(obs) if o is not None)
        self._init(first)
        started = False
        for t in tqdm(range(F), desc=f"track {label}", unit="frame", disable=not progress):
            self.t_frame, o = t, obs[t]
            if started:
                self._predict()
            if o is not None:
                started = True
                self._update(o, trace, t)
            else:
                trace.proposed.append(np.empty(0))
                trace.accepted.append(np.empty(0))
                if self.gait_kind == "sjd":  # no gait samples on a bridged frame
                    self._gait_std = np.nan
            self._record(trace, t)
        self._extrapolate_back(trace, self.t_first)
        return trace

    def _extrapolate_back(self, trace: PassTrace, first: int) -> None:
        """Frames before the first usable one: the walk run backwards at the estimated speed."""
        if first == 0:
            return
        speed = float(np.median(self.speed))
        back = np.arange(first, 0, -1)
        trace.phase[:first] = wrap(trace.phase[first] - speed * back)
        for name in ("view", "gait", "shape", "phase_std", "view_std", "gait_std", "shape_std"):
            getattr(trace, name)[:first] = getattr(trace, name)[first]

    def _predict(self) -> None:
        """Draw from the dynamics; keep their noise-free part as the centres of the MCMC priors."""
        cfg, rng = self.cfg, self.rng
        self.pred_view, self.pred_logits, self.pred_gait = self.view, self.logits, self.gait_particles
        phase = self.phase
        self.phase, self.speed = predict_pose(self.phase, self.speed, cfg.noise, rng, self.min_speed)
        self.pred_phase = wrap(phase + self.speed)
        self.view = predict_view(self.view, cfg.noise, rng)
        self.logits = predict_shape(self.logits, cfg.noise, rng)
        if self.gait_kind == "walk":
            self.gait_particles = predict_gait(self.gait_particles, cfg.noise, rng)

    def _update(self, o: Appearance, trace: PassTrace, t: int) -> None:
        """Algorithm 1, steps 3-9, for one observed frame."""
        if not hasattr(self, "pred_phase"):  # the first frame: the initial samples are the prediction
            self.pred_phase, self.pred_view = self.phase.copy(), self.view.copy()
            self.pred_logits, self.pred_gait = self.logits.copy(), self.gait_particles.copy()
        app = self.app
        shape_w = self._shape_estimate()
        table = self._table(o, app.given_shape_gait(app.shape_coef(shape_w), app.gait_coef(self.nu)))
        self.pv_lp = self._weigh_pose_view(table, None)  # steps 3-4
        self._move_pose_view(table)
        p2, v2 = self._pose_view_estimate()
        q = app.given_view_pose(app.view_coef(v2), app.pose_features(p2))
        self.shape_lp = self._weigh_shape(o, q, None)  # step 5
        shape_w = self._shape_estimate()
        self._estimate_gait(o, q, app.shape_coef(shape_w), p2, trace)  # step 6
        table2 = self._table(o, app.given_shape_gait(app.shape_coef(shape_w),
                                                             app.gait_coef(self.nu)))
        self.pv_lp = self._weigh_pose_view(table2, self.pv_lp)  # steps 7-8
        self._move_pose_view(table2)
        p3, v3 = self._pose_view_estimate()
        q3 = app.given_view_pose(app.view_coef(v3), app.pose_features(p3))
        self.shape_lp = self._weigh_shape(o, q3, self.shape_lp)  # step 9
        self.t += 1

    # -- pose and view ------------------------------------------------------------------------------
    def _lookup(self, table: np.ndarray, view: np.ndarray, phase: np.ndarray) -> np.ndarray:
        nv, nph = table.shape
        return periodic_lookup(table, view * nv / 360.0, phase * nph / TAU)

    def _pv_prior(self, phase: np.ndarray, view: np.ndarray) -> np.ndarray:
        noise = self.cfg.noise
        return (wrapped_normal_logpdf(phase, self.pred_phase, noise.phase + 1e-3)
                + wrapped_normal_logpdf(np.radians(view), np.radians(self.pred_view),
                                        np.radians(noise.view_deg)))

    def _weigh_pose_view(self, table: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """Importance weights (new likelihood over the one the samples follow), then resampling."""
        lp = self._lookup(table, self.view, self.phase)
        idx = systematic_resample(normalized(lp if previous is None else lp - previous), self.rng)
        for name in ("phase", "speed", "view", "pred_phase", "pred_view"):
            setattr(self, name, getattr(self, name)[idx])
        return lp[idx]

    def _move_pose_view(self, table: np.ndarray) -> None:
        """MCMC moves: pose given each particle's view, then view given its pose."""
        rng, noise, n = self.rng, self.cfg.noise, len(self.phase)
        post = self.pv_lp + self._pv_prior(self.phase, self.view)
        for _ in range(self.cfg.mcmc_steps):
            for which in ("phase", "view"):
                if which == "phase":
                    phase, view = wrap(self.phase + noise.phase * rng.standard_normal(n)), self.view
                else:
                    phase, view = self.phase, wrap(self.view + noise.view_deg * rng.standard_normal(n),
                                                   360.0)
                lp = self._lookup(table, view, phase)
                new = lp + self._pv_prior(phase, view)
                ok = np.log(rng.random(n)) < new - post
                self.phase, self.view = np.where(ok, phase, self.phase), np.where(ok, view, self.view)
                self.pv_lp, post = np.where(ok, lp, self.pv_lp), np.where(ok, new, post)

    def _pose_view_estimate(self) -> tuple[float, float]:
        """The mean of the heaviest (pose, view) mode: the window holding the most particles.

        Counting particles (not picking the single best one) keeps the estimate
        on one mode when two nearly tie, e.g. poses half a cycle apart.
        """
        dp = np.abs(angle_diff(self.phase[:, None], self.phase[None, ::max(1, len(self.phase) // 32)]))
        dv = np.abs(angle_diff(self.view[:, None], self.view[None, ::max(1, len(self.view) // 32)], 360.0))
        inside = (dp <= np.pi / 4) & (dv <= 45.0)
        near = inside[:, int(np.argmax(inside.sum(axis=0)))]
        self._near = near
        return circular_mean(self.phase[near]), circular_mean(self.view[near], period=360.0)

    # -- shape --------------------------------------------------------------------------------------
    def _weigh_shape(self, o: Appearance, q: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """Importance weighting, resampling and MCMC moves of the shape logits."""
        rng, noise, gait = self.rng, self.cfg.noise, self.app.gait_coef(self.nu)
        lp = self.app.shape_loglik(o, q, gait, shape_weights(self.logits))
        idx = systematic_resample(normalized(lp if previous is None else lp - previous), rng)
        self.logits, self.pred_logits, lp = self.logits[idx], self.pred_logits[idx], lp[idx]

        def prior(x: np.ndarray) -> np.ndarray:
            return -0.5 * (((x - self.pred_logits) / noise.shape_logit) ** 2).sum(axis=1)

        post = lp + prior(self.logits)
        for _ in range(self.cfg.mcmc_steps):
            prop = self.logits + noise.shape_logit * rng.standard_normal(self.logits.shape)
            lp_new = self.app.shape_loglik(o, q, gait, shape_weights(prop))
            new = lp_new + prior(prop)
            ok = np.log(rng.random(len(prop))) < new - post
            self.logits = np.where(ok[:, None], prop, self.logits)
            lp, post = np.where(ok, lp_new, lp), np.where(ok, new, post)
        return lp

    def _shape_estimate(self) -> np.ndarray:
        return shape_weights(self.logits).mean(axis=0)

    # -- gait ---------------------------------------------------------------------------------------
    def _estimate_gait(self, o: Appearance, q: np.ndarray, shape: np.ndarray, phase: float,
                       trace: PassTrace) -> None:
        """Algorithm 1 step 6: a random walk (alg1), fixed (alg2), or SJD-MCMC (Algorithm 2)."""
        if self.gait_kind == "fixed":
            trace.proposed.append(np.empty(0))
            trace.accepted.append(np.array([self.nu]))
            return
        table = self.app.gait_loglik_table(o, q, shape)
        n = len(table)

        def loglik(nu: np.ndarray) -> np.ndarray:
            return periodic_lookup(table, np.asarray(nu) * n / TAU)

        if self.gait_kind == "walk":
            self._walk_gait(loglik, trace)
            return
        prev = self.nu
        p_seg = segmental_probability(phase, self.cfg.sjd.sigma_p, self.cfg.sjd.beta)
        self.gait_evidence = self.cfg.gait_memory * (1 - p_seg) * self.gait_evidence + table
        spread = self.cfg.gait_prior / np.sqrt(max(1.0 - p_seg, 1e-3))  # the prior opens at contacts

        def logpost(nu: float) -> float:
            return float(periodic_lookup(self.gait_evidence, np.asarray(nu) * n / TAU)) + \
                float(wrapped_normal_logpdf(nu, prev, spread))

        res = sjd_mcmc(self.nu, self.mode, self.modes, logpost, p_seg, self.delta_d, self.cfg.sjd, self.rng)
        self.nu, self._gait_std = res.nu_hat, res.spread
        self.mode = self.modes.most_likely(self.nu)
        if self.learn:
            self.modes.update(self.mode, self.nu, self.t + 1, self.cfg.sjd.anneal_c, self.cfg.sjd.delta_min)
        self.delta_d = float(self.modes.delta[self.mode])
        trace.proposed.append(np.array(res.proposed))
        trace.accepted.append(res.samples)

    def _walk_gait(self, loglik, trace: PassTrace) -> None:
        rng, noise = self.rng, self.cfg.noise
        lp = loglik(self.gait_particles)
        idx = systematic_resample(normalized(lp), rng)
        self.gait_particles, self.pred_gait, lp = self.gait_particles[idx], self.pred_gait[idx], lp[idx]
        post = lp + wrapped_normal_logpdf(self.gait_particles, self.pred_gait, noise.gait)
        proposed = []
        for _ in range(self.cfg.mcmc_steps):
            prop = wrap(self.gait_particles + noise.gait * rng.standard_normal(len(lp)))
            proposed.append(prop)
            new = loglik(prop) + wrapped_normal_logpdf(prop, self.pred_gait, noise.gait)
            ok = np.log(rng.random(len(lp))) < new - post
            self.gait_particles, post = np.where(ok, prop, self.gait_particles), np.where(ok, new, post)
        centre = self.gait_particles[int(np.argmax(post))]
        self.nu, self._gait_std = mode_estimate(self.gait_particles, centre, np.pi / 4)
        trace.proposed.append(np.concatenate(proposed))
        trace.accepted.append(self.gait_particles.copy())

    # -- bookkeeping --------------------------------------------------------------------------------
    def _record(self, trace: PassTrace, t: int) -> None:
        p, v = self._pose_view_estimate()
        near = self._near
        trace.phase[t], trace.view[t] = p, v
        trace.phase_std[t] = circular_std(self.phase[near])
        trace.view_std[t] = circular_std(self.view[near], period=360.0)
        w = shape_weights(self.logits)
        trace.shape[t], trace.shape_std[t] = w.mean(axis=0), w.std(axis=0)
        trace.gait[t] = self.nu
        trace.gait_std[t] = getattr(self, "_gait_std", np.nan) if self.gait_kind != "fixed" else 0.0
        if self.modes is not None:
            trace.modes[t, :, 0], trace.modes[t, :, 1] = self.modes.mu, self.modes.delta
