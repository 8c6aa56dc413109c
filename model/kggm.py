"""KGGM, the kinematic gait generative model (Section IV-A, Eq. 1-3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.model.kernels import rbf_pose_kernel
from dualgait.model.tensor import hosvd
from dualgait.render.motion.bvh import Skeleton
from dualgait.render.motion.fk import chain_transforms
from dualgait.render.motion.kinematics import decode_rotations, encode_rotations, mean_rotations


def fit_gait_mappings(Z: np.ndarray, psi: np.ndarray, reg: float) -> np.ndarray:
    """Eq. 1: per gait, ``B^i`` (k, L) with ``z^(i,q) = B^i psi(p_q)``, by ridge least squares.

    ``Z`` is (G, N, k), ``psi`` (N, L); ``reg`` is relative to the mean
    eigenvalue of ``psi^T psi``.
    """
    gram = psi.T @ psi
    lam = reg * np.trace(gram) / gram.shape[0]
    solve = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), psi.T)  # (L, N)
    return np.einsum("ln,gnk->gkl", solve, Z)


class KGGM:
    """Kinematic gait generative model: gait x pose, by RBF mapping and a gait-mode SVD.

    Parameters
    ----------
    n_centers : int
        Number L of Gaussian kernels on the pose circle (Eq. 2).
    width : float, optional
        Kernel sigma; default :func:`model.kernels.default_width`.
    reg : float
        Ridge strength of the per-gait fits (Eq. 1).
    gait_rank : int, optional
        Dimensions kept in the gait space (default: all, one per gait).

    Attributes
    ----------
    mappings_ : ndarray of shape (n_gaits, k, L)
        The ``B^i`` of Eq. 1.
    gait_coefs_ : ndarray of shape (n_gaits, r)
        ``kappa^i``: rows of U S from the SVD of the gait-mode unfolding, so
        their Euclidean distances are the Frobenius distances between the B^i
        (the paper's orthonormal rows are all sqrt(2) apart, which is why it
        drops dimensions; scaling by S keeps every dimension meaningful).
    core_ : ndarray of shape (r, k, L)
        ``A`` of Eq. 3.
    """

    def __init__(self, n_centers: int = 10, *, width: float | None = None, reg: float = 1e-6,
                 gait_rank: int | None = None):
        self.n_centers = n_centers
        self.width = width
        self.reg = reg
        self.gait_rank = gait_rank

    def fit(self, Z: np.ndarray, phases: np.ndarray) -> "KGGM":
        """Learn from kinematics ``Z`` (n_gaits, n_poses, k) at pose ``phases`` (n_poses,)."""
        Z = np.asarray(Z, dtype=float)
        if Z.ndim != 3 or Z.shape[1] != len(phases):
            raise ValueError(f"Z of shape {Z.shape} does not match {len(phases)} phases")
        psi = rbf_pose_kernel(phases, self.n_centers, self.width)
        self.mappings_ = fit_gait_mappings(Z, psi, self.reg)
        tucker = hosvd(self.mappings_, modes=(0,), ranks=(self.gait_rank,), rtol=1e-10, scaled=True)
        self.gait_coefs_, self.core_ = tucker.factors[0], tucker.core
        self.singular_values_ = tucker.singular_values[0]
        return self

    def synthesize(self, kappa: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Eq. 3: ``z = A x1 kappa x2 psi(p)`` for gait coefficients (r,) or (..., r) and phases."""
        _check_fitted(self, "core_")
        kappa = np.asarray(kappa, dtype=float)
        if kappa.shape[-1] != self.core_.shape[0]:
            raise ValueError(f"kappa has {kappa.shape[-1]} dimensions, the model {self.core_.shape[0]}")
        psi = rbf_pose_kernel(phase, self.n_centers, self.width)  # (..., L)
        # numpy's own sum-of-products loops, not BLAS: the same bits with any number of threads
        # (a Ray worker's one and a laptop's several)
        mapping = np.einsum("r,rkl->kl" if kappa.ndim == 1 else "...r,rkl->...kl", kappa, self.core_)
        if kappa.ndim == 1:
            return np.einsum("...l,kl->...k", psi, mapping)
        return np.einsum("...kl,...l->...k", mapping, psi)


def _check_fitted(model, attribute: str) -> None:
    if not hasattr(model, attribute):
        raise RuntimeError(f"{type(model).__name__} is not fitted yet; call fit first")


@dataclass(eq=False)
class KinematicSpace:
    """How joint rotations become KGGM's vectors z and back (rotation vectors about a reference).

    ``reference`` (J, 3, 3) is each joint's mean rotation over the training set;
    ``skeleton`` is the training layout with the median bone offsets (file
    units) and ``unit_m`` metres per unit.
    """

    skeleton: Skeleton
    reference: np.ndarray
    unit_m: float
    form: str = "rotvec"

    @classmethod
    def from_rotations(cls, rotations: np.ndarray, skeleton: Skeleton, unit_m: float) -> "KinematicSpace":
        """Fit the reference to training rotations (G, N, J, 3, 3)."""
        ref = mean_rotations(rotations.reshape(-1, *rotations.shape[-3:]))
        return cls(skeleton, ref, unit_m)

    def encode(self, rotations: np.ndarray) -> np.ndarray:
        """(..., N, J, 3, 3) local rotations -> (..., N, k)."""
        flat = rotations.reshape(-1, *rotations.shape[-3:])
        z = encode_rotations(flat, self.skeleton, self.form, self.reference)
        return z.reshape(rotations.shape[:-3] + (z.shape[-1],))

    def decode(self, z: np.ndarray) -> np.ndarray:
        """(..., k) -> local rotations (..., J, 3, 3)."""
        flat = z.reshape(-1, z.shape[-1])
        rot = decode_rotations(flat, self.skeleton, self.form, self.reference)
        return rot.reshape(z.shape[:-1] + rot.shape[-3:])

    def positions(self, z: np.ndarray) -> np.ndarray:
        """Hip-relative joint positions (..., J, 3) in metres of ``z`` on the training skeleton."""
        return self.joint_positions(self.decode(z))

    def joint_positions(self, rotations: np.ndarray, offsets_m: np.ndarray | None = None) -> np.ndarray:
        """Hip-relative joint positions (..., J, 3) of local rotations on offsets in metres
        (default: the training skeleton's)."""
        flat = rotations.reshape(-1, *rotations.shape[-3:])
        off = self.skeleton.offsets * self.unit_m if offsets_m is None else offsets_m
        trans = np.broadcast_to(off, (flat.shape[0],) + off.shape).copy()
        trans[:, self.skeleton.parents < 0] = 0.0
        _, pos = chain_transforms(self.skeleton, flat, trans)
        return pos.reshape(rotations.shape[:-2] + (3,))
