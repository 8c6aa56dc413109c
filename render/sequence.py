"""Test sequences as a camera would see them: a whole trial, full-frame silhouettes, truth.

The walker moves through the scene. Cameras (:class:`SequenceCamera`):
``view_deg`` alone, a fixed camera ``distance`` metres from the middle of the
walk at a view angle relative to the mean walking direction; ``orbit_deg_s``,
one that keeps ``distance`` from the walker and turns around them, as if they
walked in a circle (HumanEva); ``camera_at`` (and ``look_at``), a camera fixed
in the world; ``static_view_deg``, a fixed camera placed so the walker crosses
its view and is seen from that body view angle at the middle of the walk,
from ``height_m`` or looking down ``elevation_deg``.

``truth.npz`` holds, per frame: ``joints`` (F, 15, 3) world positions in
metres with ``joint_names``, the cameras ``K``, ``R``, ``t`` and
``image_size`` (width, height), the ``view_deg`` of the body relative to the
camera and the camera's ``elevation_deg`` seen from the hip, ``hip2d`` and
``hip3d``, ``heading`` (radians), ``cycles`` (true gait cycles, [start, end)
frames), ``fps`` and the character's ``stature``; ``source_body`` (F, 15, 3)
the motion-capture joints of the source motion itself, hip-relative in its body
frame (metres): the kinematic truth that the character only renders. The
subject's visibility: ``visible`` (share of its whole silhouette that is in the
image and not hidden by anyone), ``in_image`` (any of it in the image),
``cut`` (its silhouette touches the image's edge), ``box`` (x0, y0, x1, y1 of
its visible mask in pixel-edge coordinates, NaN when none). For every person,
the subject first (``subject`` = 0) and then the distractors: ``people_joints``
(P, F, 15, 3), ``people_box`` (P, F, 4), ``people_visible`` (P, F) and
``people_motion`` (P,) motion names.

``sequence.json`` records what the folder is made of: written first with
``"state": "rendering"`` and the settings and inputs (before the first frame,
with any earlier ``truth.npz`` removed), and again at the end with
``"state": "done"`` and the sha256 of every frame, mask and video; ``truth.npz``
comes last. A killed render leaves a folder that :func:`check_sequence` (used by
every reader of frames or truth) refuses until a re-run completes it.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from dualgait.render.camera import Camera, body_view_deg, elevation_deg, intrinsics, look_at, static_eye
from dualgait.render.characters import Character, load_character
from dualgait.render.errors import DualgaitInputError, DualgaitWriteError
from dualgait.render.io import atomic_imwrite, atomic_savez, atomic_write_text
from dualgait.render.motion.cycles import find_cycles
from dualgait.render.motion.fk import canonical_positions
from dualgait.render.motion.local import to_local, walking_heading
from dualgait.render.motion.skeletons import CANONICAL_JOINTS

CHUNK = 30  # frames skinned and rendered at once
SEQUENCE_FORMAT = "dualgait-sequence"
SEQUENCE_VERSION = 1


@dataclass(frozen=True)
class SequenceCamera:
    """Where the camera is (see the module docstring) and its intrinsics.

    ``subject_px``, where given, replaces ``focal_px`` by the focal length at
    which the subject's stature, upright on the floor at the middle of the walk,
    spans that many pixels (from above too: the foreshortening is included).
    """

    view_deg: float = 90.0
    orbit_deg_s: float = 0.0
    distance: float = 6.0
    height_m: float = 1.2
    size: tuple[int, int] = (640, 480)  # width, height
    focal_px: float = 800.0
    camera_at: tuple[float, float, float] | None = None
    look_at: tuple[float, float, float] | None = None
    static_view_deg: float | None = None
    elevation_deg: float | None = None
    subject_px: float | None = None


@dataclass(frozen=True)
class SceneSpec:
    """What is in the footage besides the subject, and how it looks.

    ``background``: an image or a video (frames in turn, looping) -> an RGB
    composite ``video.mp4``; ``distractors`` other people walking
    ``distractor_motions`` (default: the embedded default gaits other than the
    subject's) as ``distractor_characters`` (default: the shipped characters
    other than the subject's); ``noise``, ``blur``, ``drift`` (None: the
    defaults of :class:`~dualgait.render.footage.FootageSettings`) need a
    background; ``seed`` fixes everything drawn at random.
    """

    background: str | None = None
    distractors: int = 0
    distractor_motions: tuple[str, ...] = field(default_factory=tuple)
    distractor_characters: tuple[str, ...] = field(default_factory=tuple)
    noise: float | None = None
    blur: float | None = None
    drift: float | None = None
    seed: int = 0


def parse_orbit(text: str) -> tuple[float, float]:
    """``START_DEG:DEG_PER_S`` -> (start, rate)."""
    try:
        start, rate = (float(x) for x in text.split(":"))
    except ValueError:
        raise DualgaitInputError(None, f"orbit must be START_DEG:DEG_PER_S, not {text!r}") from None
    return start, rate


def _look(eye: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.asarray(target, float) - eye
    if np.linalg.norm(d) < 1e-6 or np.linalg.norm(d * [1, 0, 1]) < 1e-3 * np.linalg.norm(d):
        raise ValueError(f"look_at {tuple(np.round(target, 3))} must differ from camera_at "
                         f"{tuple(np.round(eye, 3))} and not be straight above or below it")
    return look_at(eye, target)


def _extrinsics(hip: np.ndarray, heading: np.ndarray, fps: float, spec: SequenceCamera
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    n = hip.shape[0]
    mid = n // 2
    if spec.camera_at is not None:
        target = hip[mid] if spec.look_at is None else np.asarray(spec.look_at, float)
        return [_look(np.asarray(spec.camera_at, float), target)] * n
    if spec.static_view_deg is not None:
        eye = static_eye(hip[mid], float(heading[mid]), spec.static_view_deg, spec.distance,
                         height_m=None if spec.elevation_deg is not None else spec.height_m,
                         elevation_deg=spec.elevation_deg)
        return [_look(eye, hip[mid])] * n
    if spec.orbit_deg_s == 0.0:
        centre = 0.5 * (hip.min(axis=0) + hip.max(axis=0))
        az = np.mean(heading) + np.radians(spec.view_deg)
        eye = centre + spec.distance * np.array([np.sin(az), 0.0, np.cos(az)])
        eye[1] = spec.height_m
        return [look_at(eye, centre)] * n
    times = np.arange(n) / fps
    out = []
    for k in range(n):
        az = heading[k] + np.radians(spec.view_deg + spec.orbit_deg_s * times[k])
        eye = hip[k] + spec.distance * np.array([np.sin(az), 0.0, np.cos(az)])
        eye[1] = spec.height_m
        out.append(look_at(eye, hip[k]))
    return out


def sequence_cameras(hip: np.ndarray, heading: np.ndarray, fps: float, spec: SequenceCamera,
                     stature: float) -> list[Camera]:
    """One camera per frame for a walker whose hip (F, 3) and heading (F,) are given."""
    width, height = spec.size
    if width < 1 or height < 1:
        raise ValueError(f"size must be positive, not {spec.size}")
    extr = _extrinsics(hip, heading, fps, spec)
    focal = spec.focal_px
    if spec.subject_px is not None:
        if not spec.subject_px > 0:
            raise ValueError(f"subject_px must be > 0, not {spec.subject_px}")
        R, t = extr[len(extr) // 2]
        foot = hip[len(extr) // 2] * [1.0, 0.0, 1.0]
        ends = np.stack([foot, foot + [0.0, stature, 0.0]]) @ R.T + t  # floor and crown, camera frame
        if ends[:, 2].min() <= 0:
            raise ValueError("subject_px: the subject is behind the camera at the middle of the walk")
        focal = spec.subject_px / abs(ends[1, 1] / ends[1, 2] - ends[0, 1] / ends[0, 2])
    if not focal > 0:
        raise ValueError(f"focal_px must be > 0, not {focal}")
    K = intrinsics(width, height, focal)
    cache: dict[int, Camera] = {}
    return [cache.setdefault(id(e), Camera(K, e[0], e[1], width, height)) for e in extr]


def full_area(vertices: np.ndarray, faces: np.ndarray, camera: Camera, closed: bool,
              limit: int = 512) -> float:
    """Pixels the silhouette would cover on an unbounded image sensor (its parts outside too).

    Rendered on a canvas around the projected mesh, at most ``limit`` pixels on
    a side (coarser for larger silhouettes: about 1 % area error at 512 px).
    """
    from dualgait.render.backends.raster import NEAR_M, render_masks

    uv, z = camera.project(vertices)
    front = z > NEAR_M
    if not front.any():
        return 0.0
    lo = np.floor(uv[front].min(axis=0)) - 1
    hi = np.ceil(uv[front].max(axis=0)) + 1
    size = hi - lo
    scale = min(1.0, limit / float(size.max()))
    K = camera.K.copy()
    K[:2, :2] *= scale
    K[:2, 2] = (K[:2, 2] - lo) * scale
    w, h = (max(1, int(np.ceil(s * scale))) for s in size)
    canvas = Camera(K, camera.R, camera.t, w, h)
    return float(render_masks(vertices[None], faces, [canvas], closed=closed)[0].sum()) / scale**2


def _extent(vertices: np.ndarray, camera: Camera) -> str:
    """Where a mesh's projection lies: "inside" the image, "out"side it, or "across" its edge."""
    from dualgait.render.backends.raster import NEAR_M

    uv, z = camera.project(vertices)
    front = z > NEAR_M
    if not front.any():
        return "out"
    (x0, y0), (x1, y1) = uv[front].min(axis=0), uv[front].max(axis=0)
    if x1 < 0 or y1 < 0 or x0 > camera.width or y0 > camera.height:
        return "out"
    if front.all() and x0 >= 0 and y0 >= 0 and x1 <= camera.width and y1 <= camera.height:
        return "inside"
    return "across"


def visible_share(vertices: np.ndarray, character: Character, own: np.ndarray,
                  seen: np.ndarray, camera: Camera) -> float:
    """Share of a person's whole silhouette that the image shows: ``seen`` over its full area.

    ``own`` is the silhouette within the image, ``seen`` the part of it no one
    hides; the full area counts the parts outside the image too.
    """
    seen_px = float(seen.sum())
    where = _extent(vertices, camera) if seen_px else "out"
    if where == "out":
        return 0.0
    area = float(own.sum()) if where == "inside" else \
        full_area(vertices, character.faces, camera, character.closed)
    return min(seen_px / area, 1.0) if area > 0 else 0.0


def _box(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return np.full(4, np.nan)
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], float)


def _touches_edge(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _make_dir(path: Path) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DualgaitWriteError(path, f"cannot write: {err.strerror or err}") from None


def _prepare_dir(path: Path, n_frames: int) -> None:
    _make_dir(path)
    for stale in path.glob("*.png"):  # a longer earlier run must not leave frames behind
        if not stale.stem.isdigit() or int(stale.stem) >= n_frames:
            stale.unlink()


def _remove_composite(out: Path) -> None:
    for name in ("video.mp4", "preview.png"):
        (out / name).unlink(missing_ok=True)
    if (out / "masks").is_dir():
        for stale in (out / "masks").glob("*.png"):
            stale.unlink()
        if not any((out / "masks").iterdir()):
            (out / "masks").rmdir()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _record(out: Path, record: dict) -> None:
    atomic_write_text(out / "sequence.json", json.dumps(record, indent=1) + "\n")


def _made_files(out: Path) -> dict[str, str]:
    """sha256 of every frame, mask and video of the folder, by path relative to it."""
    files = sorted(out.glob("frames/*.png")) + sorted(out.glob("masks/*.png")) + \
        [f for f in (out / "video.mp4", out / "preview.png") if f.is_file()]
    return {f.relative_to(out).as_posix(): _sha256(f) for f in files}


def check_sequence(folder: str | os.PathLike) -> dict | None:
    """Refuse a ``render sequence`` folder that is unfinished or whose frames are not all those
    its ``sequence.json`` lists (a folder without one, not made by ``render sequence``, passes).
    Returns the record (None for such a folder)."""
    root = Path(folder)
    where = root / "sequence.json"
    if not where.is_file():
        return None
    try:
        record = json.loads(where.read_text())
        state, made = record["state"], record.get("files", {})
        if not isinstance(made, dict):
            raise TypeError(made)
    except (OSError, ValueError, UnicodeDecodeError, KeyError, TypeError):
        raise DualgaitInputError(where, "damaged sequence record; render the sequence again") from None
    if state != "done":
        raise DualgaitInputError(root, "an unfinished render sequence (killed?); render it again "
                                 "to finish it")
    present = {f.relative_to(root).as_posix() for f in root.glob("frames/*.png")}
    if present != {k for k in made if k.startswith("frames/")}:
        odd = sorted(present ^ {k for k in made if k.startswith("frames/")})[0]
        raise DualgaitInputError(root / odd, "frame not in the sequence's record, or missing (a mix "
                                 "of two renders?); render the sequence again")
    for name in sorted(present):
        if _sha256(root / name) != made[name]:
            raise DualgaitInputError(root / name, "frame differs from the one the sequence "
                                     "recorded; render the sequence again")
    return record


def static_camera(record: dict | None) -> bool:
    """Whether a sequence record's camera stays put in the world: ``--camera-at``,
    ``--static-view``, or ``--view`` without an orbit (a camera at the middle of the walk)."""
    camera = ((record or {}).get("settings") or {}).get("camera") or {}
    if not camera:
        return False
    return (camera.get("camera_at") is not None or camera.get("static_view_deg") is not None
            or not camera.get("orbit_deg_s"))


def default_motions() -> list[Path]:
    """The embedded default gaits (``assets/motions``), sorted by name."""
    return sorted((Path(__file__).resolve().parents[1] / "assets" / "motions").glob("*.bvh"))


def _others(chosen: Path, pool: list[Path]) -> list[Path]:
    rest = [p for p in pool if p.resolve() != chosen.resolve()]
    return rest or pool


def render_sequence(motion_path: str | os.PathLike, character_path: str | os.PathLike,
                    out: str | os.PathLike, camera: SequenceCamera = SequenceCamera(),
                    fps: float = 30.0, backend: str = "raster", progress: bool = True,
                    bone_map: str | os.PathLike | None = None,
                    scene: SceneSpec = SceneSpec()) -> dict:
    """Render the whole trial into ``out``: ``frames/NNNNN.png`` and ``truth.npz``.

    With ``scene.background`` also ``video.mp4`` (the RGB composite),
    ``masks/NNNNN.png`` (the subject's visible mask in it) and ``preview.png``
    (a few composite frames with every person's box, over the masks).
    """
    from dualgait.render.backends import get_backend
    from dualgait.render.characters import default_characters
    from dualgait.render.people import Person, make_distractors, walk_motion
    from dualgait.render.retarget import retarget
    from dualgait.render.skinning import ground, skin, skin_matrix
    from tqdm import tqdm

    if not fps > 0:
        raise DualgaitInputError(None, f"fps must be > 0, not {fps}")
    if scene.background is None and any(x is not None for x in (scene.noise, scene.blur, scene.drift)):
        raise ValueError("noise, blur and drift apply to a composite: give a background")
    character = load_character(character_path, bone_map)
    source, motion = walk_motion(motion_path, fps)
    cycles = [c for c in find_cycles(source) if c.ok]
    if not cycles:
        raise DualgaitInputError(motion_path, "motion has no walking cycle")
    pose = ground(character, retarget(motion, character))
    hip = pose.positions[:, character.joint("hip")]
    heading = walking_heading(motion)
    cams = sequence_cameras(hip, heading, fps, camera, character.stature)
    n = len(cams)
    people_seed, look_seed, noise_seed = np.random.SeedSequence(scene.seed).spawn(3)
    people = [Person(character, pose, Path(motion_path).stem)]
    if scene.distractors:
        motions = [Path(p) for p in scene.distractor_motions] or _others(Path(motion_path),
                                                                          default_motions())
        chars = [Path(p) for p in scene.distractor_characters] \
            or _others(Path(character_path), default_characters())
        people += make_distractors(scene.distractors, motions, chars, hip, cams, fps,
                                   np.random.default_rng(people_seed))
    render = get_backend(backend)
    out = Path(out)
    frames_dir, masks_dir = out / "frames", out / "masks"
    settings = {"motion": os.fspath(motion_path), "motion_sha256": _sha256(Path(motion_path)),
                "character": os.fspath(character_path), "character_sha256": _sha256(Path(character_path)),
                "camera": asdict(camera), "fps": fps, "backend": backend,
                "bone_map": None if bone_map is None else os.fspath(bone_map), "scene": asdict(scene)}
    record = {"format": SEQUENCE_FORMAT, "version": SEQUENCE_VERSION, "state": "rendering",
              "frames": n, "settings": settings}
    compositor = _Compositor(out, people, scene, fps, cams[0], n, look_seed, noise_seed) \
        if scene.background is not None or len(people) > 1 else None
    weights = [skin_matrix(p.character) for p in people]
    visible = np.zeros((len(people), n))
    boxes = np.full((len(people), n, 4), np.nan)
    in_image, cut = np.zeros(n, bool), np.zeros(n, bool)
    ok = False
    try:
        _make_dir(out)
        _record(out, record)  # what the folder is being made of, before any frame
        (out / "truth.npz").unlink(missing_ok=True)
        _prepare_dir(frames_dir, n)
        if compositor is not None and compositor.video is not None:
            _prepare_dir(masks_dir, n)
        else:  # an earlier composite in this folder would no longer match its truth
            _remove_composite(out)
        with tqdm(total=n, desc="render sequence", unit="frame", disable=not progress) as bar:
            for k in range(0, n, CHUNK):
                sl = slice(k, min(k + CHUNK, n))
                verts = [skin(p.character, p.frames(sl), w) for p, w in zip(people, weights)]
                masks = render(verts[0], character.faces, cams[sl], closed=character.closed)
                for i, mask in enumerate(masks):
                    f = k + i
                    atomic_imwrite(frames_dir / f"{f:05d}.png", mask.astype(np.uint8) * 255)
                    if compositor is None:
                        own = [mask]
                        seen = [mask]
                    else:
                        own, seen = compositor.frame(f, [v[i] for v in verts], cams[f], masks_dir)
                    for p, (o, s) in enumerate(zip(own, seen)):
                        visible[p, f] = visible_share(verts[p][i], people[p].character, o, s,
                                                      cams[f])
                        boxes[p, f] = _box(s)
                    in_image[f] = bool(own[0].any())
                    cut[f] = _touches_edge(own[0])
                    bar.update(1)
        ok = True
    finally:
        if compositor is not None:
            compositor.close(ok)
    idx = [character.joint(j) for j in CANONICAL_JOINTS]
    local = canonical_positions(to_local(motion).motion)
    eyes = np.array([c.center for c in cams])
    scale = fps / source.fps
    truth = {"joints": pose.positions[:, idx], "joint_names": np.array(CANONICAL_JOINTS),
             "K": np.array([c.K for c in cams]), "R": np.array([c.R for c in cams]),
             "t": np.array([c.t for c in cams]), "image_size": np.array(camera.size),
             "view_deg": body_view_deg(hip, heading, eyes), "elevation_deg": elevation_deg(hip, eyes),
             "hip2d": np.array([c.project(h)[0] for c, h in zip(cams, hip)]), "hip3d": hip,
             "heading": heading, "source_body": local - local[:, :1], "fps": np.float64(fps),
             "stature": np.float64(character.stature),
             "cycles": np.array([[c.start * scale, c.end * scale] for c in cycles]),
             "motion": np.array(os.fspath(motion_path)), "character": np.array(character.name),
             "visible": visible[0], "in_image": in_image, "cut": cut, "box": boxes[0],
             "subject": np.int64(0), "people_joints": np.stack([p.joints() for p in people]),
             "people_box": boxes, "people_visible": visible,
             "people_motion": np.array([p.motion for p in people]),
             "people_character": np.array([p.character.name for p in people]), "seed": np.int64(scene.seed)}
    if compositor is not None and compositor.video is not None:
        from dualgait.render.footage import write_footage_sheet

        write_footage_sheet(out, truth, out / "preview.png")
    _record(out, {**record, "state": "done", "files": _made_files(out)})
    atomic_savez(out / "truth.npz", **truth)  # last: a folder with truth.npz is finished
    return {"frames": n, "out": str(out), "cycles": len(cycles), "people": len(people),
            "video": compositor is not None and compositor.video is not None}


class _Compositor:
    """Per frame: the z-buffer of all people, and with a background the RGB composite."""

    def __init__(self, out: Path, people: list, scene: SceneSpec, fps: float, camera: Camera,
                 n_frames: int, look_seed: np.random.SeedSequence, noise_seed: np.random.SeedSequence):
        from dualgait.render.background import Background
        from dualgait.render.footage import (
            Cast,
            FootageSettings,
            SensorNoise,
            VideoWriter,
            illumination_gain,
            light_direction,
            random_palette,
        )

        defaults = FootageSettings()
        self.settings = FootageSettings(
            noise=defaults.noise if scene.noise is None else scene.noise,
            blur=defaults.blur if scene.blur is None else scene.blur,
            drift=defaults.drift if scene.drift is None else scene.drift)
        self.settings.validate()
        look = np.random.default_rng(look_seed)
        self.cast = Cast([p.character for p in people], [random_palette(look) for _ in people])
        self.light = light_direction(look)
        self.gain = illumination_gain(n_frames, fps, self.settings, look)
        self.noise = None
        if scene.background is not None and self.settings.noise > 0:
            self.noise = SensorNoise(camera.width, camera.height, self.settings.noise,
                                     np.random.default_rng(noise_seed))
        self.feet = [[p.character.joint("lfoot"), p.character.joint("rfoot")] for p in people]
        self.people = people
        self.background = self.video = None
        if scene.background is not None:
            self.background = Background(scene.background, camera.width, camera.height)
            self.video = VideoWriter(out / "video.mp4", fps, camera.width, camera.height)

    def frame(self, f: int, vertices: list[np.ndarray], camera: Camera, masks_dir: Path
              ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Each person's own silhouette and its visible part, (H, W) bool each."""
        from dualgait.render.backends.raster import render_fragments
        from dualgait.render.footage import finish, render_frame

        allv = np.concatenate(vertices).astype(np.float32, copy=False)
        if self.video is None:
            frags = render_fragments(allv, self.cast.faces, self.cast.owner, self.cast.n, camera,
                                     outward=self.cast.outward)
            owner = np.full(camera.width * camera.height, -1, np.int16)
            owner[frags.pixel] = self.cast.owner[frags.face]
            owner = owner.reshape(camera.height, camera.width)
        else:
            feet = np.array([p.pose.positions[f, j] for p, j in zip(self.people, self.feet)])
            image, owner, frags = render_frame(self.background.next(), self.cast, allv, feet,
                                               camera, self.light, self.settings)
            self.video.write(finish(image, self.gain[f], self.settings, self.noise))
            atomic_imwrite(masks_dir / f"{f:05d}.png", (owner == 0).astype(np.uint8) * 255)
        return list(frags.coverage), [owner == p for p in range(self.cast.n)]

    def close(self, ok: bool) -> None:
        if self.background is not None:
            self.background.close()
        if self.video is not None:
            self.video.close(keep=ok)
