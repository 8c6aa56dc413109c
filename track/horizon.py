"""How far a static camera looks down, from the people walking in its scene.

An extension of the paper (issue 13): the image motion's view prior
(:mod:`track.imagemotion`) and a model trained for the camera need its
elevation, which a user of a surveillance video rarely knows. The people
found in the video measure it: upright people of about one stature, standing
on one ground plane, look smaller the higher their feet are in the image, and
how much smaller says where the horizon is. A pinhole camera ``H`` statures
above the ground, pitched down by ``e``, with focal length ``f`` and the
principal point at the image centre, sees the lowest point of a person's box
(the toe nearest the camera) at a ray ``b_f = e + atan((row - cy) / f)`` below
the horizontal, ``D = H / tan(b_f)`` away; their crown, one stature up, stands
``depth`` statures farther (a walker's body has depth: half a step and the toe
ahead of the hip, the head behind it), so its ray has
``tan(b_h) = (H - 1) / (D + depth)`` (:func:`box_height_px`). Level, for small
angles and no depth this is the familiar ``height = (foot_row - horizon_row) / H``
of a ground model (the people path's :func:`track.people.fit_ground`); from a
camera looking down the heads' rays converge, the body's depth shows, and the
line bends, which the exact form keeps (without the depth, 40 deg cameras read
about 7 deg low on the rendered people of the real-footage benchmark).

:func:`estimate_elevation` fits ``e`` and ``H`` to the people's usable boxes
on a grid, in log height with a truncated square loss (a box merged with
someone or cut to a part is an outlier, not a pull), and says how well the
scene decides it: a jackknife over the people (over a person's steps,
``group_s`` seconds each, for one or two) and the spread of the focal length
being ``focal_factor`` off either way (refitted with such a lens), which the
people cannot tell: a longer lens sees the horizon's row at a smaller angle.
Feet over too few of the image's rows, under ``min_groups`` steps of walk,
too wide a jackknife or a best fit at the searched range's end give no
estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.track.checks import check_at_least, check_integers, check_positive
from dualgait.track.placement import check_focal, default_focal


@dataclass(frozen=True)
class HorizonSettings:
    """How the camera's elevation is fitted to the people's boxes."""

    elevation_range_deg: tuple[float, float] = (-10.0, 80.0)
    """Searched, ``elevation_step_deg`` apart."""
    elevation_step_deg: float = 1.0
    """The grid's step; the minimum is refined between its points by a parabola."""
    camera_height_range: tuple[float, float] = (0.4, 30.0)
    """The camera's height above the ground in statures (0.7-50 m), searched on a log grid."""
    camera_height_steps: int = 48
    depth: float = 0.25
    """How much farther than the nearest toe the crown is, in statures (0.43 m of 1.7: half a
    step and the toe ahead of the hip, the back of the head behind it)."""
    outlier_log: float = 0.25
    """A box whose log height is this far from the fit's (28 % taller or 22 % shorter: a merge,
    a part, someone sitting) costs no more than this."""
    min_row_spread: float = 0.1
    """The feet must be seen over at least this share of the image's rows."""
    group_s: float = 0.5
    """A person's walk is cut into stretches this long, about a step (the box swings with the
    stride): one or two people are jackknifed over their stretches, more over the people (their
    statures differ)."""
    boxes_per_group: int = 3
    """Of a stretch's boxes, this many evenly spaced are fitted (neighbouring frames repeat
    each other)."""
    min_groups: int = 4
    """Fewer stretches than this (2 s of walk), no estimate."""
    min_people: int = 3
    """From this many people on, the jackknife leaves out one person at a time."""
    focal_factor: float = 1.5
    """The assumed focal length may be off by this factor either way."""
    max_jackknife_deg: float = 10.0
    """A vaguer estimate than this (its jackknife: the focal length's share is reported, not
    held against the scene) is none."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        lo, hi = self.elevation_range_deg
        if not (np.isfinite(lo) and np.isfinite(hi) and -85 <= lo < hi <= 85):
            raise ValueError(f"elevation_range_deg must be an increasing pair within +-85, not "
                             f"{self.elevation_range_deg!r}")
        if not (np.isfinite(self.elevation_step_deg) and 0 < 2 * self.elevation_step_deg <= hi - lo):
            raise ValueError(f"elevation_step_deg must give the range at least 3 grid points, not "
                             f"{self.elevation_step_deg!r}")
        lo, hi = self.camera_height_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"camera_height_range must be an increasing pair of positive statures, "
                             f"not {self.camera_height_range!r}")
        if not (np.isfinite(self.depth) and 0 <= self.depth < 1):
            raise ValueError(f"depth must be a number of statures in [0, 1), not {self.depth!r}")
        check_positive(self, "outlier_log", "min_row_spread", "group_s", "max_jackknife_deg")
        check_at_least(self, 1, "focal_factor")
        check_integers(self, 2, "camera_height_steps", "min_groups", "min_people", "boxes_per_group")


@dataclass(frozen=True)
class CameraElevation:
    """A static camera's elevation as the people in its scene measure it."""

    elevation_deg: float
    """How far the camera looks down (its pitch), degrees."""
    jackknife_deg: float
    focal_spread_deg: float
    camera_height: float
    """The camera's height above the ground, in the people's statures."""
    horizon_row: float
    """The image row of the horizon (full-size pixels; negative above the image)."""
    focal_px: float
    focal_given: bool
    n_boxes: int
    n_people: int
    n_groups: int
    """The jackknife's groups: the people, or one or two people's stretches of walk."""

    @property
    def spread_deg(self) -> float:
        """The elevation's uncertainty: the jackknife's and the focal guess's, in quadrature."""
        return float(np.hypot(self.jackknife_deg, self.focal_spread_deg))

    def record(self) -> dict:
        """The estimate as ``people.json`` keeps it."""
        return {"elevation_deg": round(self.elevation_deg, 2), "spread_deg": round(self.spread_deg, 2),
                "jackknife_deg": round(self.jackknife_deg, 2),
                "focal_spread_deg": round(self.focal_spread_deg, 2),
                "camera_height_statures": round(self.camera_height, 3),
                "horizon_row": round(self.horizon_row, 1), "focal_px": round(self.focal_px, 2),
                "focal": "given" if self.focal_given else "assumed",
                "boxes": self.n_boxes, "people": self.n_people, "jackknife_groups": self.n_groups}


def box_height_px(foot_row: np.ndarray, elevation: np.ndarray, camera_height: np.ndarray,
                  focal: float, cy: float, depth: float = 0.0) -> np.ndarray:
    """The pixel height of an upright person of one stature whose box's bottom a camera
    ``camera_height`` statures up, pitched down ``elevation`` rad, sees at ``foot_row``
    (broadcast together), their crown ``depth`` statures farther; NaN where the feet are not
    below the horizon (see the module docstring)."""
    feet = elevation + np.arctan((foot_row - cy) / focal)
    with np.errstate(invalid="ignore", divide="ignore"):
        head = np.arctan((camera_height - 1.0) / (camera_height / np.tan(feet) + depth))
        height = (foot_row - cy) - focal * np.tan(head - elevation)
    return np.where((feet > 1e-3) & (feet < np.pi / 2 - 1e-3), height, np.nan)


def _fit(rows: np.ndarray, heights: np.ndarray, groups: np.ndarray, n_groups: int,
         size: tuple[int, int], focal: float, s: HorizonSettings
         ) -> tuple[float, bool, float, np.ndarray]:
    """The best elevation (rad) on the grid, whether it lies at the searched range's end (the
    truth may lie beyond), the best camera height, and the best elevation without each group
    in turn (the jackknife's replicates)."""
    elevations = np.radians(np.arange(s.elevation_range_deg[0], s.elevation_range_deg[1] + 1e-9,
                                      s.elevation_step_deg))
    cams = np.geomspace(*s.camera_height_range, s.camera_height_steps)
    onehot = np.zeros((len(rows), n_groups))
    onehot[np.arange(len(rows)), groups] = 1.0
    by_group = np.empty((len(elevations), len(cams), n_groups))  # the summed loss per group, so a
    for i, e in enumerate(elevations):  # replicate drops one group's sum (a loop over the grid's rows)
        predicted = box_height_px(rows[None], e, cams[:, None], focal, size[1] / 2.0, s.depth)
        with np.errstate(invalid="ignore", divide="ignore"):
            loss = np.minimum(np.log(heights / predicted) ** 2, s.outlier_log ** 2)
        by_group[i] = np.where(np.isfinite(loss), loss, s.outlier_log ** 2) @ onehot
    total = by_group.sum(axis=-1)
    j = int(np.argmin(total.min(axis=0)))
    without = (total[..., None] - by_group).min(axis=1)  # (E, groups): each replicate's profile
    profiles = np.column_stack([total.min(axis=1), without])
    best = _parabola_min(profiles, elevations)
    at_end = int(np.argmin(profiles[:, 0])) in (0, len(elevations) - 1)
    return float(best[0]), at_end, float(cams[j]), best[1:]


def _parabola_min(profiles: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Per column of ``profiles`` (over the evenly spaced ``grid``), where its minimum lies: the
    grid point, moved by the parabola through it and its neighbours."""
    i = np.clip(np.argmin(profiles, axis=0), 1, len(grid) - 2)
    cols = np.arange(profiles.shape[1])
    lo, mid, hi = profiles[i - 1, cols], profiles[i, cols], profiles[i + 1, cols]
    curve = lo - 2 * mid + hi
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = np.where(curve > 0, 0.5 * (lo - hi) / curve, 0.0)
    return grid[i] + np.clip(shift, -1.0, 1.0) * (grid[1] - grid[0])


def _thinned(groups: np.ndarray, per_group: int) -> np.ndarray:
    """Indices of at most ``per_group`` evenly spaced members of each group, in order."""
    order = np.argsort(groups, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(groups[order]) != 0])
    sizes = np.diff(np.r_[starts, len(order)])
    keep = [order[a + np.unique(np.linspace(0, n - 1, min(n, per_group)).round().astype(int))]
            for a, n in zip(starts, sizes)]
    return np.sort(np.concatenate(keep)) if keep else np.zeros(0, int)


def estimate_elevation(foot_rows: np.ndarray, heights: np.ndarray, person: np.ndarray,
                       time_s: np.ndarray, image_size: tuple[int, int], focal: float | None = None,
                       settings: HorizonSettings = HorizonSettings()) -> CameraElevation | None:
    """The camera's elevation from upright people's boxes: ``foot_rows`` and pixel ``heights``
    (full-size pixels) of their usable frames, whose ``person`` (integer labels) and time
    (``time_s``, seconds) cut them into stretches of walk; ``focal`` in pixels (None:
    :func:`track.placement.default_focal`). None when the scene does not decide it (see the
    module docstring)."""
    settings.validate()
    check_focal(focal)
    rows, heights, t = (np.asarray(v, float).ravel() for v in (foot_rows, heights, time_s))
    if not len(rows) == len(heights) == len(t) == np.size(person):
        raise ValueError(f"foot_rows, heights, person and time_s must be as long as each other, not "
                         f"{len(rows)}, {len(heights)}, {np.size(person)} and {len(t)}")
    ok = np.isfinite(rows) & np.isfinite(heights) & (heights > 0) & np.isfinite(t)
    rows, heights = rows[ok], heights[ok]
    labels = np.unique(np.asarray(person).ravel()[ok], return_inverse=True)[1].ravel()
    stretch = np.column_stack([labels, np.floor(t[ok] / settings.group_s)])
    stretches = np.unique(stretch, axis=0, return_inverse=True)[1].ravel()
    keep = _thinned(stretches, settings.boxes_per_group)
    rows, heights = rows[keep], heights[keep]
    n_people = int(labels.max()) + 1 if len(labels) else 0
    groups = (labels if n_people >= settings.min_people else stretches)[keep]
    n_groups = len(np.unique(groups))
    if len(np.unique(stretches)) < settings.min_groups or \
            np.ptp(rows) < settings.min_row_spread * image_size[1]:
        return None
    f = default_focal(image_size) if focal is None else float(focal)
    elevation, at_end, camera_height, replicates = _fit(rows, heights, groups, n_groups, image_size, f,
                                                        settings)
    jack = float(np.degrees(np.sqrt((n_groups - 1) / n_groups
                                    * np.sum((replicates - replicates.mean()) ** 2))))
    if jack > settings.max_jackknife_deg or at_end:
        return None
    if focal is None:  # refitted with a lens k x longer and shorter (at most to the range's ends)
        k = settings.focal_factor
        longer, shorter = (_fit(rows, heights, groups, n_groups, image_size, f * m, settings)[0]
                           for m in (k, 1 / k))
        focal_spread = float(np.degrees(abs(shorter - longer)) / 2)
    else:
        focal_spread = 0.0
    return CameraElevation(float(np.degrees(elevation)), jack, focal_spread, camera_height,
                           float(image_size[1] / 2.0 - f * np.tan(elevation)), f, focal is not None,
                           len(rows), n_people, n_groups)
