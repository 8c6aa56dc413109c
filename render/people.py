"""People in a scene: the subject's walk and distractors walking their own paths.

A distractor walks another motion (a default gait or the user's), at another
speed, in another direction, crossing the camera's view in front of or behind
the subject at a random moment. Its walking cycle is repeated (each repeat
moved on by the cycle's stride) so it walks for the whole sequence and its
truth is complete for every frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from dualgait.render.camera import Camera
from dualgait.render.characters import Character, load_character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.artefacts import drop_artefacts
from dualgait.render.motion.bvh import Motion, read_bvh
from dualgait.render.motion.cycles import find_cycles, resample_motion
from dualgait.render.motion.skeletons import CANONICAL_JOINTS
from dualgait.render.retarget import PosedSkeleton


@dataclass(frozen=True)
class DistractorSettings:
    """How distractors are drawn (all ranges uniform)."""

    speed: tuple[float, float] = (0.8, 1.25)  # playback rate: stride and cadence together
    front_m: tuple[float, float] = (0.8, 2.0)  # nearer to the camera than the subject by this
    behind_m: tuple[float, float] = (1.0, 4.0)  # farther than the subject by this
    lateral_m: float = 1.0  # crossing point off the subject's, along the image's x
    min_depth_m: float = 1.5  # never nearer to the camera than this
    crossing: tuple[float, float] = (0.2, 0.8)  # when they cross, as a share of the sequence
    min_cross_deg: float = 60.0  # their walking direction is at least this far from the subject's:
    # they cross its path (one walking alongside, the same way, is one blob with it to any tracker)


@dataclass(eq=False)
class Person:
    """One character walking one motion, posed in world coordinates for every frame."""

    character: Character
    pose: PosedSkeleton
    motion: str

    def joints(self) -> np.ndarray:
        """The 15 canonical joints (F, 15, 3), world metres."""
        return self.pose.positions[:, [self.character.joint(j) for j in CANONICAL_JOINTS]]

    def frames(self, sl: slice) -> PosedSkeleton:
        return PosedSkeleton(self.pose.rotations[sl], self.pose.positions[sl])


def walk_motion(path: str | os.PathLike, fps: float, speed: float = 1.0) -> tuple[Motion, Motion]:
    """The cleaned source motion of ``path`` and it resampled to ``fps``, played ``speed`` x faster."""
    source = drop_artefacts(read_bvh(path))
    times = np.arange(0.0, source.n_frames - 1, speed * source.fps / fps)
    return source, resample_motion(source, times, 1.0 / fps)


def first_cycle(source: Motion, step: float, name: str = "motion") -> tuple[int, int]:
    """[start, end) of the source's first good walking cycle, in frames resampled every ``step``."""
    cycles = [c for c in find_cycles(source) if c.ok]
    if not cycles:
        raise DualgaitInputError(name, "motion has no walking cycle")
    return int(round(cycles[0].start / step)), int(round(cycles[0].end / step))


def looped(pose: PosedSkeleton, cycle: tuple[int, int], hip: int, n_frames: int,
           phase: int) -> PosedSkeleton:
    """``n_frames`` of ``pose`` walking ``cycle`` ([start, end) frames) over and over, from ``phase``."""
    start, end = cycle
    end = min(end, pose.positions.shape[0] - 1)
    length = end - start
    if length < 2:
        raise ValueError(f"cycle {cycle} is too short to repeat")
    stride = pose.positions[end, hip] - pose.positions[start, hip]
    stride[1] = 0.0
    k = phase % length + np.arange(n_frames)
    idx, rep = start + k % length, k // length
    return PosedSkeleton(pose.rotations[idx],
                         pose.positions[idx] + rep[:, None, None] * stride)


def yaw_matrix(angle: float) -> np.ndarray:
    """Rotation about +Y taking +Z towards +X by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def moved(pose: PosedSkeleton, rotation: np.ndarray, shift: np.ndarray) -> PosedSkeleton:
    """The pose turned by ``rotation`` about the origin, then shifted by ``shift``."""
    return PosedSkeleton(rotation @ pose.rotations, pose.positions @ rotation.T + shift)


def subject_heading(hip: np.ndarray, k: int) -> float:
    """The subject's walking direction at frame ``k`` (radians, as ``atan2(dx, dz)``: +Z is 0),
    from its hip about a second around it (or its whole path)."""
    a, b = max(0, k - 15), min(len(hip) - 1, k + 15)
    step = hip[b] - hip[a] if b > a else hip[-1] - hip[0]
    return float(np.arctan2(step[0], step[2]))


def make_distractors(n: int, motions: Sequence[str | os.PathLike],
                     characters: Sequence[Character | str | os.PathLike], subject_hip: np.ndarray,
                     cameras: Sequence[Camera], fps: float, rng: np.random.Generator,
                     settings: DistractorSettings = DistractorSettings()) -> list[Person]:
    """``n`` people crossing the view, alternately behind and in front of the subject, each
    walking at least ``min_cross_deg`` off the subject's direction (so they cross its path).

    ``subject_hip`` (F, 3) is the subject's hip per frame and ``cameras`` the
    camera per frame; each distractor's hip is, at its crossing frame, beside
    the subject's (within ``lateral_m`` along the image's x) and nearer to or
    farther from the camera.
    """
    from dualgait.render.retarget import retarget
    from dualgait.render.skinning import ground

    if n < 0:
        raise ValueError(f"n (distractors) must be >= 0, not {n}")
    if n and (not motions or not characters):
        raise ValueError("distractors need at least one motion and one character")
    n_frames = subject_hip.shape[0]
    people, loaded = [], {}
    for i in range(n):
        path = motions[rng.integers(len(motions))]
        pick = int(rng.integers(len(characters)))
        if pick not in loaded:  # paths are loaded when first drawn
            c = characters[pick]
            loaded[pick] = c if isinstance(c, Character) else load_character(c)
        character = loaded[pick]
        speed = rng.uniform(*settings.speed)
        source, motion = walk_motion(path, fps, speed)
        cycle = first_cycle(source, speed * source.fps / fps, str(path))
        hip = character.joint("hip")
        pose = ground(character, retarget(motion, character))
        pose = looped(pose, cycle, hip, n_frames, int(rng.integers(1 << 16)))
        stride = pose.positions[-1, hip] - pose.positions[0, hip]
        away = np.radians(settings.min_cross_deg)
        off = rng.uniform(away, 2 * np.pi - away)
        k = int(rng.uniform(*settings.crossing) * (n_frames - 1))
        turn = yaw_matrix(subject_heading(subject_hip, k) + off - np.arctan2(stride[0], stride[2]))
        cam = cameras[k]
        forward = cam.R[2] * [1.0, 0.0, 1.0]
        forward /= np.linalg.norm(forward)
        right = cam.R[0] * [1.0, 0.0, 1.0]
        right /= np.linalg.norm(right)
        eye = cam.center * [1.0, 0.0, 1.0]
        at = subject_hip[k] * [1.0, 0.0, 1.0]
        depth = float((at - eye) @ forward)
        if i % 2 == 0:  # behind the subject
            depth += rng.uniform(*settings.behind_m)
        else:
            depth -= rng.uniform(*settings.front_m)
        depth = max(depth, settings.min_depth_m)
        cross = eye + depth * forward + ((at - eye) @ right
                                         + rng.uniform(-1, 1) * settings.lateral_m) * right
        placed_hip = turn @ pose.positions[k, hip]
        shift = cross - placed_hip * [1.0, 0.0, 1.0]
        people.append(Person(character, moved(pose, turn, shift), Path(path).stem))
    return people
