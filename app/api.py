"""The Python API of dualgait: the whole pipeline in five calls (re-exported by ``dualgait``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from dualgait.track import run

if TYPE_CHECKING:
    from dualgait.model.dual import DualGaitModel
    from dualgait.track.evaluate import Truth
    from dualgait.track.result import TrackResult

PathLike = str | os.PathLike


def render_training(motions: Sequence[PathLike], characters: Sequence[PathLike], out: PathLike, *,
                    views: Sequence[float] | None = None, n_poses: int = 30, backend: str = "raster",
                    elevation: float = 0.0, workers: int = 1, force: bool = False,
                    progress: bool = True) -> Path:
    """Render a training set (gaits x characters x views x poses) into ``out``; returns ``out``.

    ``motions`` are BVH walks, ``characters`` rigged characters (``_rig.npz``, glTF, FBX,
    .blend); ``views`` in degrees (default every 30); resumes a killed job.
    """
    from dualgait.render.dataset import RenderConfig
    from dualgait.render.dataset import render_training as _render

    config = RenderConfig(n_poses=n_poses, backend=backend, elevation=elevation) if views is None else \
        RenderConfig(views=tuple(float(v) for v in views), n_poses=n_poses, backend=backend,
                     elevation=elevation)
    _render(motions, characters, out, config, workers=workers, force=force, progress=progress)
    return Path(out)


def fit(dataset: PathLike, *, gaits: int | Sequence[str] | None = None,
        shapes: int | Sequence[str] | None = None, kggm_centers: int = 10, vggm_centers: int = 20,
        ranks: tuple[int | None, int | None, int | None] = (None, None, None), pixel_rank: int = 500,
        progress: bool = True) -> "DualGaitModel":
    """Fit KGGM, VGGM, the view and gait manifolds and their map to a rendered training set."""
    from dualgait.model.fit import fit_dual_model
    from dualgait.model.kggm import KGGM
    from dualgait.model.vggm import VGGM
    from dualgait.render.dataset import load_training

    return fit_dual_model(load_training(dataset), gaits=gaits, shapes=shapes, kggm=KGGM(kggm_centers),
                          vggm=VGGM(vggm_centers, ranks=ranks, pixel_rank=pixel_rank), progress=progress)


def load_model(path: PathLike) -> "DualGaitModel":
    """A model file written by :func:`fit` (``DualGaitModel.save``)."""
    from dualgait.model.dual import load_model as _load

    return _load(path)


track = run.track  # also dualgait.track(...), the callable subpackage


def evaluate(result: "TrackResult | PathLike", truth: "Truth | PathLike",
             model: "DualGaitModel | PathLike | None" = None) -> dict:
    """ERR-I, ERR-II, MPJPE, PA-MPJPE and view error of ``result`` against a sequence's truth;
    with the model also the sequence's lower bound, the mean-gait oracle and the gait error."""
    from dualgait.model.dual import DualGaitModel
    from dualgait.track.evaluate import Truth, load_truth
    from dualgait.track.evaluate import evaluate as _evaluate
    from dualgait.track.result import TrackResult, load_result

    if not isinstance(result, TrackResult):
        result = load_result(result)
    truth_path = None
    if not isinstance(truth, Truth):
        truth_path, truth = truth, load_truth(truth)
    if model is not None and not isinstance(model, DualGaitModel):
        model = load_model(model)
    return _evaluate(result, truth, model, truth_path)
