"""Local motion: the body frame, with global translation and heading removed.

The removed root trajectory and heading are kept, so :meth:`LocalMotion.to_global`
reconstructs the original motion exactly. The heading is the root's yaw
smoothed over about a second, so the pelvis rotation of each stride stays in
the local motion (it is part of the gait) while the walking direction goes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.render.motion.bvh import Motion
from dualgait.render.motion.rotations import axis_rotation, euler_to_matrix, heading_angle, matrix_to_euler
from scipy.ndimage import gaussian_filter1d

HEADING_SMOOTHING_S = 0.5  # Gaussian sigma; attenuates the ~0.9 Hz pelvis yaw by about 50x


def root_channels(motion: Motion) -> tuple[int, list[int], list[int]]:
    """The root joint, and the columns of its position and rotation channels."""
    sk = motion.skeleton
    root = int(np.flatnonzero(sk.parents < 0)[0])
    start = sk.channel_starts[root]
    pos = [start + n for n, c in enumerate(sk.channels[root]) if c.endswith("position")]
    rot = [start + n for n, c in enumerate(sk.channels[root]) if c.endswith("rotation")]
    if len(pos) != 3 or len(rot) != 3:
        raise ValueError("the root joint needs 3 position and 3 rotation channels")
    return root, pos, rot


def smooth_heading(root_rotations: np.ndarray, fps: float,
                   sigma_s: float = HEADING_SMOOTHING_S) -> np.ndarray:
    """Walking heading (radians about +Y): the root's unwrapped yaw, low-pass filtered."""
    yaw = np.unwrap(heading_angle(root_rotations))
    if sigma_s <= 0 or yaw.size < 2:
        return yaw
    return gaussian_filter1d(yaw, sigma_s * fps, mode="nearest")


def walking_heading(motion: Motion, sigma_s: float = HEADING_SMOOTHING_S) -> np.ndarray:
    """:func:`smooth_heading` of a motion's root rotation channels, per frame (radians)."""
    root, _, rot_cols = root_channels(motion)
    rot = euler_to_matrix(motion.values[:, rot_cols], motion.skeleton.rotation_order(root))
    return smooth_heading(rot, motion.fps, sigma_s)


@dataclass(eq=False)
class LocalMotion:
    """A motion in its body frame plus what was removed to put it there.

    ``motion`` has the root's horizontal position at the origin and the
    heading taken out of its rotation; ``trajectory`` (F, 3) holds the root
    positions in file units and ``heading`` (F,) the removed yaw in radians.
    """

    motion: Motion
    trajectory: np.ndarray
    heading: np.ndarray

    def to_global(self) -> Motion:
        """Put the trajectory and heading back (the inverse of :func:`to_local`)."""
        return _apply(self.motion, self.heading, self.trajectory, absolute=True)


def _apply(motion: Motion, yaw: np.ndarray, trajectory: np.ndarray, absolute: bool) -> Motion:
    root, pos_cols, rot_cols = root_channels(motion)
    order = motion.skeleton.rotation_order(root)
    values = motion.values.copy()
    spin = axis_rotation("Y", yaw if absolute else -yaw)
    rot = spin @ euler_to_matrix(values[:, rot_cols], order)
    values[:, rot_cols] = matrix_to_euler(rot, order)
    xyz = [motion.skeleton.channels[root][c - motion.skeleton.channel_starts[root]][0]
           for c in pos_cols]
    for col, axis in zip(pos_cols, xyz):
        if axis == "Y":
            values[:, col] = trajectory[:, 1]
        else:
            values[:, col] = trajectory[:, "XYZ".index(axis)] if absolute else 0.0
    return Motion(motion.skeleton, values, motion.frame_time, motion.source, motion.dropped)


def root_trajectory(motion: Motion) -> np.ndarray:
    """Root positions (F, 3) in file units, in X, Y, Z order."""
    root, pos_cols, _ = root_channels(motion)
    start = motion.skeleton.channel_starts[root]
    axes = [motion.skeleton.channels[root][c - start][0] for c in pos_cols]
    return motion.values[:, [pos_cols[axes.index(a)] for a in "XYZ"]]


def to_local(motion: Motion, sigma_s: float = HEADING_SMOOTHING_S) -> LocalMotion:
    """Remove the root's horizontal translation and smoothed heading from every frame."""
    heading = walking_heading(motion, sigma_s)
    trajectory = root_trajectory(motion).copy()
    return LocalMotion(_apply(motion, heading, trajectory, absolute=False), trajectory, heading)
