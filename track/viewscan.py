"""The walk's view from all of its silhouettes at once: a view prior where nothing else gives one.

An extension of the paper (issues 13 and 16). Without a camera, Algorithm 1
weighs the view one frame at a time, and a silhouette that is not quite the
model's (another pipeline's segmentation, clothes, a stride shorter than the
training walks') can favour a wrong view by a few nats in every frame: on
CASIA-B's real silhouettes the filter alone settled 18 deg off in mean (subjects
011-015, modulo the front/back mirror; 25-45 deg at the side-on view), while a
wrong view rarely wins the likelihood summed over the walk. A walker's view
changes slowly (the perspective of a crossing, a turn, a camera orbiting at
tens of degrees a second), so the whole walk decides it:

1. every ``frame_step``-th usable frame is scored on the view grid (the best
   pose's Eq. 13, :func:`view_emissions`) for each training gait at the mean
   shape, and for a few sideways offsets of the crop (``shifts``: the
   silhouette's centroid, which an uncalibrated crop is centred on, is not
   the hip the model is centred on where someone carries a bag or swings the
   arms unlike the training walks);
2. per gait and offset, the most likely view path through those frames
   (:func:`view_path`, Viterbi: the view moves between scored frames by a
   normal step of ``rate_deg_s`` times the time between them);
3. the best path, read at every frame, is the prior (spread ``sigma_deg``)
   around it and around its silhouette mirror (180 deg - view), which casts
   nearly the same silhouettes: the pose hypotheses of :mod:`track.algorithm1`
   keep the two apart until the evidence decides; its offset crops the walk
   (:func:`track.frames.scan_walk`).

On those subjects the tracker then put the view 10.8 deg off in mean, within
15 deg in 75 % of the walks (49 % without). It is the prior of pre-cropped
silhouettes only, which keep no image position for a camera or the image
motion to give a view: on clean renders of a camera orbiting through the
side-on view (full frames, the filter alone within 13 deg) the prior let one
run in three follow the mirror's branch after the crossing, where the view and
its mirror meet. It needs the whole walk, so live tracking has none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.track.appearance import Appearance, AppearanceModel
from dualgait.track.checks import check_integers, check_positive
from dualgait.track.circular import wrap


@dataclass(frozen=True)
class ViewScanSettings:
    """How the walk's view is scanned, and how sharp a prior it makes."""

    frame_step: int = 2
    """Every this-many-th usable frame is scored (consecutive frames say nearly the same)."""
    phase_step: int = 3
    """A frame's best pose is sought on every this-many-th phase of the likelihood table's grid
    (3: 15 deg of the cycle; the table is smooth over a few of its phases)."""
    rate_deg_s: float = 45.0
    """The view's change between scored frames is a normal step of this many degrees per second
    of time between them (a camera orbiting at 30 deg/s is within one step)."""
    sigma_deg: float = 10.0
    """Spread of the prior around the path and its mirror (chosen on CASIA-B subjects 011-015,
    the crop unshifted: 7, 10, 15 and 25 deg put the view within 15 deg, modulo the mirror, in
    60, 64, 58 and 58 % of their walks)."""
    shifts: tuple[float, ...] = (-0.04, -0.02, 0.0, 0.02, 0.04)
    """Sideways offsets of the crop tried (statures); the best path's crops every frame of the
    walk (chosen on CASIA-B subjects 011-015: the view within 15 deg modulo the mirror in 75 %
    of their walks, 64 % with the crop as it is, 73 % with +-0.03 in 0.015 steps; +-0.06 in 0.02
    steps chose the same offsets)."""
    min_frames: int = 5
    """With fewer scored frames, no prior."""
    max_frames: int = 500
    """A longer walk is scored on every so many frames that at most this many are (memory: about
    4 KB per frame, training gait and offset)."""
    chunk_frames: int = 128
    """Frames whose likelihood tables are made at once (memory: 40 KB each)."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        check_positive(self, "rate_deg_s", "sigma_deg")
        check_integers(self, 1, "frame_step", "phase_step", "min_frames", "max_frames", "chunk_frames")
        shifts = np.asarray(self.shifts, float)
        if shifts.ndim != 1 or not len(shifts) or not np.all(np.abs(shifts) < 0.5):  # NaN fails too
            raise ValueError(f"shifts must be one or more offsets within +-0.5 statures, not {self.shifts!r}")


@dataclass(frozen=True)
class ScanPath:
    """The best view path through the scored frames, over the training gaits."""

    view_deg: np.ndarray
    """(n,) the path at the scored frames (deg, unwrapped: it may run past 360)."""

    def at(self, scored: np.ndarray, first: int, last: int, n_frames: int) -> np.ndarray:
        """(n_frames,) the path at every frame from ``first`` to ``last``, interpolated between the
        ``scored`` frames (and held beyond them); NaN outside."""
        frames = np.arange(n_frames)
        inside = (frames >= first) & (frames <= last)
        out = np.full(n_frames, np.nan)
        out[inside] = wrap(np.interp(frames[inside], scored, self.view_deg), 360.0)
        return out


def view_emissions(app: AppearanceModel, observations: list[Appearance], chunk: int = 128,
                   phase_step: int = 1) -> np.ndarray:
    """(G, n, n_view): each observation's log likelihood (Eq. 13) at the best pose of every
    ``phase_step``-th of the grid's, per grid view, for each training gait at the mean shape."""
    training = app.training_gait_maps()
    out = np.empty((len(training.maps), len(observations), len(app.view_grid)))
    for g, (m, norms) in enumerate(zip(training.maps, training.norms)):
        for start in range(0, len(observations), chunk):
            part = observations[start:start + chunk]
            out[g, start:start + len(part)] = app.pose_view_tables(part, m, phase_step, norms).max(axis=2)
    return out


def view_path(emissions: np.ndarray, times_s: np.ndarray, view_grid: np.ndarray,
              rate_deg_s: float, reach: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """The most likely sequences of views on the evenly spaced ``view_grid`` under ``emissions``
    (k, n, n_view), k of them at once, and a normal step of ``rate_deg_s`` per second between
    consecutive ``times_s`` (n,), steps longer than ``reach`` of its spreads left out: their view
    indices (k, n) and scores (k,)."""
    k, n, nv = emissions.shape
    spacing = 360.0 / nv
    views = np.arange(nv)
    score = emissions[:, 0].copy()
    back = np.zeros((k, n, nv), dtype=np.int32)
    for i in range(1, n):
        spread = rate_deg_s * max(float(times_s[i] - times_s[i - 1]), 1e-6)
        half = min(nv // 2, max(1, int(np.ceil(reach * spread / spacing))))
        band = np.arange(-half, half + 1)  # the steps considered, in grid cells
        came_from = (views[None, :] - band[:, None]) % nv  # (step, to)
        total = score[:, came_from] - (0.5 * (band * spacing / spread) ** 2)[None, :, None]
        step = np.argmax(total, axis=1)  # (k, to)
        back[:, i] = came_from[step, views]
        score = np.take_along_axis(total, step[:, None], axis=1)[:, 0] + emissions[:, i]
    path = np.empty((k, n), dtype=np.int32)
    path[:, -1] = np.argmax(score, axis=1)
    rows = np.arange(k)
    for i in range(n - 1, 0, -1):
        path[:, i - 1] = back[rows, i, path[:, i]]
    return path, score.max(axis=1)


def scan_path(app: AppearanceModel, crops: list[list[Appearance]], times_s: np.ndarray,
              settings: ViewScanSettings = ViewScanSettings()) -> tuple[ScanPath, int] | None:
    """The walk's best view path, over the training gaits and several crops of the same frames
    (``crops``: per crop, the observations seen at ``times_s``), and the crop it is of; None
    with fewer than ``min_frames`` observations."""
    settings.validate()
    n = len(times_s)
    if n < settings.min_frames:
        return None
    if any(len(c) != n for c in crops):
        raise ValueError(f"every crop needs {n} observations, one per time")
    emissions = view_emissions(app, [o for c in crops for o in c], settings.chunk_frames,
                               settings.phase_step)
    n_gaits = emissions.shape[0]
    paths, scores = view_path(emissions.reshape(n_gaits * len(crops), n, -1), times_s, app.view_grid,
                              settings.rate_deg_s)
    best = int(np.argmax(scores))
    return ScanPath(np.unwrap(app.view_grid[paths[best]], period=360.0)), best % len(crops)
