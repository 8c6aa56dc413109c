"""The map between the two gait manifolds (Section V-C, Eq. 10-11)."""

from __future__ import annotations

import numpy as np
from dualgait.model.kggm import _check_fitted
from dualgait.model.manifold import ClosedCurve


class RBFGaitMap:
    """Eq. 10: ``kappa = F(nu) = sum_j w_j zeta(nu - c_j)`` with Gaussian ``zeta``.

    The centres ``c_j`` are the training visual gait coefficients; the width
    defaults to the median distance between them; the weights solve a ridge
    system so that F maps each training nu^i close to its kappa^i.

    Attributes
    ----------
    centers_ : ndarray of shape (J, r_nu)
    weights_ : ndarray of shape (J, r_kappa)
    width_ : float
    """

    def __init__(self, *, width: float | None = None, reg: float = 1e-8):
        self.width = width
        self.reg = reg

    def _kernel(self, nu: np.ndarray) -> np.ndarray:
        d2 = ((np.asarray(nu)[..., None, :] - self.centers_) ** 2).sum(axis=-1)
        return np.exp(-d2 / (2 * self.width_ ** 2))

    def fit(self, nu: np.ndarray, kappa: np.ndarray) -> "RBFGaitMap":
        self.centers_ = np.asarray(nu, dtype=float)
        d = np.linalg.norm(self.centers_[:, None] - self.centers_[None], axis=-1)
        self.width_ = float(self.width or np.median(d[np.triu_indices(len(d), 1)]))
        k = self._kernel(self.centers_)
        self.weights_ = np.linalg.solve(k + self.reg * np.eye(len(k)), kappa)
        return self

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The learned attributes as named arrays (the hyper-parameters stay in the constructor)."""
        _check_fitted(self, "weights_")
        return {"centers": self.centers_, "weights": self.weights_, "width": np.array(self.width_)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], *, width: float | None = None,
                    reg: float = 1e-8) -> "RBFGaitMap":
        """The fitted map :meth:`to_arrays` gave (nothing refitted)."""
        gait_map = cls(width=width, reg=reg)
        gait_map.centers_, gait_map.weights_ = arrays["centers"], arrays["weights"]
        gait_map.width_ = float(arrays["width"])
        return gait_map

    def __call__(self, nu: np.ndarray) -> np.ndarray:
        _check_fitted(self, "weights_")
        return self._kernel(nu) @ self.weights_


def project_to_manifold(kappa: np.ndarray, manifold: ClosedCurve) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 11: the nearest point of the kinematic manifold, and its angle."""
    angle = manifold.project(kappa)
    return manifold(angle), angle
