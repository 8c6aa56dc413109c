"""The one call from a fitted model and a source of silhouettes to a :class:`TrackResult`."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dualgait.model.dual import DualGaitModel
    from dualgait.track.globalmotion import CameraTrack
    from dualgait.track.result import TrackResult


def track(model: "DualGaitModel | str | os.PathLike", source, algorithm: str = "alg3", seed: int = 0,
          camera: "CameraTrack | str | os.PathLike | None" = None, *, fps: float | None = None,
          focal: float | None = None, progress: bool = False, **params) -> "TrackResult":
    """Estimate the walk in ``source`` with ``model``: a :class:`TrackResult`.

    ``source`` is a video file, a folder of mask images, a sequence folder written by
    ``render sequence`` (its ``frames/``), or an (F, H, W) array of masks. ``camera`` is a
    calibration (a :class:`CameraTrack` or an .npz with K, R, t, such as a sequence's
    ``truth.npz``); without one the crop is each silhouette's box, and a camera with the focal
    length ``focal`` (pixels; default assumed) is fitted to put the estimate on the person in
    the footage (:mod:`track.placement`). ``params`` go to
    :class:`track.tracker.GaitTracker` (``n_particles``, ``n_init``, ``settings``, ``init_phase``, ...).
    """
    from dualgait.model.dual import DualGaitModel, load_model
    from dualgait.track.globalmotion import CameraTrack, load_camera
    from dualgait.track.observe import Observation, from_arrays, load_observation
    from dualgait.track.placement import place_results
    from dualgait.track.settings import DEFAULT_FPS
    from dualgait.track.tracker import GaitTracker

    if not isinstance(model, DualGaitModel):
        model = load_model(model)
    if isinstance(source, Observation):
        obs = source
    elif isinstance(source, (str, os.PathLike)):
        obs = load_observation(source, fps)  # a sequence folder stands for its frames/
    else:
        obs = from_arrays(np.asarray(source), DEFAULT_FPS if fps is None else fps)
    if camera is not None and not isinstance(camera, CameraTrack):
        camera = load_camera(camera, len(obs.masks))
    tracker = GaitTracker(model, algorithm=algorithm, random_state=seed, progress=progress, **params)
    result = tracker.track(obs, camera=camera)
    if camera is None:
        place_results([result], focal)
    return result
