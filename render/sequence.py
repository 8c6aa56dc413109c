"""Test sequences as a camera would see them: a whole trial, full-frame silhouettes, truth.

The walker moves through the scene. A fixed camera stands ``distance``
metres from the middle of the walk, at a view angle relative to the mean
walking direction; an orbiting camera keeps ``distance`` from the walker and
turns around them at a constant rate, as if they walked in a circle
(HumanEva). ``truth.npz`` holds, per frame: ``joints`` (F, 15, 3) world
positions in metres with ``joint_names``, the cameras ``K``, ``R``, ``t``, the
``view_deg`` of the body relative to the camera, ``hip2d`` and ``hip3d``,
``heading`` (radians), ``cycles`` (true gait cycles, [start, end) frames),
``fps`` and the character's ``stature``; ``source_body`` (F, 15, 3) holds the
motion-capture joints of the source motion itself, hip-relative in its body
frame (metres): the kinematic truth that the character only renders.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.render.camera import Camera, body_view_deg, intrinsics, look_at
from dualgait.render.characters import load_character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_imwrite, atomic_savez
from dualgait.render.motion.artefacts import drop_artefacts
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.cycles import find_cycles, resample_motion
from dualgait.render.motion.fk import canonical_positions
from dualgait.render.motion.local import to_local, walking_heading
from dualgait.render.motion.skeletons import CANONICAL_JOINTS


@dataclass(frozen=True)
class SequenceCamera:
    """A fixed camera (``orbit_deg_s`` = 0) or one orbiting the walker."""

    view_deg: float = 90.0
    orbit_deg_s: float = 0.0
    distance: float = 6.0
    height_m: float = 1.2
    size: tuple[int, int] = (640, 480)  # width, height
    focal_px: float = 800.0


def parse_orbit(text: str) -> tuple[float, float]:
    """``START_DEG:DEG_PER_S`` -> (start, rate)."""
    try:
        start, rate = (float(x) for x in text.split(":"))
    except ValueError:
        raise DualgaitInputError(None, f"orbit must be START_DEG:DEG_PER_S, not {text!r}") from None
    return start, rate


def _cameras(hip: np.ndarray, heading: np.ndarray, fps: float, spec: SequenceCamera) -> list[Camera]:
    width, height = spec.size
    K = intrinsics(width, height, spec.focal_px)
    times = np.arange(hip.shape[0]) / fps
    cams = []
    if spec.orbit_deg_s == 0.0:
        centre = 0.5 * (hip.min(axis=0) + hip.max(axis=0))
        az = np.mean(heading) + np.radians(spec.view_deg)
        eye = centre + spec.distance * np.array([np.sin(az), 0.0, np.cos(az)])
        eye[1] = spec.height_m
        R, t = look_at(eye, centre)
        return [Camera(K, R, t, width, height)] * hip.shape[0]
    for k in range(hip.shape[0]):
        az = heading[k] + np.radians(spec.view_deg + spec.orbit_deg_s * times[k])
        eye = hip[k] + spec.distance * np.array([np.sin(az), 0.0, np.cos(az)])
        eye[1] = spec.height_m
        R, t = look_at(eye, hip[k])
        cams.append(Camera(K, R, t, width, height))
    return cams


def render_sequence(motion_path: str | os.PathLike, character_path: str | os.PathLike,
                    out: str | os.PathLike, camera: SequenceCamera = SequenceCamera(),
                    fps: float = 30.0, backend: str = "raster", progress: bool = True,
                    bone_map: str | os.PathLike | None = None) -> dict:
    """Render the whole trial into ``out``: ``frames/NNNNN.png`` and ``truth.npz``."""
    from dualgait.render.backends import get_backend
    from dualgait.render.retarget import retarget
    from dualgait.render.skinning import ground, skin
    from tqdm import tqdm

    if not fps > 0:
        raise DualgaitInputError(None, f"fps must be > 0, not {fps}")
    character = load_character(character_path, bone_map)
    source = drop_artefacts(read_bvh(motion_path))
    cycles = [c for c in find_cycles(source) if c.ok]
    if not cycles:
        raise DualgaitInputError(motion_path, "motion has no walking cycle")
    times = np.arange(0.0, source.n_frames - 1, source.fps / fps)
    motion = resample_motion(source, times, 1.0 / fps)
    pose = ground(character, retarget(motion, character))
    hip = pose.positions[:, character.joint("hip")]
    heading = walking_heading(motion)
    cams = _cameras(hip, heading, fps, camera)
    render = get_backend(backend)
    out = Path(out)
    frames_dir = out / "frames"
    try:
        frames_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DualgaitInputError(out, f"cannot write: {err.strerror or err}") from None
    for stale in frames_dir.glob("*.png"):  # a longer earlier run must not leave frames behind
        if not stale.stem.isdigit() or int(stale.stem) >= len(cams):
            stale.unlink()
    for k in tqdm(range(0, len(cams), 30), desc="render sequence", unit="x30 frames",
                  disable=not progress):
        sl = slice(k, k + 30)
        masks = render(skin(character, _slice(pose, sl)), character.faces, cams[sl],
                       closed=character.closed)
        for i, m in enumerate(masks):
            atomic_imwrite(frames_dir / f"{k + i:05d}.png", m.astype(np.uint8) * 255)
    idx = [character.joint(j) for j in CANONICAL_JOINTS]
    local = canonical_positions(to_local(motion).motion)
    hip2d = np.array([c.project(h)[0] for c, h in zip(cams, hip)])
    scale = fps / source.fps
    truth = {"joints": pose.positions[:, idx], "joint_names": np.array(CANONICAL_JOINTS),
             "K": np.array([c.K for c in cams]), "R": np.array([c.R for c in cams]),
             "t": np.array([c.t for c in cams]), "image_size": np.array(camera.size),
             "view_deg": body_view_deg(hip, heading, np.array([c.center for c in cams])),
             "hip2d": hip2d, "hip3d": hip,
             "heading": heading, "source_body": local - local[:, :1], "fps": np.float64(fps),
             "stature": np.float64(character.stature),
             "cycles": np.array([[c.start * scale, c.end * scale] for c in cycles]),
             "motion": np.array(os.fspath(motion_path)), "character": np.array(character.name)}
    atomic_savez(out / "truth.npz", **truth)
    return {"frames": len(cams), "out": str(out), "cycles": len(cycles)}


def _slice(pose, sl: slice):
    from dualgait.render.retarget import PosedSkeleton

    return PosedSkeleton(pose.rotations[sl], pose.positions[sl])
