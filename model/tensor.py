"""Tensor algebra for the decompositions: unfoldings, mode products and HOSVD.

The conventions are tensorly's: the mode-``m`` product ``tensor x_m M`` takes a
matrix ``M`` of shape (new, shape[m]) and replaces mode ``m`` by ``new``; a
vector of shape (shape[m],) contracts mode ``m`` away.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


def unfold(tensor: np.ndarray, mode: int) -> np.ndarray:
    """Mode-``mode`` unfolding: (shape[mode], product of the other dimensions)."""
    return np.moveaxis(tensor, mode, 0).reshape(tensor.shape[mode], -1)


def multi_mode_dot(tensor: np.ndarray, factors: Sequence[np.ndarray], modes: Sequence[int] | None = None,
                   skip: int | None = None, transpose: bool = False) -> np.ndarray:
    """``tensor x_m1 factors[0] x_m2 factors[1] ...``, in increasing mode order.

    ``modes`` (default ``0, 1, ...``) are the distinct modes of ``tensor`` the
    factors act on; ``skip`` leaves out ``factors[skip]``; ``transpose`` uses
    each matrix transposed (shape (shape[m], new), as HOSVD factors are).
    A matrix factor replaces its mode, a vector contracts it away (later modes
    keep their numbering in ``tensor``). Sizes are checked before any product,
    and a mismatch names the factor and the mode.
    """
    tensor = np.asarray(tensor)
    modes = list(range(len(factors))) if modes is None else [int(m) for m in modes]
    if len(modes) != len(factors):
        raise ValueError(f"{len(factors)} factors but {len(modes)} modes")
    if len(set(modes)) != len(modes):
        raise ValueError(f"modes must be distinct, got {modes}")
    if skip is not None and not 0 <= skip < len(factors):
        raise ValueError(f"skip must index one of the {len(factors)} factors, got {skip}")
    plan = []
    for i, (factor, mode) in enumerate(zip(factors, modes)):
        if i == skip:
            continue
        if not 0 <= mode < tensor.ndim:
            raise ValueError(f"mode {mode} (factor {i}) is out of range for a {tensor.ndim}-way tensor")
        factor = np.asarray(factor)
        if factor.ndim == 2 and transpose:
            factor = factor.T
        if factor.ndim not in (1, 2):
            raise ValueError(f"factor {i} for mode {mode} must be a matrix or a vector, "
                             f"not {factor.ndim}-D")
        if factor.shape[-1] != tensor.shape[mode]:
            what = ("rows" if transpose else "columns") if factor.ndim == 2 else "entries"
            raise ValueError(f"factor {i} for mode {mode} has {factor.shape[-1]} {what}, "
                             f"the tensor's mode {mode} has size {tensor.shape[mode]}")
        plan.append((mode, factor))
    out, removed = tensor, 0
    for mode, factor in sorted(plan, key=lambda p: p[0]):
        m = mode - removed  # where the mode now stands, after vectors removed earlier modes
        if factor.ndim == 1:
            out = np.tensordot(factor, out, axes=(0, m))
            removed += 1
        else:
            out = np.moveaxis(np.tensordot(factor, np.moveaxis(out, m, 0), axes=(1, 0)), 0, m)
    return out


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


@dataclass(frozen=True, eq=False)
class Tucker:
    """A truncated HOSVD: ``core x_m factors[m]`` over the decomposed modes approximates the tensor.

    ``singular_values[m]`` are the kept singular values of mode ``modes[m]``.
    """

    core: np.ndarray
    factors: list[np.ndarray]
    singular_values: list[np.ndarray]
    modes: tuple[int, ...]

    def reconstruct(self) -> np.ndarray:
        """The tensor back from the core and the factors."""
        return multi_mode_dot(self.core, self.factors, self.modes)


def hosvd(tensor: np.ndarray, modes: Sequence[int] | None = None,
          ranks: Sequence[int | None] | None = None, *, rtol: float | None = None,
          scaled: bool = False, dtype: np.dtype | type | None = None) -> Tucker:
    """Truncated higher-order SVD (De Lathauwer et al. 2000) over ``modes`` (default all).

    Each mode's factor comes from the left singular vectors ``U`` of the
    tensor's unfolding, cut to ``ranks[m]`` (None keeps all) and to singular
    values above ``rtol`` times the largest (None keeps every one). With
    ``scaled`` the factors are ``U S`` (so distances between their rows are the
    Frobenius distances between the tensor's slices, which KGGM and VGGM need)
    and the core is the tensor times each ``(U / S)^T``; otherwise the factors
    are ``U`` and the core the tensor times each ``U^T``. ``dtype`` is the type
    the core is contracted in (default: the tensor's); the factors stay float64.
    """
    tensor = np.asarray(tensor)
    modes = tuple(range(tensor.ndim)) if modes is None else tuple(int(m) for m in modes)
    ranks = (None,) * len(modes) if ranks is None else tuple(ranks)
    if len(ranks) != len(modes):
        raise ValueError(f"{len(ranks)} ranks for {len(modes)} modes")
    for mode, rank in zip(modes, ranks):
        if not 0 <= mode < tensor.ndim:
            raise ValueError(f"mode {mode} is out of range for a {tensor.ndim}-way tensor")
        if rank is not None and rank < 1:
            raise ValueError(f"the rank of mode {mode} must be >= 1 or None, got {rank}")
    factors, projections, spectra = [], [], []
    for mode, rank in zip(modes, ranks):
        u, s = left_singular(unfold(tensor, mode))
        r = u.shape[1] if rank is None else min(rank, u.shape[1])
        u, s = u[:, :r], s[:r]
        if rtol is not None:
            keep = s > s[0] * rtol
            u, s = u[:, keep], s[keep]
        if scaled:
            if not (s > 0).all():
                raise ValueError(f"mode {mode} has zero singular values; give rtol to drop them")
            factors.append(u * s)
            projection = u / s
        else:
            factors.append(u)
            projection = u
        projections.append(projection if dtype is None else projection.astype(dtype))
        spectra.append(s)
    core = multi_mode_dot(tensor, projections, modes, transpose=True)
    return Tucker(core, factors, spectra, modes)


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
