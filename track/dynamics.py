"""Dynamic models of the latent variables (Section VI-A, Eq. 14).

Pose moves at a constant speed along the circular pose manifold (the speed
is part of the state and drifts slowly); view is a random walk on the view
circle; shape weights are a random walk of their logits, so they stay on
the simplex. The gait has its own dynamics (:mod:`track.sjd`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from dualgait.track.checks import check_at_least, check_positive
from dualgait.track.circular import TAU, wrap, wrapped_normal_logpdf


@dataclass(frozen=True)
class DynamicsNoise:
    """Per-frame process noise of each latent variable (standard deviations), for footage at
    :attr:`reference_fps`; :meth:`at_fps` gives the random walks the same spread per second at
    another rate (the speed's excepted). The MCMC moves of Algorithm 1 propose with the same
    spreads. The hip filter's noise (:class:`track.settings.HipFilterSettings`) and the
    segmental gait prior (``TrackerSettings.gait_prior``) stay per frame."""

    phase: float = 0.03  # rad; stiff enough that the pose does not slip half a cycle
    speed: float = 0.004  # rad/frame
    view_deg: float = 4.0
    shape_logit: float = 0.1
    gait: float = 0.05  # rad, random-walk gait of alg1/alg2
    reference_fps: float = 30.0
    """The frame rate the spreads above are per frame of."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        check_positive(self, "phase", "view_deg", "shape_logit", "gait", "reference_fps")
        check_at_least(self, 0, "speed")  # 0: each particle keeps the cadence it was drawn with

    def at_fps(self, fps: float) -> "DynamicsNoise":
        """The noise per frame at ``fps`` for the same motion per second (an extension: Eq. 14
        is per frame, and footage comes at 10-60 frames/s). The random walks of the pose, the
        view, the shape logits and the gait spread as the square root of time, so per frame by
        ``sqrt(reference_fps / fps)``: the view wanders as far in a second of 10 frames/s
        footage as of 30 (a steady turn, at three times the angle per frame, is followed by a
        walk only sqrt(3) times wider). The pose's speed keeps its per-frame walk: scaled to
        drift as much per second (by that factor cubed, the speed being per frame), it let the
        cadence wander at 10 frames/s. At exactly the reference rate the noise is this one."""
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, not {fps!r}")
        self.validate()
        if fps == self.reference_fps:
            return self
        k = math.sqrt(self.reference_fps / fps)
        return replace(self, phase=self.phase * k, view_deg=self.view_deg * k,
                       shape_logit=self.shape_logit * k, gait=self.gait * k)


# where a view prior comes from, looked for in this order
CALIBRATED = "calibrated camera"
IMAGE_MOTION = "image motion (static camera)"
VIEW_SCAN = "view scan (the walk's silhouettes)"


@dataclass(frozen=True)
class ViewPrior:
    """A frame's normal prior on the view (deg), beside the dynamics: a calibrated camera's
    geometric view (``sigma_deg`` None: :attr:`TrackerSettings.view_prior_deg`), or the view a
    static camera's image motion implies, with its own spread (:mod:`track.imagemotion`)."""

    deg: float
    sigma_deg: float | None = None
    mirrored: bool = False
    """Around the silhouette mirror (180 deg - ``deg``) too: the view of the silhouettes alone
    (:mod:`track.viewscan`), which cast nearly the same from both."""
    widen_deg: float = 0.0
    """A calibrated prior's spread widened, in quadrature, by this (deg): the walking direction's
    own spread where a live pass is still learning it (wide on a walk's first frames)."""

    @property
    def calibrated(self) -> bool:
        return self.sigma_deg is None

    def spread_deg(self, calibrated_deg: float) -> float:
        """The prior's spread (deg): its own, or a calibration's ``calibrated_deg`` widened."""
        return float(np.hypot(calibrated_deg, self.widen_deg)) if self.calibrated else float(self.sigma_deg)


def predict_pose(phase: np.ndarray, speed: np.ndarray, noise: DynamicsNoise,
                 rng: np.random.Generator, min_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant speed along the pose circle; the speed is kept above ``min_speed`` (walking forward)."""
    speed = np.maximum(speed + noise.speed * rng.standard_normal(speed.shape), min_speed)
    return wrap(phase + speed + noise.phase * rng.standard_normal(phase.shape)), speed


def predict_view(view_deg: np.ndarray, noise: DynamicsNoise, rng: np.random.Generator) -> np.ndarray:
    """Random walk on the view circle (degrees)."""
    return wrap(view_deg + noise.view_deg * rng.standard_normal(view_deg.shape), 360.0)


def predict_shape(logits: np.ndarray, noise: DynamicsNoise, rng: np.random.Generator) -> np.ndarray:
    """Random walk of shape logits (n, S)."""
    return logits + noise.shape_logit * rng.standard_normal(logits.shape)


def shape_weights(logits: np.ndarray) -> np.ndarray:
    """Softmax: logits (..., S) -> weights on the simplex."""
    e = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def predict_gait(nu: np.ndarray, noise: DynamicsNoise, rng: np.random.Generator) -> np.ndarray:
    """Random walk on the gait angle, for the trackers without a segmental gait model."""
    return wrap(nu + noise.gait * rng.standard_normal(nu.shape), TAU)


def log_prior(noise: DynamicsNoise, *, phase: tuple[np.ndarray, np.ndarray] | None = None,
              view: tuple[np.ndarray, np.ndarray] | None = None,
              logits: tuple[np.ndarray, np.ndarray] | None = None, phase_floor: float = 1e-3) -> np.ndarray:
    """Eq. 14: log p(x_t | y_{t-1}) as the sum of each latent variable's own factor.

    Each variable given as ``(samples, predicted centres)`` adds its factor: wrapped normals
    of the process noise on the pose circle (``phase_floor`` added to its spread) and the view
    circle, a normal on the shape logits. Algorithm 1 updates one variable at a time with the
    others fixed, so each step passes only the factors that change (the gait's factor is the
    gait strategy's, :mod:`track.gait`).
    """
    terms = []
    if phase is not None:
        terms.append(wrapped_normal_logpdf(phase[0], phase[1], noise.phase + phase_floor))
    if view is not None:
        terms.append(wrapped_normal_logpdf(np.radians(view[0]), np.radians(view[1]),
                                           np.radians(noise.view_deg)))
    if logits is not None:
        terms.append(-0.5 * (((logits[0] - logits[1]) / noise.shape_logit) ** 2).sum(axis=1))
    if not terms:
        raise ValueError("log_prior needs at least one of phase, view, logits")
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


def log_posterior(loglik: np.ndarray, logprior: np.ndarray) -> np.ndarray:
    """Eq. 12, in logs: the MAP objective log p(y_t | x_t) + log p(x_t | y_{t-1}) that the
    MCMC moves of Algorithm 1 climb (up to a constant)."""
    return loglik + logprior
