"""The tracker's settings: every constant of the filter, one documented field each, one default.

:class:`TrackerSettings` holds Algorithm 1's priors, initialization and estimates;
:class:`HipFilterSettings` the hip particle filter of the global motion (Section VII-A4).
The process noise of the latent variables is :class:`track.dynamics.DynamicsNoise` and
Algorithm 2's constants :class:`track.sjd.SJDSettings`. All are frozen: pass a new one
(``dataclasses.replace(TrackerSettings(), sigma=1.0)``) to change a value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.track.checks import check_at_least, check_integers, check_positive, check_share

DEFAULT_PARTICLES = 300  # pose-and-view particles of GaitTracker and `dualgait track`
DEFAULT_RESTARTS = 1  # independent runs of the tracker, the one with the most evidence kept (n_init)
DEFAULT_FPS = 30.0  # frame rate of mask stacks and folders that do not say theirs


@dataclass(frozen=True)
class TrackerSettings:
    """Algorithm 1's constants besides the particle count and the process noise."""

    sigma: float = 0.75
    """Eq. 13's sigma, in pixels of the signed distance image."""
    n_shape: int = 40
    """Shape samples (softmax logits over the training characters)."""
    n_gait: int = 60
    """Gait particles of the random-walk gait (alg1, alg2)."""
    mcmc_steps: int = 2
    """Metropolis-Hastings moves per variable and step of Algorithm 1."""
    n_modes: int = 4
    """R, the gait modes of SJD-MCMC (Eq. 16)."""
    gait_prior: float = 0.3
    """Spread (rad) of the gait prior around the previous estimate; it opens at contacts."""
    gait_memory: float = 0.97
    """How much of earlier frames' gait evidence SJD-MCMC keeps, times 1 - P_seg."""
    view_prior_deg: float = 10.0
    """With a calibrated camera, the spread of the view prior around the geometric view (live,
    widened by the walking direction's own: ``HipFilterSettings.direction_known_deg``)."""
    cycle_s: tuple[float, float] = (0.8, 1.6)
    """Gait-cycle durations (s) the initial pose speeds cover (adult walking)."""
    slowest_cycle_s: float = 2.5
    """The slowest cycle (s) the pose dynamics allow: the walker always moves forward."""
    phase_prior_floor: float = 1e-3
    """Added to the phase noise in the pose prior (rad), so a zero noise still has a density."""
    init_shape_logit: float = 0.3
    """Spread of the initial shape logits around the mean shape."""
    init_gait_spread: float = 0.3
    """Spread (rad) of the initial gait particles around the best training gait."""
    init_phase_spread: float = 0.3
    """Spread (rad) of the initial poses around a given rough pose (``init_phase``)."""
    init_view_spread_deg: float = 15.0
    """Spread of the initial views around a given rough view (``init_view_deg``)."""
    init_top_min: int = 8
    """Without a rough guess: at least this many best (view, phase) cells seed the particles..."""
    init_top_divisor: int = 20
    """...or one cell in this many of the table, whichever is more."""
    mode_window_phase: float = np.pi / 4
    """Half-width (rad) of the pose window that counts particles for the pose-view estimate."""
    mode_window_view_deg: float = 45.0
    """Half-width of its view window."""
    mode_candidates: int = 32
    """Window centres tried for the pose-view estimate (an even subsample of the particles)."""
    gait_mode_window: float = np.pi / 4
    """Half-width (rad) of the window of the random-walk gait's estimate."""
    min_contact_gap: float = 1e-3
    """Floor of 1 - P_seg where the gait prior opens at the contact poses."""
    gait_smoothing_s: float = 4.0
    """The result's kinematics use the mean kinematic gait coefficient of the gait samples within
    this centred window (s), rather than each frame's point estimate (an extension: the
    posterior mean where the gait evidence is weak; 0 keeps the point estimates)."""
    extent_window_s: float = 0.5
    """Without a calibrated camera the crop reads each silhouette's head and feet rows; a row off
    its running median over this many seconds' worth of used frames by more than
    ``extent_tolerance`` of the height is
    taken as the median's (an extension: :func:`track.globalmotion.steady_extents`; feet lost to
    the floor's colour, a shadow or someone's legs behind the head; 0: each frame's own rows.
    Offline only: live crops read each frame's own)."""
    extent_tolerance: float = 0.03
    """... a walker's head bobs by about 1.5 % of the height, their lowest foot less."""
    mean_gait_shrinkage: bool = True
    """The result's kinematics take the gait on the segment from the training gaits' mean to the
    tracked gait where the walk's silhouettes fit it best (an extension:
    :func:`track.shrinkage.mean_gait_weight`; False keeps the tracked gait)."""
    pose_hypotheses: bool = True
    """Keep the first frame's best pose with its legs swapped (half a cycle on) and, without a
    calibrated view, the silhouette mirrors of both (180 deg - view) as particle groups, each
    resampled on its own with its own evidence, until the evidence decides (an extension of
    Algorithm 1; :data:`track.algorithm1.HYPOTHESES`)."""
    hypothesis_min_particles: int = 50
    """Each hypothesis gets at least this many pose-and-view particles: with fewer particles, fewer
    hypotheses (the mirrors go first), and with fewer than twice this many, none."""
    hypothesis_decide_nats: float = float("inf")
    """A hypothesis whose log evidence falls this far below the best one's is left (its particles
    join the best)... By default none is: the evidence of a walk's first second can favour the
    wrong hypothesis by 20 nats and the rest of the walk overturn it, so the whole walk decides
    (``reread_hypothesis``)."""
    hypothesis_min_s: float = 1.0
    """...but not before this much of the walk (s) has been seen."""
    reread_hypothesis: bool = True
    """The result reads every frame's pose and view off the hypothesis the whole walk's evidence
    chose, also where another one led at the time (an extension; live estimates cannot)."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        positive = ("sigma", "gait_prior", "view_prior_deg", "slowest_cycle_s", "init_shape_logit",
                    "hypothesis_min_s", "init_gait_spread", "init_phase_spread", "init_view_spread_deg",
                    "mode_window_phase", "mode_window_view_deg", "gait_mode_window", "min_contact_gap",
                    "extent_tolerance")
        check_positive(self, *positive)
        if not self.hypothesis_decide_nats > 0:  # inf: never
            raise ValueError(f"hypothesis_decide_nats must be positive, not {self.hypothesis_decide_nats!r}")
        for name, low in (("n_shape", 2), ("n_gait", 2), ("mcmc_steps", 0), ("n_modes", 1),
                          ("init_top_min", 1), ("init_top_divisor", 1), ("mode_candidates", 1),
                          ("hypothesis_min_particles", 1)):
            check_integers(self, low, name)
        check_at_least(self, 0, "gait_smoothing_s", "extent_window_s")
        check_share(self, "gait_memory")
        lo, hi = self.cycle_s
        if not (0 < lo <= hi < self.slowest_cycle_s):
            raise ValueError(f"cycle_s must be 0 < shortest <= longest < slowest_cycle_s, not {self.cycle_s}")


@dataclass(frozen=True)
class HipFilterSettings:
    """The hip particle filter: a walker at constant speed and turning rate on the ground."""

    n_particles: int = 500
    """Hip hypotheses once the walking direction is known (``direction_known_deg``)..."""
    n_particles_start: int = 2000
    """...and until then: the initial walking directions cover the circle, and enough
    hypotheses must stay near the true direction and speed through the first frames (with 500
    throughout, one calibrated walk in about a hundred took the legs swapped)."""
    init_ground_m: float = 0.1
    """Spread (m) of the initial ground position around the first frame's foot ray."""
    init_height_rel: float = 0.05
    """Relative spread of the initial hip height around the box's hip row."""
    init_speed_ms: tuple[float, float] = (0.3, 2.0)
    """Range (m/s) of the initial walking speeds."""
    init_turn: float = 0.3
    """Spread (rad/s) of the initial turning rates."""
    direction_noise: float = 0.02
    """Per-frame noise (rad) of the walking direction."""
    speed_noise: float = 0.05
    """Per-frame noise (m/s) of the speed..."""
    max_speed_ms: float = 3.0
    """...kept within [0, this]."""
    turn_noise: float = 0.1
    """Per-frame noise (rad/s) of the turning rate."""
    ground_noise_m: float = 0.01
    """Per-frame noise (m) of the ground position beyond the motion model."""
    height_noise_m: float = 0.003
    """Per-frame noise (m) of the hip height."""
    hip_scale: tuple[float, float] = (0.04, 0.03)
    """Measurement spread of the hip pixel (x, y), in box heights."""
    foot_scale: tuple[float, float] = (0.12, 0.02)
    """Measurement spread of the feet pixel (x, y), in box heights."""
    box_scale: float = 0.03
    """Relative spread of the box height given the stature (second pass)."""
    upper_body: float = 0.5
    """The upper body: this share of the box height from its top (the hip's column)."""
    foot_rows: float = 0.05
    """The feet: this share of the box height from its bottom."""
    direction_known_deg: float = 45.0
    """The walking direction is known once its circular spread (deg; about 130 on a walk's first
    frame, a guess) is below this: from then the filter keeps ``n_particles`` hypotheses. Live,
    until then its geometric view is no view prior, and the mirror hypotheses are kept as
    without a calibration; after, the prior's spread is ``TrackerSettings.view_prior_deg``
    widened by it in quadrature."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        check_integers(self, 1, "n_particles", "n_particles_start")
        check_positive(self, "direction_known_deg")
