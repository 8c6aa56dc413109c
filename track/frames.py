"""From silhouettes to what the filter compares with VGGM: each frame cropped and normalized
as training was, then projected onto the model's pixel basis.

With a calibrated camera the crop follows the hip localized in 3-D (:mod:`track.globalmotion`)
and the view prior follows the geometry; without one the crop is the silhouette's own box.
:func:`prepare_frames` does a whole sequence (the hip filter runs twice, the second pass with
the view's hip offset and the stature of the first); :class:`FramePreparer` a frame at a time
for live use (one causal pass).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.render.camera import body_view_deg
from dualgait.render.errors import DualgaitInputError
from dualgait.render.silhouette import normalize_silhouette, signed_distance
from dualgait.track.appearance import Appearance, AppearanceModel
from dualgait.track.dynamics import CALIBRATED, IMAGE_MOTION, VIEW_SCAN, ViewPrior
from dualgait.track.globalmotion import (
    CameraTrack,
    HipFilter,
    HipTrack,
    calibrated_crops,
    extent_crops,
    geometric_view_deg,
    localize_hip,
    measure,
    measure_one,
)
from dualgait.track.imagemotion import MotionViewSettings, motion_view
from dualgait.track.observe import Observation, check_silhouette
from dualgait.track.settings import HipFilterSettings
from dualgait.track.viewscan import ViewScanSettings, scan_path


@dataclass(eq=False)
class PreparedFrames:
    """Per frame the observed appearance (None where the frame is not used), and the geometry."""

    appearances: list[Appearance | None]
    valid: np.ndarray
    view_prior: np.ndarray | None = None  # (F,) deg: the calibrated camera's, the image motion's
    # or the view scan's (NaN: none on that frame)
    hip_track: HipTrack | None = None
    camera: CameraTrack | None = None
    hip_ratio: float | None = None  # the model's hip height over the box height, as cropped
    view_prior_sigma: np.ndarray | None = None  # (F,) deg, its spread (None: calibrated)
    view_prior_kind: str | None = None  # CALIBRATED, IMAGE_MOTION or VIEW_SCAN
    projections: np.ndarray | None = None  # (F, r_d) B^T y of the used frames where the appearances
    # are not kept (live tracking: r_d numbers a frame, not the d pixels)
    view_prior_widen: np.ndarray | None = None  # (F,) deg, a calibrated spread's widening (live)

    @property
    def n_frames(self) -> int:
        return len(self.appearances)

    def projection(self, t: int) -> np.ndarray | None:
        """Frame ``t``'s appearance on the pixel basis, ``B^T y`` (r_d,), or None where it is not used."""
        if not self.valid[t]:
            return None
        if self.appearances[t] is not None:
            return self.appearances[t].y_basis
        return None if self.projections is None else self.projections[t]

    def view_prior_spread(self, calibrated_deg: float) -> np.ndarray | None:
        """The spread per frame (deg; NaN where there is none) of the prior :meth:`view_prior_at`
        gives the filter, a calibration's ``calibrated_deg``; None without a prior."""
        if self.view_prior is None:
            return None
        priors = (self.view_prior_at(t) for t in range(len(self.view_prior)))
        return np.array([np.nan if p is None else p.spread_deg(calibrated_deg) for p in priors])

    def view_prior_at(self, t: int) -> ViewPrior | None:
        """Frame ``t``'s view prior, if any."""
        if self.view_prior is None or not np.isfinite(self.view_prior[t]):
            return None
        if self.view_prior_sigma is None:
            widen = 0.0 if self.view_prior_widen is None else float(self.view_prior_widen[t])
            return ViewPrior(float(self.view_prior[t]), widen_deg=widen)
        return ViewPrior(float(self.view_prior[t]), float(self.view_prior_sigma[t]),
                         mirrored=self.view_prior_kind == VIEW_SCAN)


def motion_view_prior(observation: Observation, centres: np.ndarray, heights: np.ndarray,
                      valid: np.ndarray, settings: MotionViewSettings, elevation_deg: float = 0.0
                      ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The uncalibrated view prior of a static camera's image motion (:mod:`track.imagemotion`),
    the camera looking down ``elevation_deg``: per frame its view and spread (deg), or None when
    the footage's camera is not known static."""
    origin = observation.origin
    if origin is None or not origin.static_camera or observation.precropped:
        return None, None
    offsets = np.asarray(origin.offsets, float).reshape(len(centres), 2)
    return motion_view(centres + offsets, heights, valid, observation.fps, tuple(origin.size),
                       settings=settings, elevation_deg=elevation_deg)


def signed_crop(app: AppearanceModel, mask: np.ndarray, centre: np.ndarray, height: float) -> np.ndarray:
    """A silhouette cropped at ``centre`` to ``height`` as training was, as a signed distance image."""
    return signed_distance(normalize_silhouette(mask, centre, height, app.model.appearance_shape))


def appearance_of(app: AppearanceModel, mask: np.ndarray, centre: np.ndarray, height: float) -> Appearance:
    """A silhouette cropped at ``centre`` to ``height`` as training was, as the filter sees it."""
    return app.observe(signed_crop(app, mask, centre, height))


def prepare_frames(app: AppearanceModel, observation: Observation, camera: CameraTrack | None,
                   rng: np.random.Generator, settings: HipFilterSettings = HipFilterSettings(),
                   motion: MotionViewSettings | None = None, elevation_deg: float | None = None,
                   scan: ViewScanSettings | None = None, steady: tuple[int, float] | None = None
                   ) -> PreparedFrames:
    """Crop and project every usable frame; with ``camera`` localize the hip first (two passes).

    Without one, and with ``motion``, footage from a static camera gets the view prior of the
    walker's image motion (:func:`motion_view_prior`), from a camera looking down
    ``elevation_deg`` (None: level); pre-cropped silhouettes (OpenGait's), with ``scan``, the
    walk's scanned view (:func:`scan_walk`), and the crop's sideways offset the scan chose.
    ``steady`` (a window in frames, a tolerance) steadies the uncalibrated crops' rows
    (:func:`track.globalmotion.steady_extents`).
    """
    masks, fps = observation.masks, observation.fps
    valid = observation.valid.copy()
    geo = app.geometry()
    hip_track = view_prior = view_sigma = None
    if camera is not None:  # the hip filter twice: the second with the view's hip offset and the stature
        if len(camera.K) not in (1, len(masks)):
            raise DualgaitInputError(observation.source, f"{len(masks)} frames but {len(camera.K)} cameras")
        camera = camera.for_frames(len(masks))
        meas = measure(masks, valid, geo.hip_ratio, settings)
        hip_track = localize_hip(meas, camera, fps, rng, geo.hip_ratio, geo.height_ratio, settings)
        shift = geo.offset(geometric_view_deg(hip_track, camera)) * meas.height_px
        hip_track = localize_hip(meas, camera, fps, rng, geo.hip_ratio, geo.height_ratio, settings,
                                 x_offset=np.nan_to_num(shift), stature=hip_track.stature)
        centres, heights = calibrated_crops(hip_track, camera)
        view_prior = geometric_view_deg(hip_track, camera)
    else:
        centres, heights = extent_crops(masks, valid, geo.hip_ratio, geo.height_ratio, steady)
        if motion is not None:
            view_prior, view_sigma = motion_view_prior(observation, centres, heights, valid, motion,
                                                       elevation_deg or 0.0)
    valid &= np.isfinite(heights)
    if not valid.any():
        raise DualgaitInputError(observation.source, "no usable silhouette in any frame")
    used = np.flatnonzero(valid)
    kind = None if view_prior is None else CALIBRATED if view_sigma is None else IMAGE_MOTION
    if view_prior is None and scan is not None and observation.precropped:
        found = scan_walk(app, masks, centres, heights, used, fps, scan)
        if found is not None:
            view_prior, shift = found
            kind, view_sigma = VIEW_SCAN, np.where(np.isfinite(view_prior), scan.sigma_deg, np.nan)
            centres = sideways(centres, heights, shift)  # the walk cropped at the offset its scan chose
    appearances: list[Appearance | None] = [None] * len(masks)
    for t, obs in zip(used, observed(app, masks, centres, heights, used)):
        appearances[t] = obs
    return PreparedFrames(appearances, valid, view_prior, hip_track, camera, geo.hip_ratio, view_sigma,
                          kind)


def observed(app: AppearanceModel, masks: np.ndarray, centres: np.ndarray, heights: np.ndarray,
             frames: np.ndarray) -> list[Appearance]:
    """The ``frames``' silhouettes cropped at their ``centres`` to their ``heights``, as the filter
    sees them (projected all at once)."""
    if not len(frames):
        return []
    return app.observe_many([signed_crop(app, masks[t], centres[t], heights[t]) for t in frames])


def sideways(centres: np.ndarray, heights: np.ndarray, shift: float) -> np.ndarray:
    """Crop centres (F, 2) moved ``shift`` statures (``heights``, pixels) to the right."""
    return centres + np.column_stack([shift * heights, np.zeros(len(heights))])


def scan_walk(app: AppearanceModel, masks: np.ndarray, centres: np.ndarray, heights: np.ndarray,
              usable: np.ndarray, fps: float, settings: ViewScanSettings) -> tuple[np.ndarray, float] | None:
    """The walk's view from all of its silhouettes (:mod:`track.viewscan`): every
    ``frame_step``-th of the ``usable`` frames, cropped at ``centres`` and ``heights`` moved
    sideways by each of ``settings.shifts`` (statures), and the best view path over them all
    (:func:`track.viewscan.scan_path`); its path at every frame from the first usable one to the
    last (NaN elsewhere), and its offset. None with too few frames to score."""
    settings.validate()
    scored = usable[::max(settings.frame_step, -(-len(usable) // settings.max_frames))]
    crops = [observed(app, masks, sideways(centres, heights, shift), heights, scored)
             for shift in settings.shifts]
    found = scan_path(app, crops, scored / float(fps), settings)
    if found is None:
        return None
    path, crop = found
    return path.at(scored, int(usable[0]), int(usable[-1]), len(masks)), float(settings.shifts[crop])


class FramePreparer:
    """:func:`prepare_frames` for live use, one mask at a time.

    Without a camera each frame is prepared exactly as :func:`prepare_frames` prepares it.
    With one (a static camera's single calibration, or one per frame) the hip filter runs a
    single causal pass: the crop is the filtered hip with the stature measured so far, the
    view prior uses the filter's walking direction, its spread widened by the direction's; on a
    walk's first frames, whose direction is still a guess (``settings.direction_known_deg``),
    there is none.
    """

    def __init__(self, app: AppearanceModel, camera: CameraTrack | None, fps: float,
                 rng: np.random.Generator, settings: HipFilterSettings = HipFilterSettings()):
        self.app, self.camera, self.fps, self.settings = app, camera, fps, settings
        self.geo = app.geometry()
        self.flags: dict[int, str] = {}
        self.valid: list[bool] = []
        self.projections: list[np.ndarray] = []  # B^T y per frame (NaN where not used), for the result
        self.hips: list[np.ndarray] = []
        self.directions: list[float] = []
        self.statures: list[float] = []
        self.view_priors: list[tuple[float, float]] = []  # deg and widening per frame (NaN: none)
        self.hip_filter = None if camera is None else HipFilter(camera, fps, rng, self.geo.hip_ratio,
                                                                 self.geo.height_ratio, settings)

    def _camera_index(self, t: int) -> int:
        n = len(self.camera.K)
        if n == 1:
            return 0
        if t >= n:
            raise ValueError(f"frame {t} but the camera has {n} calibrations")
        return t

    def prepare(self, mask: np.ndarray) -> tuple[Appearance | None, ViewPrior | None]:
        """The next frame's appearance (None if not usable) and its view prior if calibrated."""
        t = len(self.valid)
        why = check_silhouette(mask)
        if why is not None:
            self.flags[t] = why
        if self.camera is None:  # the crop prepare_frames makes, for this one frame
            centre, height = extent_crops(mask[None], np.array([why is None]), self.geo.hip_ratio,
                                          self.geo.height_ratio)
            ok = bool(np.isfinite(height[0]))
            self.valid.append(ok)
            obs, view_prior = (appearance_of(self.app, mask, centre[0], height[0]) if ok else None), None
        else:
            obs, view_prior = self._prepare_calibrated(t, mask, why is None)
        self.projections.append(np.full(self.app.basis.shape[1], np.nan) if obs is None else obs.y_basis)
        self.view_priors.append((np.nan, np.nan) if view_prior is None else (view_prior.deg,
                                                                             view_prior.widen_deg))
        return obs, view_prior

    def _prepare_calibrated(self, t: int, mask: np.ndarray, usable: bool
                            ) -> tuple[Appearance | None, ViewPrior | None]:
        i = self._camera_index(t)
        got = measure_one(mask, self.geo.hip_ratio, self.settings) if usable else None
        hip2d, foot2d, h = got if got is not None else (np.full(2, np.nan), np.full(2, np.nan), np.nan)
        out = self.hip_filter.step(i, hip2d, foot2d, h)
        if out is None:
            self.valid.append(False)
            self.hips.append(np.full(3, np.nan))
            self.directions.append(np.nan)
            return None, None
        hip, direction = out[0], self.hip_filter.direction
        self.hips.append(hip)
        self.directions.append(direction)
        cam = CameraTrack(*(a[i:i + 1] for a in (self.camera.K, self.camera.R, self.camera.t)),
                          self.camera.image_size)
        uv, z = cam.project(hip[None, None])
        if got is not None:
            self.statures.append(h * z[0, 0] / cam.K[0, 0, 0] / self.geo.height_ratio)
        eye = -cam.R[0].T @ cam.t[0]
        spread = self.hip_filter.direction_spread_deg
        view_prior = ViewPrior(float(body_view_deg(hip[None], np.array([direction]), eye[None])[0]),
                               widen_deg=spread) if spread <= self.settings.direction_known_deg else None
        ok = got is not None and bool(self.statures)
        self.valid.append(ok)
        if not ok:
            return None, view_prior
        height = float(np.median(self.statures)) * cam.K[0, 0, 0] / z[0, 0]
        return appearance_of(self.app, mask, uv[0, 0], height), view_prior

    def frames(self, masks: np.ndarray) -> PreparedFrames:
        """The record of the frames prepared so far, for the result (the appearances' projections
        on the pixel basis kept, not the appearances)."""
        valid = np.array(self.valid, dtype=bool)
        projections = np.stack(self.projections)
        if self.camera is None:
            return PreparedFrames([None] * len(valid), valid, projections=projections)
        n = len(valid)
        hips = np.array(self.hips)
        first = int(np.flatnonzero(np.isfinite(hips[:, 0]))[0])
        hips[:first] = hips[first]
        directions = np.array(self.directions)
        directions[:first] = directions[first]
        stature = float(np.median(self.statures)) if self.statures else float("nan")
        camera = self.camera.for_frames(n) if len(self.camera.K) == 1 else \
            CameraTrack(self.camera.K[:n], self.camera.R[:n], self.camera.t[:n], self.camera.image_size)
        hip_track = HipTrack(hips, np.zeros(n), np.unwrap(directions), stature)
        priors = np.array(self.view_priors, float).reshape(n, 2)
        return PreparedFrames([None] * n, valid, priors[:, 0], hip_track, camera, view_prior_kind=CALIBRATED,
                              projections=projections, view_prior_widen=priors[:, 1])

