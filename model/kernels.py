"""The pose manifold: a unit circle with N_p poses, and Gaussian RBF kernels on it (Eq. 2)."""

from __future__ import annotations

import numpy as np


def pose_points(phases: np.ndarray) -> np.ndarray:
    """Points on the unit circle (..., 2) for gait phases in radians."""
    phases = np.asarray(phases, dtype=float)
    return np.stack([np.cos(phases), np.sin(phases)], axis=-1)


def default_width(n_centers: int) -> float:
    """Kernel width (sigma, in chord length) matched to the spacing of ``n_centers`` centres.

    Sigma equal to the chord between neighbouring centres makes neighbouring
    kernels overlap enough for smooth interpolation without flattening it.
    """
    return 2 * np.sin(np.pi / n_centers)


def rbf_pose_kernel(phases: np.ndarray, n_centers: int, width: float | None = None) -> np.ndarray:
    """psi(p) of Eq. 2: Gaussian RBFs (..., L) of the circle points, L centres evenly spaced.

    ``phi(p, c) = exp(-|p - c|^2 / (2 sigma^2))`` with the centres
    ``c_l = p(2 pi l / L)``; ``width`` is sigma (default :func:`default_width`).
    """
    sigma = default_width(n_centers) if width is None else width
    p = pose_points(phases)
    c = pose_points(2 * np.pi * np.arange(n_centers) / n_centers)
    d2 = np.sum((p[..., None, :] - c) ** 2, axis=-1)
    return np.exp(-d2 / (2 * sigma ** 2))
