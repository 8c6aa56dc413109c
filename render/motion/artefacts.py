"""Converter artefacts: inserted T-pose frames and blends at the ends of a capture.

cgspeed's MotionBuilder conversion inserts one T-pose frame before the capture
and the Daz conversion blends in from a T-pose over a few frames. Both show as
body-relative joint speeds far above anything in the capture itself; they are
found that way, never by file name.
"""

from __future__ import annotations

import numpy as np
from dualgait.render.motion.bvh import Motion
from dualgait.render.motion.fk import forward_kinematics

ARTEFACT_SPEED_FACTOR = 3.0  # times the trial's median joint speed
MAX_ARTEFACT_SECONDS = 0.25  # longer runs of fast frames are motion, not a converter artefact


def body_relative_speed(motion: Motion) -> np.ndarray:
    """Per transition, the fastest joint's speed relative to the root (m/s), (F-1,)."""
    pose = forward_kinematics(motion)
    rel = pose.positions - pose.positions[:, :1]
    return np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1) * motion.fps


def _fast_run(fast: np.ndarray, limit: int) -> int:
    """Length of the leading run of True in ``fast`` (0 if longer than ``limit``)."""
    run = int(np.argmin(fast)) if not fast.all() else fast.size
    return run if run <= limit else 0


def artefact_frames(motion: Motion) -> np.ndarray:
    """Indices of leading and trailing frames that are converter artefacts.

    A frame is an artefact when the transitions from it onwards (or towards it,
    at the end) run faster than ``ARTEFACT_SPEED_FACTOR`` times the trial's
    median joint speed. A blend (more than one such frame) also loses
    the frame it settles on, which is still partly blended.
    """
    if motion.n_frames < 8:
        return np.zeros(0, dtype=int)
    speed = body_relative_speed(motion)
    fast = speed > ARTEFACT_SPEED_FACTOR * np.median(speed)
    limit = max(1, int(round(MAX_ARTEFACT_SECONDS * motion.fps)))
    head = _fast_run(fast, limit)
    tail = _fast_run(fast[::-1], limit)
    head += head > 1
    tail += tail > 1
    idx = list(range(head)) + list(range(motion.n_frames - tail, motion.n_frames))
    return np.unique(np.array(idx, dtype=int))


def drop_artefacts(motion: Motion) -> Motion:
    """The motion without its converter artefacts; ``dropped`` lists what was removed."""
    bad = artefact_frames(motion)
    keep = np.setdiff1d(np.arange(motion.n_frames), bad)
    out = motion.take(keep)
    out.dropped = tuple(int(i) for i in bad)
    return out
