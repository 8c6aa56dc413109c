"""The observation model (Eq. 13) arranged for speed: VGGM contracted one variable at a time.

Algorithm 1 updates one latent variable with the others fixed, so each
step contracts the VGGM core with the fixed variables once and scores every
sample of the free one in the pixel basis ``B`` of the model:
``||y - B c||^2 = ||y||^2 - 2 (B^T y) . c + ||c||^2``. Pose and view share a
likelihood table over a (view, phase) grid, read by interpolation; the
gait, a 1-D table over the gait angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.model.dual import DualGaitModel
from dualgait.model.kernels import rbf_pose_kernel
from dualgait.model.tensor import multi_mode_dot
from dualgait.render.silhouette import WINDOW
from dualgait.track.circular import TAU
from dualgait.track.settings import TrackerSettings


@dataclass(frozen=True, eq=False)
class Appearance:
    """One observed appearance: the signed distance image ``y`` (d,) and what scoring needs."""

    y: np.ndarray
    y_basis: np.ndarray  # B^T y
    y_norm2: float


def observation_loglik(obs: Appearance, c: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. 13: ``log p(y | x) = -MSE(y, B c) / (2 sigma^2)`` for coefficients c (..., r_d).

    MSE is the mean over the d pixels of the squared signed-distance
    difference (pixels^2), so ``sigma`` is in pixels of the normalized image.
    """
    d = obs.y.shape[0]
    sq = obs.y_norm2 - 2.0 * (c @ obs.y_basis) + np.einsum("...d,...d->...", c, c)
    return -np.maximum(sq, 0.0) / (d * 2.0 * sigma ** 2)


@dataclass(frozen=True, eq=False)
class CropGeometry:
    """Where training silhouettes have the hip: ``hip_ratio`` of the box height above its bottom,
    the box ``height_ratio`` of the stature, and per view the hip's horizontal offset from the
    upper body's centroid, in box heights (the upper body leans forward of the hip when seen
    from the side)."""

    hip_ratio: float
    height_ratio: float
    view_deg: np.ndarray
    offsets: np.ndarray

    def offset(self, view_deg: np.ndarray) -> np.ndarray:
        """The horizontal hip offset (box heights) at views in degrees, periodic interpolation."""
        return np.interp(np.mod(view_deg, 360.0), self.view_deg, self.offsets, period=360.0)


class AppearanceModel:
    """VGGM of a fitted model with its core laid out for coordinate-wise contraction.

    The core stays float32 (it is read once per contraction); what follows a
    contraction is float64, so results do not hang on float32 rounding that
    varies with memory alignment, and a seed gives the same track every time.
    Mode products are :func:`model.tensor.multi_mode_dot`, except in the three
    inner-loop contractions (:meth:`given_shape_gait`, :meth:`given_view_pose`,
    :meth:`shape_loglik`), which keep their own layouts (a pre-arranged core,
    two modes in one product, the tensor on the left of the product): mode by
    mode, the sums would run in another order, and a seed's track would change
    in its last bits.

    Parameters
    ----------
    model : DualGaitModel
    sigma : float
        Eq. 13's sigma, in pixels of the signed distance image.
    n_phase, n_view, n_gait : int
        Grid sizes of the likelihood tables over the pose circle, the view
        circle and the gait angle.
    """

    def __init__(self, model: DualGaitModel, sigma: float = TrackerSettings.sigma, n_phase: int = 72,
                 n_view: int = 72, n_gait: int = 360):
        v = model.vggm
        self.model, self.sigma = model, sigma
        rv, rs, rg, L, rd = v.core_.shape
        self.ranks = (rv, rs, rg, L, rd)
        core = np.ascontiguousarray(v.core_, dtype=np.float32)
        self._by_view = core.reshape(rv, -1)
        self._by_shape_gait = np.ascontiguousarray(core.transpose(1, 2, 0, 3, 4)).reshape(rs * rg, -1)
        self.basis = np.ascontiguousarray(v.pixel_basis_, dtype=np.float64)
        self.phase_grid = np.arange(n_phase) * TAU / n_phase
        self.view_grid = np.arange(n_view) * 360.0 / n_view
        self.gait_grid = np.arange(n_gait) * TAU / n_gait
        self.psi_grid = self.pose_features(self.phase_grid)
        self.view_table = model.view_manifold(self.view_grid)
        self.gait_table = model.visual_manifold(self.gait_grid)
        self.shape_prototypes = v.shape_coefs_.astype(np.float64)

    def pose_features(self, phase: np.ndarray) -> np.ndarray:
        """psi(p) of Eq. 2 (..., L)."""
        v = self.model.vggm
        return rbf_pose_kernel(phase, v.n_centers, v.width)

    def view_coef(self, view_deg: float) -> np.ndarray:
        return self.model.view_manifold(view_deg)

    def gait_coef(self, nu: float) -> np.ndarray:
        return self.model.visual_manifold(nu)

    def shape_coef(self, weights: np.ndarray) -> np.ndarray:
        return np.asarray(weights, float) @ self.shape_prototypes

    def observe(self, y: np.ndarray) -> Appearance:
        """Project an appearance (d,) onto the pixel basis."""
        y = np.asarray(y, np.float64).ravel()
        return Appearance(y, y @ self.basis, float(y @ y))

    def given_shape_gait(self, shape: np.ndarray, gait: np.ndarray) -> np.ndarray:
        """The (r_v, L, r_d) map of the core with shape and gait coefficients fixed."""
        rv, _, _, L, rd = self.ranks
        sg = np.outer(shape, gait).astype(np.float32).ravel()
        return (sg @ self._by_shape_gait).reshape(rv, L, rd).astype(np.float64)

    def given_view_pose(self, view: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """The (r_s, r_g, r_d) map of the core with view coefficient and pose features fixed."""
        _, rs, rg, L, rd = self.ranks
        m = (np.asarray(view, np.float32) @ self._by_view).reshape(rs * rg, L, rd)
        psi = np.asarray(psi, np.float32)
        return np.einsum("kld,l->kd", m, psi, optimize=True).reshape(rs, rg, rd).astype(np.float64)

    def pose_view_table(self, obs: Appearance, m: np.ndarray) -> np.ndarray:
        """Eq. 13 on the (view, phase) grid (n_view, n_phase) for a :meth:`given_shape_gait` map."""
        a = multi_mode_dot(m, [self.view_table])  # (n_view, L, r_d)
        h = a @ obs.y_basis  # (n_view, L)
        gram = a @ a.transpose(0, 2, 1)  # (n_view, L, L)
        psi = self.psi_grid
        norm2 = np.einsum("pl,tlm,pm->tp", psi, gram, psi, optimize=True)
        sq = obs.y_norm2 - 2.0 * h @ psi.T + norm2
        return -np.maximum(sq, 0.0) / (obs.y.shape[0] * 2.0 * self.sigma ** 2)

    def gait_loglik_table(self, obs: Appearance, q: np.ndarray, shape: np.ndarray) -> np.ndarray:
        """Eq. 13 over the gait grid (n_gait,) for a :meth:`given_view_pose` map and shape."""
        return observation_loglik(obs, self.gait_table @ multi_mode_dot(q, [shape]), self.sigma)

    def shape_loglik(self, obs: Appearance, q: np.ndarray, gait: np.ndarray,
                     weights: np.ndarray) -> np.ndarray:
        """Eq. 13 for shape weight samples (n, S), given a :meth:`given_view_pose` map and gait."""
        qs = np.tensordot(q, gait, axes=(1, 0))  # (r_s, r_d)
        return observation_loglik(obs, self.shape_coef(weights) @ qs, self.sigma)

    def geometry(self, n_views: int = 12, n_phases: int = 8) -> CropGeometry:
        """How training framed a person, read off the model's own appearances.

        Positive signed distance is the silhouette; measured at the mean
        shape, every fourth training gait, ``n_views`` views and ``n_phases``
        poses, with the same definitions :func:`track.globalmotion.measure`
        uses on observed silhouettes.
        """
        h, _ = self.model.appearance_shape
        view_deg = np.arange(n_views) * 360.0 / n_views
        views = self.model.view_manifold(view_deg)
        psi = self.pose_features(np.arange(n_phases) * TAU / n_phases)
        shape = self.shape_coef(np.full(len(self.shape_prototypes), 1.0 / len(self.shape_prototypes)))
        ratios, offsets = [], []
        for nu in self.model.visual_manifold.knots[::4]:
            a = multi_mode_dot(self.given_shape_gait(shape, self.gait_coef(nu)), [views])
            inside = ((psi @ a) @ self.basis.T).reshape(n_views * n_phases, h, -1) > 0
            rows = inside.any(axis=2)
            top = rows.argmax(axis=1)
            bottom = h - rows[:, ::-1].argmax(axis=1)
            box = np.maximum(bottom - top, 1)
            upper = inside & (np.arange(h)[None, :, None] <= (top + box // 2)[:, None, None])
            cols = np.arange(inside.shape[2]) + 0.5
            centroid = (upper.sum(axis=1) @ cols) / np.maximum(upper.sum(axis=(1, 2)), 1)
            ok = rows.any(axis=1)
            ratios.append(np.stack([(bottom - h / 2) / box, box * WINDOW / h], 1)[ok])
            offsets.append(np.where(ok, (inside.shape[2] / 2 - centroid) / box, np.nan).reshape(
                n_views, n_phases))
        hip_ratio, height_ratio = np.concatenate(ratios).mean(axis=0)
        return CropGeometry(float(hip_ratio), float(height_ratio), view_deg,
                            np.nanmean(np.concatenate(offsets, axis=1), axis=1))

    def synthesize(self, phase: float, view_deg: float, weights: np.ndarray, nu: float) -> np.ndarray:
        """The model's appearance (d,) at a state, for plots and checks."""
        m = self.given_shape_gait(self.shape_coef(weights), self.gait_coef(nu))
        c = multi_mode_dot(m, [self.view_coef(view_deg)]).T @ self.pose_features(phase)
        return self.basis @ c
