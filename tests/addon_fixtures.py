"""A tracker result folder for the Blender add-on tests.

:func:`make_result` renders a short sequence (``render sequence``: an orbiting
camera, 2 s of the first default gait on a shipped character), tracks it with
the tracker (alg3) and writes the result folder as ``dualgait track`` does.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from dualgait.assets import default_motions
from dualgait.render.characters import default_characters
from dualgait.render.motion.bvh import read_bvh, write_bvh
from dualgait.render.sequence import SequenceCamera, render_sequence
from dualgait.track.evaluate import evaluate, json_safe, load_truth
from dualgait.track.globalmotion import load_camera
from dualgait.track.observe import from_arrays
from dualgait.track.result import save_result
from dualgait.track.tracker import GaitTracker

FPS = 30.0
SOURCE_FRAMES = 240  # 2 s of the 120 fps default gait: one whole cycle, 60 frames at 30 fps
CHARACTER = 3  # male_average
FLAGGED = 7  # blanked: the tracker flags it (evaluate still scores it)


def _short_walk(out: Path) -> Path:
    motion = read_bvh(default_motions()[0])
    path = out / "walk.bvh"
    write_bvh(motion.take(slice(0, SOURCE_FRAMES)), path)
    return path


def make_result(tmp_path: str | Path, model, calibrated: bool = True) -> tuple[Path, Path]:
    """Render a sequence into ``tmp_path``, track it with alg3, and write the result folder.

    Returns ``(result_dir, truth_path)``. Frame :data:`FLAGGED` is blanked, so
    the tracker flags it and bridges it; ``calibrated=False`` tracks without
    the camera (no global motion), as for a video of unknown geometry. A
    calibrated result is evaluated, so it has ``evaluation.json``.
    """
    tmp_path = Path(tmp_path)
    tmp_path.mkdir(parents=True, exist_ok=True)
    bvh = _short_walk(tmp_path)
    seq = tmp_path / "sequence"
    render_sequence(bvh, default_characters()[CHARACTER], seq, SequenceCamera(view_deg=90, orbit_deg_s=20),
                    fps=FPS, progress=False)
    masks = np.array([cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) > 127
                      for p in sorted((seq / "frames").glob("*.png"))])
    masks[FLAGGED] = False
    obs = from_arrays(masks, FPS, str(seq / "frames"))
    camera = load_camera(seq / "truth.npz", len(masks)) if calibrated else None
    tracker = GaitTracker(model, algorithm="alg3", n_particles=150, random_state=0)
    result = tracker.track(obs, camera=camera)
    out = save_result(result, tmp_path / "result", masks)
    if calibrated:
        report = evaluate(result, load_truth(seq / "truth.npz"), model)
        (out / "evaluation.json").write_text(json.dumps(json_safe(report)))
    return out, seq / "truth.npz"
