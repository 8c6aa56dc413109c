"""Tensor algebra for the decompositions: mode products, unfoldings and HOSVD."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def unfold(tensor: np.ndarray, mode: int) -> np.ndarray:
    """Mode-``mode`` unfolding: (shape[mode], product of the other dimensions)."""
    return np.moveaxis(tensor, mode, 0).reshape(tensor.shape[mode], -1)


def mode_dot(tensor: np.ndarray, matrix: np.ndarray, mode: int) -> np.ndarray:
    """The mode-``mode`` product ``tensor x_mode matrix`` (matrix is (new, shape[mode]))."""
    moved = np.moveaxis(tensor, mode, 0)
    out = np.tensordot(matrix, moved, axes=(1, 0))
    return np.moveaxis(out, 0, mode)


def left_singular(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left singular vectors and singular values of a wide matrix, via its small Gram matrix.

    For an (n, m) unfolding with n << m (gaits, views, shapes against pixels
    times kernels) this costs O(n^2 m) instead of a full SVD.
    """
    gram = matrix.astype(np.float64) @ matrix.T.astype(np.float64)
    vals, vecs = np.linalg.eigh(gram)
    order = np.argsort(vals)[::-1]
    vals, vecs = np.clip(vals[order], 0, None), vecs[:, order]
    return vecs, np.sqrt(vals)


def hosvd(tensor: np.ndarray, modes: Sequence[int], ranks: Sequence[int | None]
          ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Truncated higher-order SVD (De Lathauwer et al. 2000) over the given modes.

    Returns the core (``tensor`` multiplied by each factor's transpose), the
    orthonormal factors (shape[m], r_m) and the singular values of each mode.
    """
    core, factors, spectra = tensor, [], []
    for mode, rank in zip(modes, ranks):
        u, s = left_singular(unfold(tensor, mode))
        r = u.shape[1] if rank is None else min(rank, u.shape[1])
        factors.append(u[:, :r])
        spectra.append(s)
        core = mode_dot(core, u[:, :r].T, mode)
    return core, factors, spectra


def randomized_left_singular(matrix: np.ndarray, rank: int, rng: np.random.Generator,
                             oversample: int = 20, power: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """The leading ``rank`` left singular vectors and values (Halko et al. 2011).

    For a tall unfolding (pixels against everything else) whose Gram matrix
    would be too large; ``power`` subspace iterations sharpen the spectrum.
    """
    x = matrix.astype(np.float32, copy=False)
    k = min(rank + oversample, min(x.shape))
    q, _ = np.linalg.qr(x @ rng.standard_normal((x.shape[1], k)).astype(np.float32))
    for _ in range(power):
        q, _ = np.linalg.qr(x @ (x.T @ q))
    u, s, _ = np.linalg.svd(q.T @ x, full_matrices=False)
    return (q @ u)[:, :rank].astype(np.float64), s[:rank].astype(np.float64)
