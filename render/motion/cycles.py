"""Gait cycles: foot contacts, complete cycles, and resampling onto the pose circle.

Events follow Zeni et al. (2008), "Two simple methods for determining gait
events during treadmill and overground walking using kinematic data": a heel
strike is a maximum, a toe-off a minimum, of the foot's forward distance from
the pelvis. This needs no floor height or contact threshold, so it works for
any skeleton, unit and frame rate. A cycle runs from one left heel strike to
the next; at phase 0 (the left heel strike) both feet are on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from dualgait.render.motion.bvh import Motion
from dualgait.render.motion.fk import canonical_positions, motion_unit
from dualgait.render.motion.local import root_trajectory, to_local, walking_heading
from dualgait.render.motion.rotations import matrix_to_euler, resample_rotations
from scipy.ndimage import gaussian_filter1d
from scipy.signal import butter, filtfilt, find_peaks

EVENT_LOWPASS_HZ = 6.0  # Zeni et al. filter the markers at 6-7 Hz
MIN_EVENT_SPACING_S = 0.35  # two heel strikes of one foot are never closer (that is 170 strides/min)
STRIDE_RANGE_S = (0.7, 2.5)  # plausible walking stride times (about 48-170 steps/min)
MIN_DUTY_FACTOR = 0.5  # walking has double support: each foot is on the ground > half the cycle
CONTRA_RANGE = (0.35, 0.65)  # where the other foot's heel strike falls in a regular cycle
MIN_PROGRESSION_M_S = 0.2  # below this the walk is in place (treadmill): direction is not checked
MAX_AERIAL_FRACTION = 0.35  # walks here stay below 0.21, runs above 0.55 (see aerial_fraction)


@dataclass(frozen=True)
class GaitEvents:
    """Heel strikes and toe-offs per foot ('l', 'r'), in fractional frames."""

    heel_strikes: dict[str, np.ndarray]
    toe_offs: dict[str, np.ndarray]
    forward_distance: dict[str, np.ndarray]  # (F,) metres, the signal the events come from
    aerial: np.ndarray  # (F,) bool, both feet moving (see :func:`aerial_frames`)


@dataclass(frozen=True)
class Cycle:
    """One candidate gait cycle ``[start, end)`` in fractional frames of the motion."""

    start: float
    end: float
    fps: float
    foot: str = "l"
    duty_factor: float = float("nan")
    contra_phase: float = float("nan")
    rejected: str | None = None  # why the cycle is not a usable walking cycle, or None

    @property
    def duration(self) -> float:
        return (self.end - self.start) / self.fps

    @property
    def ok(self) -> bool:
        return self.rejected is None


def _lowpass(signal: np.ndarray, fps: float, cutoff: float = EVENT_LOWPASS_HZ) -> np.ndarray:
    if fps <= 2.5 * cutoff or signal.size < 16:
        return signal
    b, a = butter(2, cutoff / (fps / 2))
    return filtfilt(b, a, signal, padlen=min(signal.size - 1, 3 * max(len(a), len(b))))


def _refine(signal: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Sub-frame peak positions by fitting a parabola through each peak and its neighbours."""
    peaks = peaks[(peaks > 0) & (peaks < signal.size - 1)]
    left, mid, right = signal[peaks - 1], signal[peaks], signal[peaks + 1]
    denom = left - 2 * mid + right
    shift = np.where(np.abs(denom) > 1e-12, 0.5 * (left - right) / np.where(denom == 0, 1, denom), 0)
    return peaks + np.clip(shift, -0.5, 0.5)


def forward_distances(motion: Motion) -> dict[str, np.ndarray]:
    """Each ankle's distance ahead of the pelvis along the walking heading (metres)."""
    pos = canonical_positions(motion, joints=("hip", "lfoot", "rfoot"))
    heading = walking_heading(motion)
    fwd = np.stack([np.sin(heading), np.zeros_like(heading), np.cos(heading)], axis=1)
    return {side: np.einsum("fi,fi->f", pos[:, k] - pos[:, 0], fwd)
            for side, k in (("l", 1), ("r", 2))}


def aerial_frames(motion: Motion) -> np.ndarray:
    """Frames where neither foot is planted: both ankles move faster than half the walking speed.

    In a walk one foot is always (nearly) still; in a run both feet are in
    the air for a large part of each stride. The reference speed is at least
    0.5 m/s, so a walk in place does not look aerial.
    """
    pos = canonical_positions(motion, joints=("hip", "lfoot", "rfoot"))
    if motion.n_frames < 3:
        return np.zeros(motion.n_frames, dtype=bool)
    pos = gaussian_filter1d(pos, 0.01 * motion.fps, axis=0, mode="nearest")
    hip = pos[:, 0, [0, 2]]
    span = max((motion.n_frames - 1) / motion.fps, 1e-9)
    speed = max(float(np.linalg.norm(hip[-1] - hip[0])) / span, 0.5)
    feet = np.linalg.norm(np.gradient(pos[:, 1:], axis=0), axis=2) * motion.fps
    return feet.min(axis=1) > 0.5 * speed


def detect_events(motion: Motion) -> GaitEvents:
    """Heel strikes (maxima) and toe-offs (minima) of each foot's forward distance."""
    dist = forward_distances(motion)
    spacing = max(1, int(MIN_EVENT_SPACING_S * motion.fps))
    hs, to, smooth = {}, {}, {}
    for side, d in dist.items():
        s = _lowpass(d, motion.fps)
        smooth[side] = s
        prominence = 0.25 * (np.percentile(s, 95) - np.percentile(s, 5))
        peaks, _ = find_peaks(s, distance=spacing, prominence=prominence)
        troughs, _ = find_peaks(-s, distance=spacing, prominence=prominence)
        hs[side], to[side] = _refine(s, peaks), _refine(-s, troughs)
    return GaitEvents(hs, to, smooth, aerial_frames(motion))


def _progression_ok(motion: Motion, start: float, end: float, heading: np.ndarray,
                    unit: float) -> bool:
    """False if the root moves clearly backwards or sideways relative to the heading."""
    a, b = int(np.floor(start)), min(int(np.ceil(end)), motion.n_frames - 1)
    traj = root_trajectory(motion) * unit
    step = traj[b] - traj[a]
    speed = np.hypot(step[0], step[2]) / max((b - a) / motion.fps, 1e-9)
    if speed < MIN_PROGRESSION_M_S:
        return True
    h = np.mean(heading[a:b + 1])
    return (step[0] * np.sin(h) + step[2] * np.cos(h)) > np.cos(np.radians(45)) * np.hypot(step[0], step[2])


def find_cycles(motion: Motion, foot: str = "l", events: GaitEvents | None = None) -> list[Cycle]:
    """Every cycle between consecutive heel strikes of ``foot``, each accepted or rejected."""
    ev = events or detect_events(motion)
    other = "r" if foot == "l" else "l"
    strikes = ev.heel_strikes[foot]
    heading = walking_heading(motion)
    unit = motion_unit(motion)
    cycles = []
    for start, end in zip(strikes[:-1], strikes[1:]):
        length = end - start
        toe = ev.toe_offs[foot][(ev.toe_offs[foot] > start) & (ev.toe_offs[foot] < end)]
        contra = ev.heel_strikes[other][(ev.heel_strikes[other] > start) & (ev.heel_strikes[other] < end)]
        duty = (toe[0] - start) / length if toe.size == 1 else float("nan")
        cphase = (contra[0] - start) / length if contra.size == 1 else float("nan")
        duration = length / motion.fps
        if duration < STRIDE_RANGE_S[0]:
            why = f"too short for walking ({duration:.2f} s < {STRIDE_RANGE_S[0]} s)"
        elif duration > STRIDE_RANGE_S[1]:
            why = f"too long ({duration:.2f} s > {STRIDE_RANGE_S[1]} s)"
        elif toe.size != 1 or contra.size != 1:
            why = f"irregular ({toe.size} toe-offs, {contra.size} other-foot heel strikes)"
        elif not CONTRA_RANGE[0] <= cphase <= CONTRA_RANGE[1]:
            why = f"irregular (other foot strikes at {cphase:.0%} of the cycle)"
        elif (aerial := float(np.mean(ev.aerial[int(start):int(np.ceil(end))]))) > MAX_AERIAL_FRACTION:
            why = f"not walking (both feet moving in {aerial:.0%} of the cycle: running)"
        elif duty <= MIN_DUTY_FACTOR:
            why = f"not walking (duty factor {duty:.2f} <= {MIN_DUTY_FACTOR}: no double support)"
        elif not _progression_ok(motion, start, end, heading, unit):
            why = "not walking forward (moves backwards or sideways)"
        else:
            why = None
        cycles.append(Cycle(float(start), float(end), motion.fps, foot, float(duty), float(cphase), why))
    return cycles


@dataclass(eq=False)
class GaitCycle:
    """A cycle resampled to N poses uniformly in phase, in the body frame.

    ``motion`` has N frames: frame q is phase 2*pi*q/N, frame 0 the left heel
    strike; its root keeps its height and pelvis motion but neither the
    horizontal position nor the heading. ``speed`` is the walking speed (m/s).
    """

    motion: Motion
    cycle: Cycle
    speed: float
    source: str | None = None
    info: dict = field(default_factory=dict)

    @property
    def n_poses(self) -> int:
        return self.motion.n_frames

    @property
    def phases(self) -> np.ndarray:
        return 2 * np.pi * np.arange(self.n_poses) / self.n_poses


def resample_motion(motion: Motion, times: np.ndarray, frame_time: float) -> Motion:
    """The motion at fractional frame ``times``: slerp for rotations, linear for positions."""
    sk = motion.skeleton
    rot = resample_rotations(motion.local_rotations(), times)
    values = np.empty((times.size, sk.n_channels))
    frames = np.arange(motion.n_frames)
    for j, chans in enumerate(sk.channels):
        start = sk.channel_starts[j]
        rot_cols = [start + n for n, c in enumerate(chans) if c.endswith("rotation")]
        for n, c in enumerate(chans):
            if c.endswith("position"):
                values[:, start + n] = np.interp(times, frames, motion.values[:, start + n])
        if rot_cols:
            values[:, rot_cols] = matrix_to_euler(rot[:, j], sk.rotation_order(j))
    return Motion(sk, values, frame_time, motion.source)


def resample_cycle(motion: Motion, cycle: Cycle, n_poses: int = 30) -> GaitCycle:
    """Resample ``cycle`` of ``motion`` to ``n_poses`` poses, phase ``2*pi*q/n_poses``."""
    local = to_local(motion)
    times = cycle.start + (cycle.end - cycle.start) * np.arange(n_poses) / n_poses
    out = resample_motion(local.motion, times, cycle.duration / n_poses)
    traj = local.trajectory * motion_unit(motion)
    frames = np.arange(motion.n_frames)
    start_xz = np.array([np.interp(cycle.start, frames, traj[:, k]) for k in (0, 2)])
    end_xz = np.array([np.interp(cycle.end, frames, traj[:, k]) for k in (0, 2)])
    speed = float(np.linalg.norm(end_xz - start_xz) / cycle.duration)
    return GaitCycle(out, cycle, speed, motion.source)


def step_intervals(heel_strikes: dict[str, np.ndarray]) -> list[float]:
    """Frames between consecutive heel strikes of alternate feet (one per step)."""
    strikes = sorted((t, s) for s in heel_strikes for t in heel_strikes[s])
    return [b[0] - a[0] for a, b in zip(strikes, strikes[1:]) if a[1] != b[1]]


def classify_gait(events: GaitEvents, fps: float) -> tuple[str, float, float]:
    """('walking' or 'running', duty factor, aerial fraction) of a whole trial.

    Works on trials too short for a complete cycle. Running means both feet
    move in more than ``MAX_AERIAL_FRACTION`` of the frames; the duty factor
    (stance over stride time: a stance is any heel strike to the next toe-off
    of that foot, a stride twice any step between feet) is reported as well.
    """
    aerial = float(np.mean(events.aerial)) if events.aerial.size else float("nan")
    stance = []
    for side in ("l", "r"):
        for hs in events.heel_strikes[side]:
            later = events.toe_offs[side][events.toe_offs[side] > hs]
            nxt = events.heel_strikes[side][events.heel_strikes[side] > hs]
            if later.size and (not nxt.size or later[0] < nxt[0]):
                stance.append(later[0] - hs)
    steps = step_intervals(events.heel_strikes)
    duty = float(np.median(stance) / (2 * np.median(steps))) if stance and steps else float("nan")
    running = aerial > MAX_AERIAL_FRACTION or duty <= MIN_DUTY_FACTOR
    return ("running" if running else "walking"), duty, aerial


def no_cycle_reason(events: GaitEvents, foot: str, fps: float, n_frames: int) -> str:
    """Why a trial yields no cycle at all, for reports."""
    n = events.heel_strikes[foot].size
    return (f"no complete cycle: {n} {'left' if foot == 'l' else 'right'} heel strike"
            f"{'s' if n != 1 else ''} in {n_frames / fps:.2f} s")
