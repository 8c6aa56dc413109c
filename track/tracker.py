"""The particle filter of Algorithm 1 with SJD-MCMC for the gait (Section VI), and its variants.

Per frame: predict every latent variable by its dynamics; update pose, then view, then shape
by importance weighting and MCMC moves, each given point estimates of the others; estimate the
gait; refine pose, view and shape given it (:mod:`track.algorithm1`). The four variants of
Table II differ in how the gait is estimated (:mod:`track.gait`):

- ``alg1``: gait as a random walk, no segmental model;
- ``alg2``: alg1 again, offline, with the gait fixed at alg1's estimate;
- ``alg3``: SJD-MCMC with modes learned online;
- ``alg4``: SJD-MCMC again, offline, with the modes alg3 learned.

The tracker may run ``n_init`` times from independent generators, the run whose particles explain
the silhouettes best (the most log evidence) kept: an extension (``GaitTracker(n_init=...)``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from dualgait.model.dual import DualGaitModel, canonical_indices
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.skeletons import CANONICAL_JOINTS
from dualgait.track.algorithm1 import HYPOTHESES, FilterContext, FilterPass, FrameEstimate, PassTrace
from dualgait.track.appearance import AppearanceModel
from dualgait.track.blas import one_blas_thread
from dualgait.track.circular import TAU, circular_mean
from dualgait.track.dynamics import DynamicsNoise
from dualgait.track.frames import FramePreparer, PreparedFrames, prepare_frames
from dualgait.track.gait import FixedGait, GaitStrategy, RandomWalkGait, SegmentalGait
from dualgait.track.globalmotion import CameraTrack
from dualgait.track.imagemotion import MotionViewSettings
from dualgait.track.observe import Observation, from_arrays
from dualgait.track.placement import image_measures
from dualgait.track.result import TrackResult
from dualgait.track.settings import (
    DEFAULT_FPS,
    DEFAULT_PARTICLES,
    DEFAULT_RESTARTS,
    HipFilterSettings,
    TrackerSettings,
)
from dualgait.track.shrinkage import mean_gait_weight, shrunk_gait
from dualgait.track.sjd import GaitModes, SJDSettings
from dualgait.track.viewscan import ViewScanSettings
from scipy.ndimage import uniform_filter1d

ALGORITHMS = ("alg1", "alg2", "alg3", "alg4")
ONLINE_ALGORITHMS = ("alg1", "alg3")
MIN_PARTICLES = 10


GAIT_SAMPLE_BIN = TAU / 1440  # gait samples are mapped to kinematics at 0.25 deg steps


def smoothed_kinematic_gait(model: DualGaitModel, trace: PassTrace, window: int) -> np.ndarray:
    """Per frame the mean kinematic gait coefficient (F, k) of the gait samples of the frames
    within ``window`` frames around it (centred; a frame without samples counts its point
    estimate), the posterior mean of Eq. 10-11's coefficient rather than the coefficient of a
    point estimate: where the gait evidence is weak the samples spread and the mean keeps the
    kinematics near the gaits they share. ``window`` < 2 gives each frame's point estimate."""
    point = model.kappa_of_angle(trace.gait)
    if window < 2:
        return point
    samples = [np.atleast_1d(a) if len(a) else trace.gait[t:t + 1] for t, a in enumerate(trace.accepted)]
    counts = np.array([len(a) for a in samples])
    n_bins = round(TAU / GAIT_SAMPLE_BIN)
    bins, inverse = np.unique(np.round(np.concatenate(samples) / GAIT_SAMPLE_BIN) % n_bins,
                              return_inverse=True)  # Eq. 11's projection once per distinct bin
    kappa = model.kappa_of_angle(bins * GAIT_SAMPLE_BIN)[inverse]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    per_frame = np.add.reduceat(kappa, starts, axis=0) / counts[:, None]
    return uniform_filter1d(per_frame, size=window, axis=0, mode="nearest")


def _hypotheses_meta(trace: PassTrace) -> dict | None:
    """The pose hypotheses in the result: their names, the posterior of each per frame, the frame
    the evidence left one of them at (None: several kept to the end)."""
    if trace.hypotheses is None:
        return None
    return {"names": [h[0] for h in HYPOTHESES], "decided_frame": trace.decided,
            "posterior": np.round(trace.hypotheses, 6).tolist()}


def _view_prior_meta(frames: PreparedFrames) -> dict | None:
    """Where the view prior came from, and on how many frames (None: there was none)."""
    if frames.view_prior is None:
        return None
    return {"kind": frames.view_prior_kind, "frames": int(np.isfinite(frames.view_prior).sum())}


def restart_generators(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """The generators of ``n`` independent runs: ``rng`` itself for one (a single run draws
    what it always drew), else ``n`` seeded from ``rng``'s stream."""
    if n == 1:
        return [rng]
    return [np.random.default_rng(int(s)) for s in rng.integers(0, 2**63, size=n)]


def most_evident(evidence: list[float]) -> int:
    """The index of the run with the most log evidence (the first of equals; NaN counts as none)."""
    return int(np.argmax(np.nan_to_num(np.asarray(evidence, float), nan=-np.inf)))


def keep_most_evident(traces: list[PassTrace]) -> int:
    """Of independent runs' last passes, the index of the one kept (:func:`most_evident`); with
    several, its ``restarts`` lists every run's log evidence."""
    evidence = [t.log_evidence for t in traces]
    best = most_evident(evidence)
    if len(traces) > 1:
        traces[best].restarts = evidence
    return best


def check_random_state(seed: int | np.random.Generator | None) -> np.random.Generator:
    """A Generator from an int seed, a Generator (used as it is) or None (fresh entropy)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        return np.random.default_rng(seed)
    raise ValueError(f"random_state must be a non-negative int, a numpy Generator or None, not {seed!r}")


class GaitTracker:
    """Estimate pose, view, shape and gait from silhouettes with a fitted :class:`DualGaitModel`.

    Parameters
    ----------
    model : DualGaitModel
    algorithm : {"alg1", "alg2", "alg3", "alg4"}
        The variant of Table II (module docstring).
    n_particles : int
        Pose-and-view particles.
    settings : TrackerSettings
        Algorithm 1's other constants (Eq. 13's sigma, sample counts, priors, initialization).
    noise : DynamicsNoise
        The process noise of Eq. 14.
    sjd : SJDSettings
        Algorithm 2's constants.
    hip_filter : HipFilterSettings
        The global-motion filter, used with a calibrated camera.
    motion_view : MotionViewSettings or None
        Without a calibrated camera, footage from a static camera (a video, or a folder said to
        be) gets the view prior its walker's image motion implies (an extension,
        :mod:`track.imagemotion`); None: no such prior.
    view_scan : ViewScanSettings or None
        Offline, pre-cropped silhouettes (OpenGait's: no image position, so neither a camera nor
        the image motion gives a view) get the view the whole walk's silhouettes imply, and its
        mirror (an extension, :mod:`track.viewscan`); None: none. Live tracking has none.
    elevation_deg : float or None
        How far the camera looks down (deg). Without a calibrated camera, and from
        ``motion_view.ground_elevation_deg`` down, the image motion's prior reads the walker's
        path on the ground (:func:`track.imagemotion.ground_view`); None: level. Recorded in
        the result's meta. (Train the model for it too: ``render training --elevation``.)
    init_phase, init_view_deg : float, optional
        A rough initial pose (rad) and view (deg); without them the first usable frame is
        searched over pose, view and the training gaits.
    n_init : int
        Independent runs of the tracker (its passes and, with a camera, the hip filter's crops),
        each from its own generator drawn from ``random_state``; the one whose last pass has the
        most evidence (the log marginal likelihood of its pose-view particles,
        ``PassTrace.log_evidence``) is kept (an extension, as scikit-learn's ``n_init``): a run
        that settled on a wrong gait mode, the legs swapped or poor crops explains the
        silhouettes worse over the walk. With a camera the runs' crops differ, so this also
        picks the crops the model explains best. Costs ``n_init`` times the time. Live, the runs
        share the causal hip filter.
    random_state : int, Generator or None
        The seed (or generator) every draw comes from; the same seed gives the same track.
    progress : bool
        Show a progress bar (over every run and pass).

    Attributes
    ----------
    modes_ : GaitModes
        The gait modes after tracking (learned by alg3; alg4 jumps among those alg3 used).
    trace_ : PassTrace
        The final pass, with the SJD samples for plots (also ``TrackResult.trace``).

    Examples
    --------
    >>> tracker = GaitTracker(model, algorithm="alg3", random_state=0)  # doctest: +SKIP
    >>> result = tracker.track(observation)                               # doctest: +SKIP
    """

    def __init__(self, model: DualGaitModel, *, algorithm: str = "alg3",
                 n_particles: int = DEFAULT_PARTICLES, settings: TrackerSettings = TrackerSettings(),
                 noise: DynamicsNoise = DynamicsNoise(), sjd: SJDSettings = SJDSettings(),
                 hip_filter: HipFilterSettings = HipFilterSettings(),
                 motion_view: MotionViewSettings | None = MotionViewSettings(),
                 view_scan: ViewScanSettings | None = ViewScanSettings(),
                 elevation_deg: float | None = None,
                 init_phase: float | None = None, init_view_deg: float | None = None,
                 n_init: int = DEFAULT_RESTARTS,
                 random_state: int | np.random.Generator | None = None, progress: bool = False):
        self.model = model
        self.algorithm = algorithm
        self.n_particles = n_particles
        self.settings = settings
        self.noise = noise
        self.sjd = sjd
        self.hip_filter = hip_filter
        self.motion_view = motion_view
        self.view_scan = view_scan
        self.elevation_deg = elevation_deg
        self.init_phase = init_phase
        self.init_view_deg = init_view_deg
        self.n_init = n_init
        self.random_state = random_state
        self.progress = progress

    # -- validation --------------------------------------------------------------------------------
    def _validate(self, online: bool = False) -> np.random.Generator:
        """Check every parameter (``ValueError`` naming it) and resolve the generator."""
        if not isinstance(self.model, DualGaitModel):
            raise ValueError(f"model must be a DualGaitModel, not {type(self.model).__name__}")
        allowed = ONLINE_ALGORITHMS if online else ALGORITHMS
        if self.algorithm not in allowed:
            how = "online (start/step/finish)" if online else "tracking"
            raise ValueError(f"algorithm must be one of {', '.join(allowed)} for {how}, "
                             f"not {self.algorithm!r}")
        if not isinstance(self.n_particles, (int, np.integer)) or self.n_particles < MIN_PARTICLES:
            raise ValueError(f"n_particles must be an integer >= {MIN_PARTICLES}, not {self.n_particles!r}")
        if not isinstance(self.n_init, (int, np.integer)) or isinstance(self.n_init, bool) or self.n_init < 1:
            raise ValueError(f"n_init must be an integer >= 1, not {self.n_init!r}")
        for name, kind in (("settings", TrackerSettings), ("noise", DynamicsNoise), ("sjd", SJDSettings),
                           ("hip_filter", HipFilterSettings)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}")
        self.settings.validate()
        self.noise.validate()
        self.hip_filter.validate()
        if self.motion_view is not None:
            if not isinstance(self.motion_view, MotionViewSettings):
                raise ValueError("motion_view must be a MotionViewSettings or None")
            self.motion_view.validate()
        if self.view_scan is not None:
            if not isinstance(self.view_scan, ViewScanSettings):
                raise ValueError("view_scan must be a ViewScanSettings or None")
            self.view_scan.validate()
        if self.elevation_deg is not None and (isinstance(self.elevation_deg, bool) or not (
                isinstance(self.elevation_deg, (int, float, np.integer, np.floating))
                and np.isfinite(self.elevation_deg) and abs(self.elevation_deg) <= 85)):
            raise ValueError(f"elevation_deg must be within +-85 deg, not {self.elevation_deg!r}")
        if (self.init_phase is None) != (self.init_view_deg is None):
            raise ValueError("init_phase and init_view_deg go together: give both or neither")
        if self.init_phase is not None and not np.isfinite([self.init_phase, self.init_view_deg]).all():
            raise ValueError("init_phase and init_view_deg must be finite angles")
        return check_random_state(self.random_state)

    def _params(self) -> _ResultParams:
        """The hyper-parameters the result reads, taken when the tracking begins."""
        seed = None if self.random_state is None or isinstance(self.random_state, np.random.Generator) \
            else int(self.random_state)
        return _ResultParams(self.algorithm, int(self.n_particles), self.settings, self.elevation_deg, seed)

    def _context(self, app: AppearanceModel, fps: float, rng: np.random.Generator) -> FilterContext:
        noise = self.noise.at_fps(fps)  # refuses an fps that is not a positive number
        return FilterContext(app, self.settings, noise, rng, float(fps), int(self.n_particles),
                             self.init_phase, self.init_view_deg)

    def _gait(self, kind: str, ctx: FilterContext, modes: GaitModes | None = None,
              learn: bool = False, fixed: float | None = None) -> GaitStrategy:
        if kind == "walk":
            return RandomWalkGait(ctx.noise, self.settings)
        if kind == "fixed":
            return FixedGait(fixed)
        return SegmentalGait(modes, learn, self.settings, self.sjd, len(ctx.app.gait_grid))

    # -- offline -------------------------------------------------------------------------------------
    @one_blas_thread
    def track(self, observation: Observation | np.ndarray, *, camera: CameraTrack | None = None,
              fps: float | None = None) -> TrackResult:
        """Track every frame of ``observation`` (or of an (F, H, W) mask array at ``fps``).

        Flagged frames are bridged by prediction alone. With ``camera`` (per-frame or one
        calibration) the hip is localized in 3-D and the view prior follows the geometry.
        """
        from tqdm import tqdm

        rng, params = self._validate(), self._params()
        if not isinstance(observation, Observation):
            observation = from_arrays(observation, DEFAULT_FPS if fps is None else fps)
        app = AppearanceModel(self.model, self.settings.sigma)
        runs = restart_generators(rng, self.n_init)
        n_passes = 2 if self.algorithm in ("alg2", "alg4") else 1
        steady = (round(self.settings.extent_window_s * observation.fps), self.settings.extent_tolerance)
        done = []  # per run: its last pass, gait modes and frames
        with app.maps_behind():  # on the second core, while this one tracks
            first = prepare_frames(app, observation, camera, runs[0], self.hip_filter, self.motion_view,
                                   self.elevation_deg, self.view_scan, steady)
            with tqdm(total=observation.masks.shape[0] * n_passes * len(runs), desc="track", unit="frame",
                      disable=not self.progress) as bar:
                for i, r in enumerate(runs):  # the calibrated hip filter draws too: each run its own crops
                    frames = first if i == 0 or camera is None else \
                        prepare_frames(app, observation, camera, r, self.hip_filter, self.motion_view,
                                       self.elevation_deg, self.view_scan, steady)
                    done.append((*self._passes(self._context(app, observation.fps, r), frames, bar), frames))
        trace, self.modes_, frames = done[keep_most_evident([d[0] for d in done])]
        self.trace_ = trace
        return self._result(params, app, observation, trace, frames, self.modes_)

    def _passes(self, ctx: FilterContext, frames: PreparedFrames, bar) -> tuple[PassTrace, GaitModes]:
        """One run of the algorithm's passes: the last pass and the gait modes."""
        if self.algorithm in ("alg1", "alg2"):
            trace = self._run(ctx, frames, self._gait("walk", ctx), "alg1", bar)
            if self.algorithm == "alg2":
                fixed = circular_mean(trace.gait[frames.valid])
                trace = self._run(ctx, frames, self._gait("fixed", ctx, fixed=fixed), "alg2", bar)
            return trace, GaitModes.uniform(self.settings.n_modes)
        gait = self._gait("sjd", ctx, GaitModes.uniform(self.settings.n_modes), learn=True)
        trace = self._run(ctx, frames, gait, "alg3", bar)
        if self.algorithm == "alg4":
            trace = self._run(ctx, frames, self._gait("sjd", ctx, gait.modes.learned()), "alg4", bar)
        return trace, gait.modes

    @staticmethod
    def _run(ctx: FilterContext, frames: PreparedFrames, gait: GaitStrategy, label: str, bar) -> PassTrace:
        bar.set_description(f"track {label}")
        fpass = FilterPass(ctx, gait)
        for t in range(frames.n_frames):
            fpass.step(frames.appearances[t], frames.view_prior_at(t))
            bar.update()
        return fpass.finish()

    @staticmethod
    def _result(params: _ResultParams, app: AppearanceModel, observation: Observation, trace: PassTrace,
                frames: PreparedFrames, modes: GaitModes) -> TrackResult:
        """The result of a run's last pass, with the hyper-parameters it ran with (``params``) and
        ``app``'s model."""
        model, settings = app.model, params.settings
        window = int(round(settings.gait_smoothing_s * observation.fps))
        kappa = smoothed_kinematic_gait(model, trace, window)
        weight = mean_gait_weight(app, frames, trace) if settings.mean_gait_shrinkage else 1.0
        kappa = shrunk_gait(model.kggm.gait_coefs_.mean(axis=0), kappa, weight)
        z = model.kggm.synthesize(kappa, trace.phase)
        rotations = model.space.decode(z)
        joints = model.space.joint_positions(rotations)[:, canonical_indices(model)]
        n, hip_track, camera = len(trace.phase), frames.hip_track, frames.camera
        hip3d = hip_track.hip3d if hip_track is not None else np.full((n, 3), np.nan)
        heading = hip_track.heading if hip_track is not None else np.full(n, np.nan)
        flags = {int(k): v for k, v in observation.flags.items()}
        flags.update({int(i): "no usable crop" for i in np.flatnonzero(~frames.valid) if int(i) not in flags})
        meta = {"algorithm": params.algorithm, "particles": params.n_particles, "sigma": settings.sigma,
                "log_evidence": round(trace.log_evidence, 3), "restarts": _restarts_meta(trace),
                "mean_gait_weight": round(weight, 4),
                "shape_names": list(model.shape_names), "gait_names": list(model.gait_names),
                "flags": {str(k): v for k, v in sorted(flags.items())}, "input": observation.source,
                "stature_m": hip_track.stature if hip_track is not None else None,
                "modes": {"mu": modes.mu.tolist(), "delta": modes.delta.tolist()}
                if params.algorithm in ("alg3", "alg4") else None,
                "hypotheses": _hypotheses_meta(trace), "view_prior": _view_prior_meta(frames),
                "elevation_deg": None if params.elevation_deg is None else float(params.elevation_deg)}
        if params.seed is not None:
            meta["seed"] = params.seed
        image = None
        if observation.origin is not None and frames.hip_ratio is not None:
            image = image_measures(observation.masks, frames.valid, observation.origin, frames.hip_ratio)
            meta.update(source=observation.origin.record(), hip_ratio=frames.hip_ratio)
        spread = frames.view_prior_spread(settings.view_prior_deg)
        prior = None if spread is None else {"view_prior_deg": np.asarray(frames.view_prior, float),
                                             "view_prior_std": spread}
        return TrackResult(observation.fps, trace.phase, trace.phase_std, trace.view, trace.view_std,
                           trace.shape, trace.shape_std, trace.gait, trace.gait_std, frames.valid, rotations,
                           joints, hip3d, heading, model.space.skeleton, model.space.unit_m,
                           CANONICAL_JOINTS, meta, camera.as_arrays() if camera is not None else None,
                           masks=observation.masks, trace=trace, image=image, view_prior=prior)

    # -- online --------------------------------------------------------------------------------------
    @one_blas_thread
    def start(self, *, fps: float = DEFAULT_FPS, camera: CameraTrack | None = None,
              source: str | None = None) -> "GaitTracker":
        """Begin live tracking (alg1 or alg3): then :meth:`step` each mask and :meth:`finish`.

        The numbers equal :meth:`track`'s on the same frames with the same seed, no
        ``view_scan`` (a prior fitted to the whole walk, which live tracking cannot have), and
        where no silhouette's rows needed steadying (``settings.extent_window_s``: the running
        median is centred, live crops read each frame's own rows). A ``camera``
        (one calibration of a static camera, or one per frame) enables the calibrated crop and
        view prior with the causal hip filter (no prior while its walking direction is still a
        guess, then one widened by the direction's spread:
        ``HipFilterSettings.direction_known_deg``); :meth:`track` localizes the hip with a
        second, offline pass, so its calibrated numbers differ from the live ones. The view
        prior of a static camera's image motion (``motion_view``) is fitted over the whole walk,
        so live tracking has none: on such footage, too, the live numbers differ.
        """
        rng = self._validate(online=True)
        app = AppearanceModel(self.model, self.settings.sigma)
        ctx = self._context(app, fps, rng)
        kind = "walk" if self.algorithm == "alg1" else "sjd"
        def make_pass(r: np.random.Generator) -> FilterPass:
            return FilterPass(replace(ctx, rng=r),
                              self._gait(kind, ctx, GaitModes.uniform(self.settings.n_modes), learn=True))

        passes = [make_pass(r) for r in restart_generators(rng, self.n_init)]
        preparer = FramePreparer(app, camera, fps, rng, self.hip_filter)
        self._live = _LiveState(passes, preparer, [], fps, source, self._params())
        return self

    @one_blas_thread
    def step(self, mask: np.ndarray) -> FrameEstimate | None:
        """Filter the next frame's silhouette (H, W); its estimate, or None before the first usable
        one (with ``n_init`` runs: the estimate of the one with the most evidence so far)."""
        live = getattr(self, "_live", None)
        if live is None:
            raise ValueError("call start() before step()")
        mask = np.asarray(mask) > 0
        if mask.ndim != 2:
            raise ValueError(f"a silhouette is an (H, W) mask, not {mask.shape}")
        if live.masks and mask.shape != live.masks[0].shape:
            raise ValueError(f"frame {len(live.masks)} is {mask.shape}, earlier frames {live.masks[0].shape}")
        live.masks.append(mask)
        obs, view_prior = live.preparer.prepare(mask)
        estimates = [fpass.step(obs, view_prior) for fpass in live.passes]
        if estimates[0] is None:
            return None
        return estimates[most_evident([fpass.state.evidence.max() for fpass in live.passes])]

    @one_blas_thread
    def finish(self) -> TrackResult:
        """End live tracking: the whole result, as :meth:`track` returns it."""
        live = getattr(self, "_live", None)
        if live is None or not live.masks:
            raise ValueError("nothing to finish: call start() and step() first")
        del self._live
        if live.passes[0].first is None:
            raise DualgaitInputError(live.source, "no usable silhouette in any frame")
        traces = [fpass.finish() for fpass in live.passes]
        best = keep_most_evident(traces)
        trace, gait, params = traces[best], live.passes[best].gait, live.params
        self.modes_ = gait.modes if gait.modes is not None else GaitModes.uniform(params.settings.n_modes)
        self.trace_ = trace
        masks = np.stack(live.masks)
        observation = Observation(masks, live.fps, live.preparer.flags, live.source)
        return self._result(params, live.preparer.app, observation, trace, live.preparer.frames(masks),
                            self.modes_)


def _restarts_meta(trace: PassTrace) -> dict | None:
    """Each run's log evidence and which was kept (None: one run)."""
    if trace.restarts is None:
        return None
    return {"log_evidence": [round(e, 3) for e in trace.restarts], "kept": most_evident(trace.restarts)}


@dataclass(frozen=True)
class _ResultParams:
    """The hyper-parameters a result reads, as they were when the tracking began: a live session's
    result is that of the configuration its passes ran with, whatever was set before ``finish``."""
    algorithm: str
    n_particles: int
    settings: TrackerSettings
    elevation_deg: float | None
    seed: int | None  # None: fresh entropy or a Generator given


@dataclass(eq=False)
class _LiveState:
    passes: list[FilterPass]
    preparer: FramePreparer
    masks: list[np.ndarray]
    fps: float
    source: str | None
    params: _ResultParams
