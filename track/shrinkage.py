"""An extension: the walk's gait drawn towards the training gaits' mean as far as its silhouettes ask.

The gait manifolds (Section V) pass through the training gaits, and Algorithm 1 keeps the gait on
them. A new person's gait lies off the curve, often nearer the training gaits' mean than any
point of it (the mean-gait oracle of the evaluation is then below the lower error bound), and
where the silhouettes tell gaits apart only weakly, a point on the curve carries that curve's
own oddities into the kinematics. So the result's gait is taken on the segment from the
training gaits' mean to the tracked gait, at the point the walk's silhouettes fit best.

Eq. 13 is quadratic in the gait coefficient once view, shape and pose are fixed, so the best
point has a closed form, and ``sigma`` cancels: the extension has no constant of its own.
"""

from __future__ import annotations

import numpy as np
from dualgait.track.algorithm1 import PassTrace
from dualgait.track.appearance import AppearanceModel
from dualgait.track.frames import PreparedFrames


def mean_gait_weight(app: AppearanceModel, frames: PreparedFrames, trace: PassTrace) -> float:
    """The weight ``w`` in [0, 1] of the walk's gait against the training gaits' mean.

    Each used frame t is scored by Eq. 13 at its tracked pose, view and shape for the visual gait
    coefficient ``g_t(w) = m + w (g_t - m)``: ``g_t`` at the frame's gait estimate (Eq. 9), ``m``
    the training gaits' mean. With ``q_t`` the core's (r_g, r_d) map at the frame's view, shape
    and pose, and ``u_t = q_t B^T y_t``, the summed log-likelihood is maximal at
    ``w = sum d_t . (u_t - q_t q_t^T m) / sum d_t . q_t q_t^T d_t`` (``d_t = g_t - m``),
    clipped to [0, 1]: the mean gait at 0, the tracked gait at 1, never beyond it. A walk
    without a used frame, or whose gait is the mean's, keeps its tracked gait (1).

    ``g_t`` is each frame's point estimate; the kinematics the weight is applied to
    (:func:`track.tracker.smoothed_kinematic_gait`) are the posterior mean of the gait samples
    around the frame, already drawn a little inside the manifold where the samples spread.
    """
    mean = app.model.vggm.gait_coefs_.mean(axis=0)
    num = den = 0.0
    for t in range(len(frames.valid)):
        y_basis = frames.projection(t)
        if y_basis is None:
            continue
        q = app.given_view_shape_phase(app.view_coef(trace.view[t]), app.shape_coef(trace.shape[t]),
                                       trace.phase[t])
        d = app.gait_coef(trace.gait[t]) - mean
        qd = d @ q  # q_t^T d_t
        num += float(qd @ (y_basis - mean @ q))
        den += float(qd @ qd)
    if not den > 0:
        return 1.0
    return float(np.clip(num / den, 0.0, 1.0))


def shrunk_gait(mean: np.ndarray, kappa: np.ndarray, weight: float) -> np.ndarray:
    """Kinematic gait coefficients (F, k) ``mean + weight (kappa - mean)``, the step from the training
    gaits' mean (k,) that :func:`mean_gait_weight` took in the visual space. Both spaces are linear
    in their gait coefficient and fitted to the same training gaits, so the two steps agree at the
    ends (the mean training gait, the tracked gait); in between, where the manifolds' knots and the
    RBF map between them differ, the same weight is an approximation. The result is off the
    kinematic manifold, so the lower error bound (which searches the manifold) does not bound it.
    Computed as ``kappa + (1 - weight) (mean - kappa)``: weight 1 gives ``kappa`` bit for bit."""
    kappa = np.asarray(kappa)
    return kappa + (1.0 - weight) * (mean - kappa)
