"""Segmental jump-diffusion MCMC for the gait angle (Section VI-B, Eq. 15-20, Algorithm 2).

The gait angle nu lives on the visual gait manifold (an angle in [0, 2 pi)).
*Jumps* draw from R Gaussian modes along it, and are likely only near a
contact pose (Eq. 15); *diffusion* explores around the current sample with
an annealed variance. After each frame the mode the estimate belongs to
moves towards it and narrows (Algorithm 2, lines 21-23).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from dualgait.track.circular import TAU, angle_diff, circular_mean, circular_std, wrap, wrapped_normal_logpdf

CONTACT_PHASES = (0.0, np.pi)  # left and right heel strike: the double-support poses


def segmental_probability(phase: float, sigma_p: float, beta: float = 1.0,
                          contacts: tuple[float, ...] = CONTACT_PHASES) -> float:
    """Eq. 15: ``P_seg = beta exp(-tau_p^2 / (2 sigma_p^2))``, tau_p the arc to the nearest contact pose."""
    tau = np.min(np.abs(angle_diff(phase, np.asarray(contacts))))
    return float(beta * np.exp(-tau ** 2 / (2 * sigma_p ** 2)))


@dataclass
class GaitModes:
    """Eq. 16: R modes (mu_r, delta_r) along the angular gait manifold (radians)."""

    mu: np.ndarray
    delta: np.ndarray
    visits: np.ndarray  # frames whose estimate each mode took (line 21)

    @classmethod
    def uniform(cls, n_modes: int, delta: float | None = None) -> "GaitModes":
        """Modes spread evenly around the manifold, wide enough to cover it."""
        mu = np.arange(n_modes) * TAU / n_modes
        return cls(mu, np.full(n_modes, TAU / n_modes if delta is None else delta), np.zeros(n_modes, int))

    def copy(self) -> "GaitModes":
        return GaitModes(self.mu.copy(), self.delta.copy(), self.visits.copy())

    def learned(self) -> "GaitModes":
        """The modes that took at least one estimate (all, if none did): what alg4 jumps among."""
        keep = self.visits > 0 if self.visits.any() else np.ones(len(self.mu), bool)
        return GaitModes(self.mu[keep].copy(), self.delta[keep].copy(), self.visits[keep].copy())

    def most_likely(self, nu: float) -> int:
        """Algorithm 2, line 21: the mode of maximum likelihood for ``nu``."""
        return int(np.argmax(wrapped_normal_logpdf(nu, self.mu, self.delta)))

    def update(self, mode: int, nu_hat: float, t: int, c: float, delta_min: float) -> None:
        """Algorithm 2, line 22: the mean halfway to the estimate, the spread annealed.

        The listing's ``delta <- delta^(1/(c t))`` is read with delta in degrees
        (so the power shrinks it towards 1 deg); the exponent is capped at 1
        and delta kept above ``delta_min`` (radians) so diffusion stays alive.
        """
        self.mu[mode] = wrap(self.mu[mode] + 0.5 * angle_diff(nu_hat, self.mu[mode]))
        self.visits[mode] += 1
        power = min(1.0, 1.0 / (c * max(t, 1)))
        self.delta[mode] = max(delta_min, np.radians(np.degrees(self.delta[mode]) ** power))


def jump_proposal(modes: GaitModes, rng: np.random.Generator) -> tuple[float, int]:
    """Eq. 17: a mode m* with probability 1/R, then nu* ~ N(mu_m*, delta_m*^2)."""
    m = int(rng.integers(len(modes.mu)))
    return (float(modes.mu[m]) + float(modes.delta[m]) * rng.standard_normal()) % TAU, m


def jump_log_acceptance(logpost_new: float, logpost_old: float, nu_old: float, m_old: int,
                        nu_new: float, m_new: int, modes: GaitModes) -> float:
    """Eq. 18: log of the jump acceptance ratio (before the min with 1)."""
    return (logpost_new + wrapped_normal_logpdf(nu_old, float(modes.mu[m_old]), float(modes.delta[m_old]))
            - logpost_old - wrapped_normal_logpdf(nu_new, float(modes.mu[m_new]), float(modes.delta[m_new])))


def diffusion_proposal(nu: float, delta_d: float, rng: np.random.Generator) -> float:
    """Eq. 19: nu* ~ N(nu, delta_d^2)."""
    return (nu + delta_d * rng.standard_normal()) % TAU


def diffusion_log_acceptance(logpost_new: float, logpost_old: float) -> float:
    """Eq. 20: the proposal is symmetric, so the ratio is that of the posteriors."""
    return logpost_new - logpost_old


@dataclass(frozen=True)
class SJDSettings:
    """Algorithm 2's constants: burn-in B, thinning M, N kept samples, and the annealing."""

    burn_in: int = 20
    thinning: int = 2
    n_samples: int = 20
    sigma_p: float = 0.3  # Eq. 15, radians of pose
    beta: float = 1.0
    diffusion_decay: float = 0.9  # line 14: delta_d shrinks by this on an accepted diffusion
    delta_min: float = 0.02  # radians
    anneal_c: float = 0.05  # line 22's c


@dataclass
class SJDResult:
    samples: np.ndarray
    nu_hat: float
    spread: float
    mode: int
    delta_d: float
    proposed: list[float] = field(default_factory=list)  # every proposal, for Fig. 10(b)


def sjd_mcmc(nu0: float, m0: int, modes: GaitModes, logpost: Callable[[float], float], p_seg: float,
             delta_d: float, settings: SJDSettings, rng: np.random.Generator) -> SJDResult:
    """Algorithm 2, lines 1-20: Metropolis-Hastings with jumps (P_seg) and annealed diffusion."""
    nu, m, lp = float(nu0), m0, logpost(float(nu0))
    keep, proposed = [], []
    total = settings.burn_in + settings.thinning * settings.n_samples
    for i in range(1, total + 1):
        if p_seg >= rng.random():
            nu_new, m_new = jump_proposal(modes, rng)
            lp_new = logpost(nu_new)
            log_alpha = jump_log_acceptance(lp_new, lp, nu, m, nu_new, m_new, modes)
            diffusion = False
        else:
            nu_new, m_new = diffusion_proposal(nu, delta_d, rng), m
            lp_new = logpost(nu_new)
            log_alpha = diffusion_log_acceptance(lp_new, lp)
            diffusion = True
        proposed.append(nu_new)
        if math.isfinite(log_alpha) and math.log(max(rng.random(), 1e-300)) <= min(0.0, log_alpha):
            nu, m, lp = nu_new, m_new, lp_new
            if diffusion:
                delta_d = max(settings.delta_min, settings.diffusion_decay * delta_d)
        if i > settings.burn_in and (i - settings.burn_in) % settings.thinning == 0:
            keep.append(nu)
    samples = np.array(keep)
    return SJDResult(samples, circular_mean(samples), circular_std(samples), m, delta_d, proposed)
