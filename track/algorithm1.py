"""Algorithm 1 of the paper, step by step: predict, update pose and view, update shape,
estimate the gait, refine.

The filter's state is an explicit record (:class:`FilterState`: the pose-and-view particles,
the shape samples and the noise-free predictions that centre their MCMC priors); the gait has
its own strategy (:mod:`track.gait`). Each function below is one line, or a pair of lines, of
Algorithm 1, and changes the state in place. :class:`FilterPass` runs them frame by frame, so
the same code serves a whole sequence and live use one frame at a time.

Pose and view share particles: a silhouette's pose and view are ambiguous together (half a
cycle and 180 deg apart), so they are weighted and moved jointly on a likelihood table over
the (view, phase) grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from dualgait.track.appearance import Appearance, AppearanceModel
from dualgait.track.circular import (
    TAU,
    angle_diff,
    circular_mean,
    circular_std,
    normalized,
    periodic_lookup,
    systematic_resample,
    wrap,
)
from dualgait.track.dynamics import (
    DynamicsNoise,
    ViewPrior,
    log_posterior,
    log_prior,
    predict_pose,
    predict_shape,
    predict_view,
    shape_weights,
)
from dualgait.track.gait import GaitStep, GaitStrategy
from dualgait.track.settings import TrackerSettings

PoseViewMode = tuple[float, float, np.ndarray]
"""A (pose, view) mode of the particles (:func:`pose_view_estimate`): its mean phase (rad) and
view (deg), and which particles it holds."""


@dataclass(frozen=True, eq=False)
class FilterContext:
    """What every step reads and nothing changes: the model's appearance, settings, the generator.

    ``rng`` is the one generator the whole pass draws from, in a fixed order, so a seed
    gives the same track every time.
    """

    app: AppearanceModel
    settings: TrackerSettings
    noise: DynamicsNoise
    rng: np.random.Generator
    fps: float
    n_particles: int
    init_phase: float | None = None
    init_view_deg: float | None = None

    @property
    def min_speed(self) -> float:
        """The slowest pose speed (rad/frame): the walker always moves forward."""
        return TAU / (self.settings.slowest_cycle_s * self.fps)

    @property
    def speed_range(self) -> tuple[float, float]:
        lo, hi = self.settings.cycle_s
        return TAU / (hi * self.fps), TAU / (lo * self.fps)


@dataclass(eq=False)
class FilterState:
    """The particles of one pass. ``pred_*`` are the noise-free predictions (the prior centres);
    ``pv_loglik`` and ``shape_loglik`` the likelihoods the particles were last weighted by."""

    phase: np.ndarray  # (n,) rad
    speed: np.ndarray  # (n,) rad/frame
    view: np.ndarray  # (n,) deg
    logits: np.ndarray  # (n_shape, S)
    pred_phase: np.ndarray
    pred_view: np.ndarray
    pred_logits: np.ndarray
    pv_loglik: np.ndarray | None = None
    shape_loglik: np.ndarray | None = None
    group: np.ndarray | None = None  # (n,) each particle's pose hypothesis (None: one group)
    evidence: np.ndarray = field(default_factory=lambda: np.zeros(len(HYPOTHESES)))  # log, per group
    observed: int = 0  # observed frames so far
    decided: int | None = None  # the observed frame at which one hypothesis was left


@dataclass(frozen=True)
class FrameEstimate:
    """The estimate of one frame: each latent variable with its posterior spread.

    ``phase``/``phase_std`` rad, ``view_deg``/``view_std`` deg, ``shape_weights``/``shape_std``
    (S,), ``gait_angle``/``gait_std`` rad; ``modes`` (R, 2) the SJD modes' mean and spread
    (None without SJD); ``observed`` whether the frame's silhouette was used.
    """

    frame: int
    observed: bool
    phase: float
    phase_std: float
    view_deg: float
    view_std: float
    shape_weights: np.ndarray
    shape_std: np.ndarray
    gait_angle: float
    gait_std: float
    modes: np.ndarray | None = None
    gait_step: GaitStep | None = None
    hypotheses: np.ndarray | None = None  # (len(HYPOTHESES),) posterior of each pose hypothesis
    by_hypothesis: np.ndarray | None = None  # (len(HYPOTHESES), 4) each one's phase, std, view, std


@dataclass
class PassTrace:
    """One filtering pass: estimates and spreads per frame, and what the gait estimate did."""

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
    hypotheses: np.ndarray | None = None  # (F, len(HYPOTHESES)) posterior of each pose hypothesis
    decided: int | None = None  # the frame at which the evidence left one hypothesis
    log_evidence: float = float("nan")  # of the walk under the hypothesis the result reads
    restarts: list[float] | None = None  # with several runs of the tracker: each one's log_evidence


# -- the likelihood tables -------------------------------------------------------------------------
def likelihood_table(ctx: FilterContext, obs: Appearance, m: np.ndarray,
                     view_prior: ViewPrior | None, norms: np.ndarray | None = None) -> np.ndarray:
    """Eq. 13 on the (view, phase) grid for a fixed shape and gait, plus the frame's view prior
    where there is one: a normal around the calibrated geometric view (spread
    ``settings.view_prior_deg``, widened by the walking direction's where a live pass is still
    learning it), around the view of the image motion (its own spread), or
    around the walk's scanned view and its mirror, whichever is nearer (its own spread).
    ``norms``: the map's :meth:`AppearanceModel.map_norms`, where the caller has them."""
    table = ctx.app.pose_view_table(obs, m, norms)
    if view_prior is None:
        return table
    sigma = view_prior.spread_deg(ctx.settings.view_prior_deg)
    dv = np.abs(angle_diff(ctx.app.view_grid, view_prior.deg, 360.0))
    if view_prior.mirrored:
        dv = np.minimum(dv, np.abs(angle_diff(ctx.app.view_grid, mirror_view(view_prior.deg), 360.0)))
    return table - 0.5 * (dv / sigma)[:, None] ** 2


def lookup(table: np.ndarray, view: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """The table's value at particles (periodic bilinear interpolation)."""
    nv, nph = table.shape
    return periodic_lookup(table, view * nv / 360.0, phase * nph / TAU)


# -- initialization ----------------------------------------------------------------------------------
def initial_state(ctx: FilterContext, obs: Appearance, view_prior: ViewPrior | None
                  ) -> tuple[FilterState, float, np.ndarray]:
    """Particles for the first usable frame, the initial gait and the initial gait particles.

    Without a rough guess (``init_phase``, ``init_view_deg``) pose x view is searched over the
    training gaits at the mean shape and the particles seeded in the best cells of the best
    gait; with one they are spread around it.
    """
    s, rng, n, app = ctx.settings, ctx.rng, ctx.n_particles, ctx.app
    n_shapes = app.shape_prototypes.shape[0]
    speed = rng.uniform(*ctx.speed_range, n)
    logits = s.init_shape_logit * rng.standard_normal((s.n_shape, n_shapes))
    training = app.training_gait_maps()
    tables = [likelihood_table(ctx, obs, m, view_prior, norms)
              for m, norms in zip(training.maps, training.norms)]
    guessed = ctx.init_phase is not None and ctx.init_view_deg is not None
    k = hypothesis_count(s, n, calibrated=view_prior is not None and view_prior.calibrated) \
        if not guessed else 1
    if guessed:  # around the rough guess
        phase = wrap(rng.normal(ctx.init_phase, s.init_phase_spread, n))
        view = wrap(rng.normal(ctx.init_view_deg, s.init_view_spread_deg, n), 360.0)
        at = [lookup(t, np.array(ctx.init_view_deg), np.array(ctx.init_phase)) for t in tables]
        nu0 = float(training.angles[int(np.argmax(at))])
    else:  # search pose x view over the training gaits, keep the best cells of the best gait
        best = int(np.argmax([t.max() for t in tables]))
        nu0, table = float(training.angles[best]), tables[best]
        top = np.argsort(table.ravel())[-max(s.init_top_min, table.size // s.init_top_divisor):]
        nv, nph = table.shape
        if k >= 2:  # the best cell's side of each ambiguity: the other sides are groups
            top_phase = (top % nph) * TAU / nph
            top = top[np.abs(angle_diff(top_phase, top_phase[-1])) <= np.pi / 2]
            if k > 2:
                top_view = (top // nph) * 360.0 / nv
                top = top[np.abs(angle_diff(top_view, top_view[-1], 360.0))
                          <= np.abs(angle_diff(top_view, mirror_view(top_view[-1]), 360.0))]
        cells = rng.choice(top, n)  # table values sit at the grid points: jitter half a cell each way
        view = wrap((cells // nph + rng.random(n) - 0.5) * 360.0 / nv, 360.0)
        phase = wrap((cells % nph + rng.random(n) - 0.5) * TAU / nph)
    # drawn whatever the gait strategy, so one seed gives the same stream for every algorithm
    gait_particles = wrap(rng.normal(nu0, s.init_gait_spread, s.n_gait))
    state = FilterState(phase, speed, view, logits, phase.copy(), view.copy(), logits.copy())
    if k >= 2:
        split_hypotheses(state, k)
    else:  # one group: its evidence is the whole pass's
        state.evidence[1:] = -np.inf
    return state, nu0, gait_particles


# -- pose hypotheses: the legs swapped, the silhouette mirror (an extension of Algorithm 1) ----------
HYPOTHESES = (("as seen", False, 0.0), ("legs swapped", False, np.pi), ("mirror", True, np.pi),
              ("mirror, legs swapped", True, 0.0))
"""The pose hypotheses a silhouette leaves open: (name, view mirrored, pose shift). A walk and its
legs swapped (half a cycle on) differ only in which leg is in front, and the mirror (180 deg -
view, half a cycle on) casts nearly the same silhouette; the fourth is the mirror of the swap."""


def mirror_view(view_deg: np.ndarray | float) -> np.ndarray:
    """The view whose silhouettes mirror those of ``view_deg`` (front and back swapped): 180 - view."""
    return wrap(180.0 - np.asarray(view_deg), 360.0)


def hypothesis_count(settings: TrackerSettings, n_particles: int, calibrated: bool) -> int:
    """How many of :data:`HYPOTHESES` the particles start as (1: none kept apart): the legs
    swapped always, the mirrors without a calibrated view, each with ``hypothesis_min_particles``."""
    if not settings.pose_hypotheses:
        return 1
    return max(1, min(2 if calibrated else len(HYPOTHESES), n_particles // settings.hypothesis_min_particles))


def split_hypotheses(state: FilterState, k: int) -> None:
    """Make the particles groups of equal size, one per pose hypothesis, the first ``k`` of
    :data:`HYPOTHESES` (2: no mirrors, e.g. with a calibrated view): the first group's particles as
    they are, each other group's their image under its hypothesis."""
    n = len(state.phase)
    group = np.arange(n) * k // n
    base = np.flatnonzero(group == 0)
    for g in range(1, k):
        slots = np.flatnonzero(group == g)
        src = base[np.arange(len(slots)) % len(base)]
        _, mirrored, shift = HYPOTHESES[g]
        state.view[slots] = mirror_view(state.view[src]) if mirrored else state.view[src]
        state.phase[slots] = wrap(state.phase[src] + shift)
        state.speed[slots] = state.speed[src]
    state.pred_view, state.pred_phase = state.view.copy(), state.phase.copy()
    state.group = group
    state.evidence[k:] = -np.inf


def log_mean_weight(logw: np.ndarray) -> float:
    """The log of the mean importance weight: one step of the particle filter's marginal likelihood."""
    top = logw.max()
    return float(top + np.log(np.mean(np.exp(logw - top))))


def resample(state: FilterState, logw: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling by log weights; with pose hypotheses, within each group. Each group's
    log evidence grows by the log mean of its weights (the particle filter's marginal likelihood);
    one group (none kept apart, or one left) is the one finite entry of ``state.evidence``."""
    if state.group is None:
        state.evidence[np.isfinite(state.evidence)] += log_mean_weight(logw)
        return systematic_resample(normalized(logw), rng)
    idx = np.empty(len(logw), dtype=np.int64)
    for g in np.flatnonzero(np.isfinite(state.evidence)):
        members = np.flatnonzero(state.group == g)
        w = logw[members]
        state.evidence[g] += log_mean_weight(w)
        idx[members] = members[systematic_resample(normalized(w), rng)]
    return idx


def leading_group(state: FilterState) -> int:
    """The pose hypothesis with the most evidence."""
    return int(np.argmax(state.evidence))


def hypothesis_posterior(state: FilterState) -> np.ndarray | None:
    """The posterior of each pose hypothesis (even prior odds; 0 for those left), or None when
    there were never several."""
    if state.group is None and state.decided is None:
        return None
    return normalized(state.evidence) if np.isfinite(state.evidence).any() else None


def decide_hypotheses(state: FilterState, ctx: FilterContext) -> bool:
    """After ``hypothesis_min_s`` of the walk, leave every hypothesis whose log evidence is
    ``hypothesis_decide_nats`` below the best: its particles become copies of the best group's,
    spread evenly. One left, the particles are one group again. Returns whether any was left."""
    s = ctx.settings
    if state.group is None or state.observed < s.hypothesis_min_s * ctx.fps:
        return False
    best = leading_group(state)
    weak = np.flatnonzero(state.evidence < state.evidence[best] - s.hypothesis_decide_nats)
    if not len(weak):
        return False
    keep = np.flatnonzero(state.group == best)
    slots = np.flatnonzero(np.isin(state.group, weak))
    src = keep[np.arange(len(slots)) * len(keep) // len(slots)]
    for name in ("phase", "speed", "view", "pred_phase", "pred_view", "pv_loglik"):
        getattr(state, name)[slots] = getattr(state, name)[src]
    state.group[slots] = best
    state.evidence[weak] = -np.inf
    if np.isfinite(state.evidence).sum() == 1:
        state.group, state.decided = None, state.observed
    return True


# -- the steps of Algorithm 1 ----------------------------------------------------------------------
def predict(state: FilterState, ctx: FilterContext) -> None:
    """Algorithm 1, line 2: draw pose, view and shape from their dynamics (Eq. 14).

    The noise-free part of each prediction is kept as the centre of the MCMC priors.
    """
    rng, noise = ctx.rng, ctx.noise
    state.pred_view, state.pred_logits = state.view, state.logits
    phase = state.phase
    state.phase, state.speed = predict_pose(state.phase, state.speed, noise, rng, ctx.min_speed)
    state.pred_phase = wrap(phase + state.speed)
    state.view = predict_view(state.view, noise, rng)
    state.logits = predict_shape(state.logits, noise, rng)


def _phase_prior(state: FilterState, ctx: FilterContext, phase: np.ndarray) -> np.ndarray:
    return log_prior(ctx.noise, phase=(phase, state.pred_phase), phase_floor=ctx.settings.phase_prior_floor)


def _view_prior(state: FilterState, ctx: FilterContext, view: np.ndarray) -> np.ndarray:
    return log_prior(ctx.noise, view=(view, state.pred_view))


def update_pose_view(state: FilterState, ctx: FilterContext, table: np.ndarray, *, refine: bool) -> None:
    """Algorithm 1, lines 3-4 (and, with ``refine``, lines 7-8): pose, then view, by MCMC.

    The particles are weighted by the table's likelihood (over the one they were last
    weighted by, when refining) and resampled; then each takes ``mcmc_steps`` Metropolis-
    Hastings moves of its pose given its view, then of its view given its pose, on the
    posterior of Eq. 12.
    """
    rng, noise, n = ctx.rng, ctx.noise, len(state.phase)
    lp = lookup(table, state.view, state.phase)
    idx = resample(state, lp - state.pv_loglik if refine else lp, rng)
    for name in ("phase", "speed", "view", "pred_phase", "pred_view"):
        setattr(state, name, getattr(state, name)[idx])
    state.pv_loglik = lp[idx]
    phase_lp, view_lp = _phase_prior(state, ctx, state.phase), _view_prior(state, ctx, state.view)
    post = log_posterior(state.pv_loglik, phase_lp + view_lp)
    for _ in range(ctx.settings.mcmc_steps):
        for which in ("phase", "view"):  # each move changes one factor of Eq. 14's prior
            if which == "phase":
                phase, view = wrap(state.phase + noise.phase * rng.standard_normal(n)), state.view
                new_phase_lp, new_view_lp = _phase_prior(state, ctx, phase), view_lp
            else:
                phase, view = state.phase, wrap(state.view + noise.view_deg * rng.standard_normal(n), 360.0)
                new_phase_lp, new_view_lp = phase_lp, _view_prior(state, ctx, view)
            lp = lookup(table, view, phase)
            new = log_posterior(lp, new_phase_lp + new_view_lp)
            ok = np.log(rng.random(n)) < new - post
            state.phase, state.view = np.where(ok, phase, state.phase), np.where(ok, view, state.view)
            phase_lp, view_lp = np.where(ok, new_phase_lp, phase_lp), np.where(ok, new_view_lp, view_lp)
            state.pv_loglik, post = np.where(ok, lp, state.pv_loglik), np.where(ok, new, post)


def update_shape(state: FilterState, ctx: FilterContext, obs: Appearance, qs: np.ndarray, *,
                 refine: bool) -> None:
    """Algorithm 1, line 5 (and, with ``refine``, line 9): the shape by MCMC, given pose, view
    and gait (``qs``, an :meth:`AppearanceModel.fix_view_pose` map)."""
    rng, noise, app = ctx.rng, ctx.noise, ctx.app
    lp = app.shape_loglik(obs, qs, shape_weights(state.logits))
    idx = systematic_resample(normalized(lp - state.shape_loglik if refine else lp), rng)
    state.logits, state.pred_logits, lp = state.logits[idx], state.pred_logits[idx], lp[idx]

    def prior(x: np.ndarray) -> np.ndarray:
        return log_prior(noise, logits=(x, state.pred_logits))

    post = log_posterior(lp, prior(state.logits))
    for _ in range(ctx.settings.mcmc_steps):
        prop = state.logits + noise.shape_logit * rng.standard_normal(state.logits.shape)
        lp_new = app.shape_loglik(obs, qs, shape_weights(prop))
        new = log_posterior(lp_new, prior(prop))
        ok = np.log(rng.random(len(prop))) < new - post
        state.logits = np.where(ok[:, None], prop, state.logits)
        lp, post = np.where(ok, lp_new, lp), np.where(ok, new, post)
    state.shape_loglik = lp


def estimate_gait(ctx: FilterContext, gait: GaitStrategy, obs: Appearance, view: np.ndarray,
                  shape: np.ndarray, phase: float) -> GaitStep:
    """Algorithm 1, line 6: the gait, given view, shape and pose (view and shape coefficients,
    the pose phase, which the segmental prior reads too) (Section VI-B), by ``gait``; the core
    is contracted only if the strategy asks for the likelihood."""
    app = ctx.app

    def table() -> np.ndarray:
        return app.gait_loglik_table(obs, app.given_view_shape_phase(view, shape, phase))

    return gait.estimate(table, phase, ctx.rng)


def pose_view_estimate(state: FilterState, settings: TrackerSettings, group: int | None = None
                       ) -> PoseViewMode:
    """The mean of the heaviest (pose, view) mode, and which particles it holds: of the leading
    pose hypothesis's particles, or of hypothesis ``group``'s.

    The mode is the window (``mode_window_*`` either way) around one of ``mode_candidates``
    particles that holds the most particles: counting particles, not picking the single
    best one, keeps the estimate on one mode when two nearly tie, e.g. poses half a cycle apart.
    """
    if state.group is not None and group is None:
        group = leading_group(state)
    members = np.arange(len(state.phase)) if state.group is None else np.flatnonzero(state.group == group)
    step = max(1, len(members) // settings.mode_candidates)
    inside = (within(state.phase[members], step, settings.mode_window_phase)
              & within(np.radians(state.view[members]), step, np.radians(settings.mode_window_view_deg)))
    near = np.zeros(len(state.phase), dtype=bool)
    near[members[inside[:, int(np.argmax(inside.sum(axis=0)))]]] = True
    return circular_mean(state.phase[near]), circular_mean(state.view[near], period=360.0), near


def within(angles: np.ndarray, step: int, window: float) -> np.ndarray:
    """Which of ``angles`` (rad) lie within ``window`` of each of every ``step``-th one, (n, n / step):
    ``|a - b| <= w`` on the circle is ``cos(a - b) >= cos(w)``, two outer products."""
    if window >= np.pi:  # the whole circle (and no rounding below cos(pi) = -1)
        return np.ones((len(angles), len(angles[::step])), dtype=bool)
    c, s = np.cos(angles), np.sin(angles)
    return c[:, None] * c[None, ::step] + s[:, None] * s[None, ::step] >= np.cos(window)


def shape_estimate(state: FilterState) -> np.ndarray:
    """The mean shape weights of the samples (S,)."""
    return shape_weights(state.logits).mean(axis=0)


def _pose_view_shape(state: FilterState, ctx: FilterContext, gait: GaitStrategy, obs: Appearance,
                     view_prior: ViewPrior | None, refine: bool
                     ) -> tuple[PoseViewMode, np.ndarray]:
    """Pose and view given shape and gait, then shape given them: lines 3-5, or 7-9 when refining.

    Both read one map of the core with the gait fixed. Returns the (pose, view) mode the shape
    was estimated at (:func:`pose_view_estimate`; the shape's step leaves pose and view as they
    are, so it is still the particles' mode) and the view coefficient there, which line 6 reuses.
    """
    app = ctx.app
    gait_map = app.given_gait_angle(gait.nu)
    m = app.fix_shape(gait_map, app.shape_coef(shape_estimate(state)))
    update_pose_view(state, ctx, likelihood_table(ctx, obs, m, view_prior), refine=refine)
    mode = pose_view_estimate(state, ctx.settings)
    phase, view_deg, _ = mode
    view, psi = app.view_coef(view_deg), app.pose_features(phase)
    update_shape(state, ctx, obs, app.fix_view_pose(gait_map, view, psi), refine=refine)
    return mode, view


def update(state: FilterState, ctx: FilterContext, gait: GaitStrategy, obs: Appearance,
           view_prior: ViewPrior | None) -> tuple[GaitStep, PoseViewMode | None]:
    """Algorithm 1, lines 3-9, for one observed frame. Returns the gait's step and the leading
    (pose, view) mode of the particles as the frame leaves them, None where leaving a pose
    hypothesis (:func:`decide_hypotheses`) moved them since."""
    (phase, _, _), view = _pose_view_shape(state, ctx, gait, obs, view_prior, refine=False)  # lines 3-5
    shape = ctx.app.shape_coef(shape_estimate(state))
    step = estimate_gait(ctx, gait, obs, view, shape, phase)  # line 6
    mode = refine(state, ctx, gait, obs, view_prior)  # lines 7-9
    state.observed += 1
    return step, None if decide_hypotheses(state, ctx) else mode


def refine(state: FilterState, ctx: FilterContext, gait: GaitStrategy, obs: Appearance,
           view_prior: ViewPrior | None) -> PoseViewMode:
    """Algorithm 1, lines 7-9: pose, view and shape again, given the estimated gait. Returns the
    leading (pose, view) mode the shape was estimated at."""
    return _pose_view_shape(state, ctx, gait, obs, view_prior, refine=True)[0]


def frame_estimate(state: FilterState, gait: GaitStrategy, settings: TrackerSettings, frame: int,
                   observed: bool, step: GaitStep | None, mode: PoseViewMode | None = None) -> FrameEstimate:
    """The frame's estimate and spreads, read off the particles after the update (``mode``: their
    leading :func:`pose_view_estimate`, where the caller has it)."""
    by_hypothesis = hypothesis_estimates(state, settings, mode)
    if by_hypothesis is None:
        p, v, near = pose_view_estimate(state, settings) if mode is None else mode
        p_std, v_std = circular_std(state.phase[near]), circular_std(state.view[near], period=360.0)
    else:  # the leading hypothesis's own
        p, p_std, v, v_std = by_hypothesis[leading_group(state)]
    w = shape_weights(state.logits)
    modes = None if gait.modes is None else np.stack([gait.modes.mu, gait.modes.delta], axis=1)
    return FrameEstimate(frame, observed, float(p), float(p_std), float(v), float(v_std), w.mean(axis=0),
                         w.std(axis=0), gait.nu, gait.spread, modes, step, hypothesis_posterior(state),
                         by_hypothesis)


def hypothesis_estimates(state: FilterState, settings: TrackerSettings, mode: PoseViewMode | None = None
                         ) -> np.ndarray | None:
    """While several pose hypotheses are kept: each one's pose and view estimate with their
    spreads, (len(HYPOTHESES), 4) rows (phase, phase std, view, view std), NaN for those left
    (``mode``: the leading one's :func:`pose_view_estimate`, where the caller has it)."""
    if state.group is None:
        return None
    out = np.full((len(HYPOTHESES), 4), np.nan)
    lead = None if mode is None else leading_group(state)
    for g in np.flatnonzero(np.isfinite(state.evidence)):
        p, v, near = mode if g == lead else pose_view_estimate(state, settings, int(g))
        out[g] = p, circular_std(state.phase[near]), v, circular_std(state.view[near], period=360.0)
    return out


def reread_decided_hypothesis(trace: PassTrace, estimates: list[FrameEstimate | None], final: int) -> None:
    """The pose hypothesis the whole walk's evidence chose (``final``), read back over the frames
    at which another one led (an extension of Algorithm 1): each frame's pose and view become
    that hypothesis's own estimate, so a walk the evidence decides late is one walk throughout."""
    for t, e in enumerate(estimates):
        if e is not None and e.by_hypothesis is not None and np.isfinite(e.by_hypothesis[final, 0]):
            trace.phase[t], trace.phase_std[t], trace.view[t], trace.view_std[t] = e.by_hypothesis[final]


class FilterPass:
    """One forward pass of Algorithm 1, fed a frame at a time (:meth:`step`), closed by :meth:`finish`.

    Frames before the first usable one wait for it: the particles start there, and
    :meth:`finish` runs the walk backwards over them at the estimated speed.
    """

    def __init__(self, ctx: FilterContext, gait: GaitStrategy):
        self.ctx, self.gait = ctx, gait
        self.state: FilterState | None = None
        self.estimates: list[FrameEstimate | None] = []
        self.first: int | None = None
        self.initial_modes: np.ndarray | None = None  # the modes the frames before the first one keep

    def step(self, obs: Appearance | None, view_prior: ViewPrior | None = None) -> FrameEstimate | None:
        """Filter one frame (``obs`` None: no usable silhouette, bridged by prediction).

        Returns the frame's estimate, or None while no usable frame has been seen.
        """
        t = len(self.estimates)
        if self.state is None:
            if obs is None:
                self.estimates.append(None)
                return None
            self.state, nu0, particles = initial_state(self.ctx, obs, view_prior)
            self.gait.start(nu0, particles)
            self.first = t
            if self.gait.modes is not None:
                self.initial_modes = np.stack([self.gait.modes.mu, self.gait.modes.delta], axis=1)
        else:
            predict(self.state, self.ctx)
            self.gait.predict(self.ctx.rng)
        step = mode = None
        if obs is not None:
            step, mode = update(self.state, self.ctx, self.gait, obs, view_prior)
        else:
            self.gait.bridge()
        est = frame_estimate(self.state, self.gait, self.ctx.settings, t, obs is not None, step, mode)
        self.estimates.append(est)
        return est

    def finish(self) -> PassTrace:
        """The pass as arrays; the frames before the first usable one extrapolated back."""
        if self.first is None:
            raise ValueError("no usable silhouette in any frame")
        first_est = self.estimates[self.first]
        F, S = len(self.estimates), len(first_est.shape_weights)
        R = 1 if first_est.modes is None else len(first_est.modes)
        trace = PassTrace(*(np.zeros(F) for _ in range(4)), np.zeros((F, S)), np.zeros((F, S)),
                          np.zeros(F), np.zeros(F), np.full((F, R, 2), np.nan))
        if first_est.hypotheses is not None:
            trace.hypotheses = np.zeros((F, len(HYPOTHESES)))
        decided = self.state.decided  # an observed-frame count: find its frame
        observed = np.cumsum([e is not None and e.observed for e in self.estimates])
        trace.decided = None if decided is None else int(np.searchsorted(observed, decided))
        for t, e in enumerate(self.estimates):
            pending = e is None
            e = first_est if pending else e
            trace.phase[t], trace.phase_std[t], trace.view[t], trace.view_std[t] = \
                e.phase, e.phase_std, e.view_deg, e.view_std
            trace.shape[t], trace.shape_std[t] = e.shape_weights, e.shape_std
            trace.gait[t], trace.gait_std[t] = e.gait_angle, e.gait_std
            if trace.hypotheses is not None:
                trace.hypotheses[t] = e.hypotheses
            if e.modes is not None:
                trace.modes[t] = self.initial_modes if pending else e.modes
            step = None if pending else e.gait_step
            trace.proposed.append(step.proposed if step is not None else np.empty(0))
            trace.accepted.append(step.accepted if step is not None else np.empty(0))
        trace.log_evidence = float(self.state.evidence.max())
        if self.ctx.settings.reread_hypothesis and np.isfinite(self.state.evidence).any():
            reread_decided_hypothesis(trace, self.estimates, leading_group(self.state))
        if self.first > 0:
            self._extrapolate_back(trace)
        return trace

    def _extrapolate_back(self, trace: PassTrace) -> None:
        first = self.first
        speed = float(np.median(self.state.speed))
        back = np.arange(first, 0, -1)
        trace.phase[:first] = wrap(trace.phase[first] - speed * back)
        for name in ("view", "gait", "shape", "phase_std", "view_std", "gait_std", "shape_std"):
            getattr(trace, name)[:first] = getattr(trace, name)[first]
