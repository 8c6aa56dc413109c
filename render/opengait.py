"""Export silhouettes in OpenGait's layout, so gait-recognition tools can read our data.

OpenGait (Fan et al., CVPR 2023) reads ``ROOT/<subject>/<type>/<view>/<view>.pkl``,
each a pickled uint8 array (frames, 64, 64) of height-normalized,
centroid-centred silhouettes (its pretreatment). Here a training set's gait is
the subject, its shape the type and its view angle the view; a sequence is one
subject, type ``seq`` and its nearest training view.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import cv2
import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_path
from dualgait.render.silhouette import opengait_silhouette


def _write(path: Path, frames: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            pickle.dump(frames, fh, protocol=4)


def export_training(dataset: str | os.PathLike, out: str | os.PathLike) -> int:
    """Write every (gait, shape, view) pose sequence of a training set; returns files written."""
    from dualgait.render.dataset import load_training

    data = load_training(dataset)
    gaits = [str(g) for g in data.kinematics["gait_names"]]
    shapes = [c["name"] for c in data.manifest["characters"]]
    views = data.manifest["config"]["views"]
    count = 0
    for g, gait in enumerate(gaits):
        for s, shape in enumerate(shapes):
            for v, view in enumerate(views):
                name = f"{int(round(view)):03d}"
                frames = np.stack([opengait_silhouette(m) for m in data.masks[g, s, v]])
                _write(Path(out) / gait / shape / name / f"{name}.pkl", frames)
                count += 1
    return count


def export_sequence(sequence: str | os.PathLike, out: str | os.PathLike) -> int:
    """Write a rendered sequence's frames as one subject (its folder name), type ``seq``."""
    root = Path(sequence)
    files = sorted((root / "frames").glob("*.png"))
    if not files:
        raise DualgaitInputError(root, "no frames/*.png: not a rendered sequence")
    frames = np.stack([opengait_silhouette(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) > 127)
                       for f in files])
    view = "000"
    truth = root / "truth.npz"
    if truth.exists():
        with np.load(truth) as t:
            view = f"{int(round(float(np.median(t['view_deg'])) / 30.0) * 30) % 360:03d}"
    _write(Path(out) / root.name / "seq" / view / f"{view}.pkl", frames)
    return 1
