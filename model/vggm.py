"""VGGM, the visual gait generative model (Section IV-B, Eq. 4)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from dualgait.model.kernels import rbf_pose_kernel
from dualgait.model.kggm import _check_fitted
from dualgait.model.tensor import hosvd, multi_mode_dot, randomized_left_singular


class VGGM:
    """Visual gait generative model: view x shape x gait x pose over appearances (Eq. 4).

    Each (view, shape, gait) appearance sequence is mapped from the pose
    circle by Gaussian RBFs (as Eq. 1), then the mappings are decomposed by
    HOSVD over the view, shape and gait modes.

    Parameters
    ----------
    n_centers : int
        Number of kernels on the pose circle.
    width : float, optional
        Kernel sigma (default :func:`model.kernels.default_width`).
    reg : float
        Ridge strength of the RBF fits.
    ranks : (int or None, int or None, int or None)
        Kept dimensions of the view, shape and gait modes (None keeps all).
    pixel_rank : int or None
        Dimensions kept of the appearance (pixel) mode: appearances are
        synthesized as ``pixel_basis_ @ c`` and compared in that basis.
    random_state : int or None
        Seed of the randomized SVD of the pixel mode.

    Attributes
    ----------
    view_coefs_ : ndarray of shape (n_views, r_v)
    shape_coefs_ : ndarray of shape (n_shapes, r_s)
    gait_coefs_ : ndarray of shape (n_gaits, r_g)
        Rows of U S of each mode (see :class:`model.kggm.KGGM` for why S).
    pixel_basis_ : ndarray of shape (d, r_d)
        Orthonormal basis of the appearance mode.
    core_ : ndarray of shape (r_v, r_s, r_g, L, r_d)
        ``C`` of Eq. 4 in the pixel basis, float32.
    """

    def __init__(self, n_centers: int = 20, *, width: float | None = None, reg: float = 1e-6,
                 ranks: Sequence[int | None] = (None, None, None), pixel_rank: int | None = 500,
                 random_state: int | None = 0):
        self.n_centers = n_centers
        self.width = width
        self.reg = reg
        self.ranks = tuple(ranks)
        self.pixel_rank = pixel_rank
        self.random_state = random_state

    def fit(self, Y: np.ndarray, phases: np.ndarray) -> "VGGM":
        """Learn from appearances ``Y`` (n_views, n_shapes, n_gaits, n_poses, d)."""
        if Y.ndim != 5 or Y.shape[3] != len(phases):
            raise ValueError(f"Y of shape {Y.shape} does not match {len(phases)} phases")
        psi = rbf_pose_kernel(phases, self.n_centers, self.width)
        gram = psi.T @ psi
        lam = self.reg * np.trace(gram) / gram.shape[0]
        solve = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), psi.T).astype(np.float32)
        D = np.einsum("ln,vsgnd->vsgld", solve, Y.astype(np.float32, copy=False), optimize=True)
        d = D.shape[-1]
        if self.pixel_rank is None or self.pixel_rank >= d:
            self.pixel_basis_ = np.eye(d, dtype=np.float32)
        else:
            rng = np.random.default_rng(self.random_state)
            basis = randomized_left_singular(D.reshape(-1, d).T, self.pixel_rank, rng, power=1)[0]
            self.pixel_basis_ = basis.astype(np.float32)
            D = D @ self.pixel_basis_  # (V, S, G, L, r_d)
        tucker = hosvd(D, modes=(0, 1, 2), ranks=self.ranks, rtol=1e-8, scaled=True, dtype=np.float32)
        self.view_coefs_, self.shape_coefs_, self.gait_coefs_ = tucker.factors
        self.core_ = tucker.core.astype(np.float32)
        return self

    def mapping(self, view: np.ndarray, shape: np.ndarray, gait: np.ndarray) -> np.ndarray:
        """The (L, d) pose-to-appearance mapping of one view, shape and gait coefficient."""
        _check_fitted(self, "core_")
        coefs = [np.asarray(c, np.float32) for c in (view, shape, gait)]
        return multi_mode_dot(self.core_, coefs, modes=(0, 1, 2))

    def synthesize_reduced(self, view: np.ndarray, shape: np.ndarray, gait: np.ndarray,
                           phase: float | np.ndarray) -> np.ndarray:
        """Eq. 4 in the pixel basis: coefficients (..., r_d) of the appearance."""
        psi = rbf_pose_kernel(np.asarray(phase), self.n_centers, self.width).astype(np.float32)
        return psi @ self.mapping(view, shape, gait)

    def synthesize(self, view: np.ndarray, shape: np.ndarray, gait: np.ndarray,
                   phase: float | np.ndarray) -> np.ndarray:
        """Eq. 4: ``y = C x1 v x2 s x3 nu x4 phi(p)``, appearances (..., d) at ``phase``."""
        return self.synthesize_reduced(view, shape, gait, phase) @ self.pixel_basis_.T
