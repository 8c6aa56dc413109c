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
    from dualgait.render.io import load_npz, require_finite
    from dualgait.render.sequence import check_sequence

    root = Path(sequence)
    check_sequence(root)  # finished, and its frames all one render's
    files = sorted((root / "frames").glob("*.png"))
    if not files:
        raise DualgaitInputError(root, "no frames/*.png: not a rendered sequence")
    images = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]
    for f, image in zip(files, images):
        if image is None or image.shape != images[0].shape:
            raise DualgaitInputError(f, "not a silhouette image (unreadable, or another size)")
    frames = np.stack([opengait_silhouette(image > 127) for image in images])
    view = "000"
    truth = root / "truth.npz"
    if truth.exists():
        t = load_npz(truth, ("view_deg",), max_bytes=1 << 30, what="a sequence truth file")
        require_finite(truth, t, "view_deg")
        if t["view_deg"].dtype.kind not in "iuf" or t["view_deg"].size == 0:
            raise DualgaitInputError(truth, "view_deg holds no view angles")
        view = f"{int(round(float(np.median(t['view_deg'])) / 30.0) * 30) % 360:03d}"
    _write(Path(out) / root.name / "seq" / view / f"{view}.pkl", frames)
    return 1
