"""Algorithm 1, line 6, "estimate gait": one small interface, three strategies.

- :class:`RandomWalkGait` (alg1): gait particles on a random walk, weighted and moved by MCMC;
- :class:`FixedGait` (alg2): the gait held at a given angle (alg1's estimate);
- :class:`SegmentalGait` (alg3, alg4): SJD-MCMC (Algorithm 2) over the gait evidence of the
  current half cycle, with modes learned online (alg3) or given (alg4).

A strategy keeps its own state (the gait estimate ``nu`` and its ``spread``, particles or
modes); the filter calls :meth:`start` once with the initial gait, :meth:`predict` after the
other variables' dynamics, :meth:`estimate` on an observed frame with the likelihood over the
gait grid, and :meth:`bridge` on a frame without one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
from dualgait.track.circular import (
    TAU,
    mode_estimate,
    normalized,
    periodic_lookup,
    systematic_resample,
    wrap,
    wrapped_normal_logpdf,
    wrapped_normal_logpdf_one,
)
from dualgait.track.dynamics import DynamicsNoise, predict_gait
from dualgait.track.settings import TrackerSettings
from dualgait.track.sjd import GaitModes, SJDSettings, segmental_probability, sjd_mcmc

GaitTable = Callable[[], np.ndarray]  # Eq. 13 over the gait grid, computed only when asked


@dataclass(frozen=True)
class GaitStep:
    """What one estimate proposed and kept (Fig. 10(b) and (c))."""

    proposed: np.ndarray
    accepted: np.ndarray


class GaitStrategy(Protocol):
    """How the gait is estimated; ``nu`` and ``spread`` are the current estimate (radians)."""

    nu: float
    spread: float
    modes: GaitModes | None

    def start(self, nu0: float, particles: np.ndarray) -> None:
        """Begin at the initial gait ``nu0`` (the best training gait) with initial ``particles``."""

    def predict(self, rng: np.random.Generator) -> None:
        """Algorithm 1 line 2 for the gait."""

    def estimate(self, table: GaitTable, phase: float, rng: np.random.Generator) -> GaitStep:
        """Algorithm 1 line 6, given the frame's gait likelihood and the pose estimate."""

    def bridge(self) -> None:
        """A frame without an observation."""


def _lookup(table: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """The gait table at gait angles ``nu`` (linear interpolation)."""
    return periodic_lookup(table, np.asarray(nu) * len(table) / TAU)


def _lookup_one(values: list[float], nu: float) -> float:
    """:func:`_lookup` of one angle in a table of plain floats (Algorithm 2's chain, a few times a
    move)."""
    c = nu * len(values) / TAU
    i = math.floor(c)
    f = c - i
    return (1.0 - f) * values[i % len(values)] + f * values[(i + 1) % len(values)]


class RandomWalkGait:
    """alg1's gait: particles on a random walk (Eq. 14), importance weights and MCMC moves."""

    modes = None

    def __init__(self, noise: DynamicsNoise, settings: TrackerSettings):
        self.noise, self.settings = noise, settings
        self.nu, self.spread = np.nan, np.nan

    def start(self, nu0: float, particles: np.ndarray) -> None:
        self.nu = float(nu0)
        self.particles, self.centres = particles, particles.copy()

    def predict(self, rng: np.random.Generator) -> None:
        self.centres = self.particles
        self.particles = predict_gait(self.particles, self.noise, rng)

    def estimate(self, table: GaitTable, phase: float, rng: np.random.Generator) -> GaitStep:
        noise, tab = self.noise.gait, table()
        lp = _lookup(tab, self.particles)
        idx = systematic_resample(normalized(lp), rng)
        self.particles, self.centres, lp = self.particles[idx], self.centres[idx], lp[idx]
        post = lp + wrapped_normal_logpdf(self.particles, self.centres, noise)
        proposed = []
        for _ in range(self.settings.mcmc_steps):
            prop = wrap(self.particles + noise * rng.standard_normal(len(lp)))
            proposed.append(prop)
            new = _lookup(tab, prop) + wrapped_normal_logpdf(prop, self.centres, noise)
            ok = np.log(rng.random(len(lp))) < new - post
            self.particles, post = np.where(ok, prop, self.particles), np.where(ok, new, post)
        centre = self.particles[int(np.argmax(post))]
        self.nu, self.spread = mode_estimate(self.particles, centre, self.settings.gait_mode_window)
        return GaitStep(np.concatenate(proposed) if proposed else np.empty(0), self.particles.copy())

    def bridge(self) -> None:
        pass


class FixedGait:
    """alg2's gait: held at ``nu``."""

    modes = None

    def __init__(self, nu: float):
        self.nu, self.spread = float(nu), 0.0

    def start(self, nu0: float, particles: np.ndarray) -> None:
        pass

    def predict(self, rng: np.random.Generator) -> None:
        pass

    def estimate(self, table: GaitTable, phase: float, rng: np.random.Generator) -> GaitStep:
        return GaitStep(np.empty(0), np.array([self.nu]))

    def bridge(self) -> None:
        pass


class SegmentalGait:
    """alg3/alg4's gait: SJD-MCMC (Algorithm 2) with the segmental prior (Eq. 15).

    The gait evidence of a half cycle adds up and fades at the contact poses
    (``gait_memory * (1 - P_seg)``), where the prior around the previous
    estimate opens too and the gait may jump to another mode.

    Parameters
    ----------
    modes : GaitModes
        The modes to start from (uniform for alg3; alg3's learned ones for alg4).
    learn : bool
        Update the modes with each estimate (Algorithm 2 line 22; alg3).
    """

    def __init__(self, modes: GaitModes, learn: bool, settings: TrackerSettings, sjd: SJDSettings,
                 n_grid: int):
        self.modes, self.learn, self.settings, self.sjd = modes, learn, settings, sjd
        self.evidence = np.zeros(n_grid)
        self.nu, self.spread = np.nan, np.nan
        self.n_estimates = 0

    def start(self, nu0: float, particles: np.ndarray) -> None:
        if not self.learn and self.modes.visits.any():  # offline: begin in the main mode
            nu0 = float(self.modes.mu[int(np.argmax(self.modes.visits))])
        self.nu = float(nu0)
        self.mode = self.modes.most_likely(self.nu)
        self.delta_d = float(self.modes.delta[self.mode])

    def predict(self, rng: np.random.Generator) -> None:
        pass

    def estimate(self, table: GaitTable, phase: float, rng: np.random.Generator) -> GaitStep:
        s, sjd, tab = self.settings, self.sjd, table()
        prev = self.nu
        p_seg = segmental_probability(phase, sjd.sigma_p, sjd.beta)
        self.evidence = s.gait_memory * (1 - p_seg) * self.evidence + tab
        spread = s.gait_prior / math.sqrt(max(1.0 - p_seg, s.min_contact_gap))  # opens at contacts
        evidence = self.evidence.tolist()

        def logpost(nu: float) -> float:
            return _lookup_one(evidence, nu) + wrapped_normal_logpdf_one(nu, prev, spread)

        res = sjd_mcmc(self.nu, self.mode, self.modes, logpost, p_seg, self.delta_d, sjd, rng)
        self.nu, self.spread = res.nu_hat, res.spread
        self.mode = self.modes.most_likely(self.nu)
        self.n_estimates += 1
        if self.learn:
            self.modes.update(self.mode, self.nu, self.n_estimates, sjd.anneal_c, sjd.delta_min)
        self.delta_d = float(self.modes.delta[self.mode])
        return GaitStep(np.array(res.proposed), res.samples)

    def bridge(self) -> None:
        self.spread = np.nan  # no gait samples on a bridged frame
