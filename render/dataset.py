"""Training datasets: every gait x shape x view x pose silhouette, with shared kinematics.

On-disk format (``FORMAT``, version ``VERSION``), one folder:

- ``config.json``: the settings every shard was rendered with (written first);
- ``kinematics.npz``: per gait ``g`` and pose ``q`` of the source motion cycles:
  ``rotations`` (G, N, J, 3, 3) local joint rotations, ``channels`` (G, N, C)
  BVH channel values, ``offsets`` (G, J, 3) file units, ``joint_names``,
  ``joint_parents``, ``joint_channels`` (channel names per joint, space
  separated), ``end_site_parents`` (E,), ``end_site_offsets`` (G, E, 3),
  ``positions`` (G, N, 15, 3) canonical joints in the body
  frame (metres), ``canonical_joints``, ``unit_m``, ``phases`` (N,),
  ``gait_names``;
- ``shards/g{g:03d}_s{s:02d}.npz``: gait ``g`` on shape ``s``: ``masks``
  (V, N, 100, 60) normalized silhouettes (bit-packed along the width),
  ``hip2d`` (V, N, 2) and ``height_px`` (V, N) used to normalize, and the
  cameras ``K``, ``R``, ``t`` (V, N, ...) of every render;
- ``manifest.json`` (written last): inputs with sha256, versions, shard hashes.

Appearances are the signed distance transforms of the masks
(:func:`render.silhouette.signed_distance`), computed on load. Every file is
written atomically, so an interrupted job resumes where it stopped. A render
first records what the folder is being made of (``config.json``, the
in-progress marker) and removes ``manifest.json`` and any shard that is not
part of it, before the first shard is written: a killed render leaves a
folder that :func:`load_training` refuses and a re-run either completes, with
the same settings, or refuses. :func:`load_training` reads only shards that
the manifest lists, with its sha256 and its settings' key.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np
from dualgait.render.camera import DEFAULT_VIEWS, view_camera
from dualgait.render.characters import Character, load_character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_savez, atomic_write_text, load_npz, require_finite
from dualgait.render.motion.bvh import Motion, Skeleton
from dualgait.render.motion.cycles import GaitCycle
from dualgait.render.motion.fk import canonical_positions
from dualgait.render.motion.skeletons import CANONICAL_JOINTS
from dualgait.render.motion.walks import load_walk
from dualgait.render.silhouette import NORMALIZED_SHAPE, normalize_silhouette, signed_distance

FORMAT = "dualgait-training"
VERSION = 1


HIP_DECIMALS = 9  # camera targets in metres, rounded (see render_shard)
KINEMATICS_DECIMALS = 9  # kinematics.npz's computed numbers, rounded (see kinematics_arrays)


@dataclass(frozen=True)
class RenderConfig:
    """How training silhouettes are rendered and normalized."""

    views: tuple[float, ...] = tuple(float(v) for v in DEFAULT_VIEWS)
    n_poses: int = 30
    backend: str = "raster"
    shape: tuple[int, int] = NORMALIZED_SHAPE
    distance: float = 5.0
    elevation: float = 0.0
    image: tuple[int, int] = (200, 200)  # width, height
    focal_px: float = 500.0

    def key(self) -> str:
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:16]


def sha256_of(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def first_cycle(path: str | os.PathLike, n_poses: int) -> GaitCycle:
    """The first complete walking cycle of a motion file, or a clear error."""
    walk = load_walk(path, n_poses)
    if not walk.cycles:
        reasons = "; ".join(sorted({c.rejected for c in walk.candidates if c.rejected})) or \
            "no complete cycle"
        raise DualgaitInputError(path, f"motion has no walking cycle ({reasons})")
    return walk.cycles[0]


@lru_cache(maxsize=64)
def _cached_character(path: str, bone_map: str | None) -> Character:
    return load_character(path, bone_map)


@lru_cache(maxsize=64)
def _cached_cycle(path: str, n_poses: int) -> Motion:
    return first_cycle(path, n_poses).motion


def shard_name(gait: int, shape: int) -> str:
    return f"g{gait:03d}_s{shape:02d}.npz"


def render_shard(cycle: Motion, character: Character, config: RenderConfig) -> dict[str, np.ndarray]:
    """Normalized silhouettes (V, N, H, W) of one gait on one character, with their cameras."""
    from dualgait.render.backends import get_backend
    from dualgait.render.retarget import retarget
    from dualgait.render.skinning import ground, skin

    pose = ground(character, retarget(cycle, character))
    verts = skin(character, pose)
    # snapped to a nanometre: forward kinematics runs through BLAS, whose last bit can differ from
    # one process to the next, and the cameras are part of the shard's bytes wherever it renders
    hips = np.round(pose.positions[:, character.joint("hip")], HIP_DECIMALS)
    width, height = config.image
    cams = [view_camera(v, hips[q], config.distance, config.elevation, 0.0, width, height,
                        config.focal_px) for v in config.views for q in range(config.n_poses)]
    frames = np.tile(verts, (len(config.views), 1, 1))
    masks = get_backend(config.backend)(frames, character.faces, cams, closed=character.closed)
    nv, nq = len(config.views), config.n_poses
    projected = [c.project(hips[i % nq]) for i, c in enumerate(cams)]  # (pixel, depth) per render
    hip2d = np.array([uv for uv, _ in projected]).reshape(nv, nq, 2)
    depth = np.array([z for _, z in projected]).reshape(nv, nq)
    height_px = character.stature * config.focal_px / depth
    norm = np.stack([normalize_silhouette(m, h, s, config.shape) for m, h, s in
                     zip(masks, hip2d.reshape(-1, 2), height_px.ravel())]).reshape(nv, nq, *config.shape)
    return {"masks": np.packbits(norm, axis=-1), "hip2d": hip2d, "height_px": height_px,
            "K": np.array([c.K for c in cams]).reshape(nv, nq, 3, 3),
            "R": np.array([c.R for c in cams]).reshape(nv, nq, 3, 3),
            "t": np.array([c.t for c in cams]).reshape(nv, nq, 3),
            "config_key": np.array(config.key())}


@dataclass(frozen=True)
class ShardTask:
    """One shard to render: the motion of gait ``gait`` on the character of shape ``shape``."""

    gait: int
    shape: int
    motion: str
    character: str
    bone_map: str | None
    config: RenderConfig
    path: str  # the shard file, ``OUT/shards/g..._s...npz``

    @property
    def name(self) -> str:
        return Path(self.path).name


def render_shard_file(task: ShardTask) -> str:
    """Render one shard, write it atomically and return its sha256.

    A pure function of the task: the same inputs give the same bytes on any
    process or node, so the local pool, a Ray cluster and a resumed job agree.
    """
    data = render_shard(_cached_cycle(task.motion, task.config.n_poses),
                        _cached_character(task.character, task.bone_map), task.config)
    atomic_savez(task.path, **data)
    return sha256_of(task.path)


# A shard runner takes the shards still to render and yields (task, sha256, node) as each one
# finishes, in any order; ``node`` names the machine that rendered it (None: this one).
ShardRunner = Callable[[Sequence[ShardTask]], Iterable[tuple[ShardTask, str, "str | None"]]]


def local_runner(workers: int = 1) -> ShardRunner:
    """Render shards here: in this process, or a pool of ``workers`` processes."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, not {workers}")

    def run(tasks: Sequence[ShardTask]) -> Iterator[tuple[ShardTask, str, None]]:
        from dualgait.render.workers import process_pool

        if workers > 1 and len(tasks) > 1:
            ctx = get_context("spawn" if tasks[0].config.backend == "bpy" else "fork")
            with process_pool(workers, ctx, {Path(t.path).parent for t in tasks}) as pool:
                for task, digest in zip(tasks, pool.map(render_shard_file, tasks, chunksize=1)):
                    yield task, digest, None
        else:
            for task in tasks:
                yield task, render_shard_file(task), None

    return run


def _shard_ok(path: Path, config: RenderConfig) -> bool:
    """Whether a finished shard of these settings is at ``path`` (a resumed render keeps it)."""
    if not path.is_file():
        return False
    try:
        d = load_npz(path, SHARD_ARRAYS)
    except DualgaitInputError:
        return False
    return str(d["config_key"]) == config.key() and d["masks"].shape[:2] == (len(config.views),
                                                                             config.n_poses)


def kinematics_arrays(cycles: Sequence[GaitCycle], names: Sequence[str]) -> dict[str, np.ndarray]:
    """The ``kinematics.npz`` arrays for the training gaits (see the module docstring).

    Computed numbers are snapped to ``KINEMATICS_DECIMALS`` (a nanometre, 1e-9 of a
    degree...): resampling and forward kinematics take alignment-dependent SIMD paths
    whose last bit differs between processes, and the file must be the same bytes
    whichever process writes it (a resumed render, the demo after a kill).
    """
    from dualgait.render.motion.fk import motion_unit

    def snap(a) -> np.ndarray:
        return np.round(np.asarray(a, float), KINEMATICS_DECIMALS)

    sk = cycles[0].motion.skeleton
    if any(c.motion.skeleton.names != sk.names for c in cycles):
        raise DualgaitInputError(None, "the motions mix skeleton layouts; use one layout per "
                                 "training set")
    return {"rotations": snap(np.stack([c.motion.local_rotations() for c in cycles])).astype(np.float32),
            "channels": snap(np.stack([c.motion.values for c in cycles])),
            "offsets": np.stack([c.motion.skeleton.offsets for c in cycles]),
            "joint_names": np.array(sk.names), "joint_parents": sk.parents,
            "joint_channels": np.array([" ".join(c) for c in sk.channels]),
            "end_site_parents": np.array([p for p, _ in sk.end_sites], dtype=int),
            "end_site_offsets": np.stack([np.array([o for _, o in c.motion.skeleton.end_sites])
                                          .reshape(-1, 3) for c in cycles]),
            "positions": snap(np.stack([canonical_positions(c.motion) for c in cycles])),
            "canonical_joints": np.array(CANONICAL_JOINTS),
            "unit_m": np.float64(motion_unit(cycles[0].motion)),
            "phases": cycles[0].phases, "gait_names": np.array(list(names)),
            "stride_time_s": snap([c.cycle.duration for c in cycles]),
            "speed_m_s": snap([c.speed for c in cycles])}


def _versions(backend: str) -> dict[str, str]:
    import cv2
    import scipy
    from dualgait.render.io import package_version

    out = {"dualgait": package_version(), "python": platform.python_version(),
           "numpy": np.__version__, "scipy": scipy.__version__, "opencv": cv2.__version__}
    if backend == "bpy":
        import bpy
        out["blender"] = bpy.app.version_string
    elif backend == "pyrender":
        import pyrender
        out["pyrender"] = getattr(pyrender, "__version__", "unknown")
    return out


def render_training(motions: Sequence[str | os.PathLike], characters: Sequence[str | os.PathLike],
                    out: str | os.PathLike, config: RenderConfig = RenderConfig(),
                    workers: int = 1, force: bool = False, progress: bool = True,
                    bone_map: str | os.PathLike | None = None,
                    runner: ShardRunner | None = None) -> dict:
    """Render (or finish rendering) a training set into ``out``; return its manifest.

    ``bone_map`` (a JSON file, see :func:`render.motion.skeletons.layout_from_json`)
    serves characters whose joint names no known layout fits. ``runner`` renders
    the missing shards (default: :func:`local_runner` with ``workers``); any
    runner gives the same files, since each shard is :func:`render_shard_file`.
    """
    from tqdm import tqdm

    out = Path(out)
    motions, characters = [os.fspath(m) for m in motions], [os.fspath(c) for c in characters]
    if not motions or not characters:
        raise DualgaitInputError(None, "need at least one motion and one character")
    cycles = [first_cycle(m, config.n_poses) for m in motions]  # bad motions fail before any work
    bone_map = None if bone_map is None else os.fspath(bone_map)
    chars = [load_character(c, bone_map) for c in characters]
    cfg_path = out / "config.json"
    inputs = {p: sha256_of(p) for p in motions + characters}
    cfg = {"format": FORMAT, "version": VERSION, "config": asdict(config), "key": config.key(),
           "motions": motions, "characters": characters, "inputs_sha256": inputs}
    if cfg_path.exists() and not force:
        try:
            old = json.loads(cfg_path.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("key") != config.key() or old.get("motions") != motions or \
                old.get("characters") != characters or old.get("inputs_sha256") != inputs:
            raise DualgaitInputError(out, "holds a dataset rendered with other settings or inputs "
                                     "(or the input files changed since); use another output "
                                     "folder, or force a fresh render")
    atomic_write_text(cfg_path, json.dumps(cfg, indent=1))  # what the folder is being made of
    (out / "manifest.json").unlink(missing_ok=True)  # unfinished from here until the end
    (out / "shards").mkdir(exist_ok=True)
    tasks = [ShardTask(g, s, m, c, bone_map, config, str(out / "shards" / shard_name(g, s)))
             for g, m in enumerate(motions) for s, c in enumerate(characters)]
    names = {t.name for t in tasks}
    for stale in (out / "shards").glob("*.npz"):  # an earlier, larger set's
        if stale.name not in names:
            stale.unlink()
    todo = [t for t in tasks if force or not _shard_ok(Path(t.path), config)]
    hashes, nodes = {}, set()
    with tqdm(total=len(tasks), initial=len(tasks) - len(todo), unit="shard", disable=not progress,
              desc=f"render {len(motions)}x{len(characters)}x{len(config.views)}x{config.n_poses}") as bar:
        for task, digest, node in (runner or local_runner(workers))(todo) if todo else ():
            hashes[task.name] = digest
            if node is not None:
                nodes.add(node)
                bar.set_postfix(nodes=len(nodes), refresh=False)
            bar.update()  # closed on a failure too: the error line starts a line of its own
    for t in tasks:
        hashes.setdefault(t.name, sha256_of(t.path))
    names = [Path(m).stem for m in motions]
    atomic_savez(out / "kinematics.npz", **kinematics_arrays(cycles, names))
    manifest = {"format": FORMAT, "version": VERSION, "config": asdict(config), "key": config.key(),
                "motions": [{"path": m, "sha256": sha256_of(m), "gait": g,
                             "cycle": [c.cycle.start, c.cycle.end], "duration_s": c.cycle.duration}
                            for g, (m, c) in enumerate(zip(motions, cycles))],
                "characters": [{"path": p, "sha256": sha256_of(p), "name": c.name,
                                "stature_m": c.stature, "shape": s}
                               for s, (p, c) in enumerate(zip(characters, chars))],
                "versions": _versions(config.backend), "shards": dict(sorted(hashes.items())),
                "kinematics_sha256": sha256_of(out / "kinematics.npz"),
                "counts": {"gaits": len(motions), "shapes": len(characters),
                           "views": len(config.views), "poses": config.n_poses,
                           "silhouettes": len(motions) * len(characters) * len(config.views)
                           * config.n_poses}}
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1))
    return manifest


@dataclass(eq=False)
class TrainingSet:
    """A rendered training set in memory: masks (G, S, V, N, H, W) and the kinematics."""

    masks: np.ndarray
    kinematics: dict[str, np.ndarray]
    manifest: dict
    hip2d: np.ndarray = field(repr=False, default=None)

    def appearances(self, dtype: type = np.float32) -> np.ndarray:
        """Signed distance transforms of every mask, same shape as ``masks``."""
        flat = self.masks.reshape(-1, *self.masks.shape[-2:])
        return np.stack([signed_distance(m) for m in flat]).astype(dtype).reshape(self.masks.shape)


def load_training(path: str | os.PathLike) -> TrainingSet:
    """Read a finished training set, refusing an unfinished or foreign folder, shards the
    manifest does not list (or whose sha256 or settings differ from it) and damaged files."""
    root = Path(path)
    manifest = _read_manifest(root)
    c, key = manifest["counts"], manifest["key"]
    shape = tuple(manifest["config"]["shape"])
    listed = set(manifest["shards"])
    present = {p.name for p in (root / "shards").glob("*.npz")}
    if present - listed:
        raise DualgaitInputError(root / "shards" / sorted(present - listed)[0],
                                 "shard not in the training set's manifest (a mix of two renders?); "
                                 "render it again")
    expect = (c["views"], c["poses"], shape[0], (shape[1] + 7) // 8)
    masks = hip2d = None
    for g in range(c["gaits"]):
        for s in range(c["shapes"]):
            name = shard_name(g, s)
            current = root / "shards" / name
            if name not in listed:
                raise DualgaitInputError(root / "manifest.json", f"lists no shard {name}")
            d = _read_member(current, manifest["shards"][name], SHARD_ARRAYS)
            if str(d["config_key"]) != key:
                raise DualgaitInputError(current, "shard rendered with other settings than the "
                                         "manifest's (a mix of two renders?); render it again")
            _check_shard(current, d, expect)
            if masks is None:
                masks = np.zeros((c["gaits"], c["shapes"], c["views"], c["poses"]) + shape, bool)
                hip2d = np.zeros((c["gaits"], c["shapes"], c["views"], c["poses"], 2))
            masks[g, s] = np.unpackbits(d["masks"], axis=-1, count=shape[1]).astype(bool)
            hip2d[g, s] = d["hip2d"]
    kin = _read_member(root / "kinematics.npz", manifest.get("kinematics_sha256"), None)
    _check_kinematics(root / "kinematics.npz", kin, c)
    return TrainingSet(masks, kin, manifest, hip2d)


def _read_manifest(root: Path) -> dict:
    """``manifest.json`` of a finished training set, its counts and settings checked."""
    where = root / "manifest.json"
    try:
        manifest = json.loads(where.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        marker = " (an unfinished render: run it again to finish it)" \
            if (root / "config.json").is_file() else ""
        raise DualgaitInputError(root, f"not a finished training set (no manifest.json){marker}") \
            from None
    if not isinstance(manifest, dict):
        raise DualgaitInputError(where, "damaged manifest (not a JSON object)")
    if manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
        raise DualgaitInputError(root, f"training set format {manifest.get('format')} "
                                 f"v{manifest.get('version')} is not {FORMAT} v{VERSION}")
    c, cfg = manifest.get("counts"), manifest.get("config")
    ok = isinstance(c, dict) and isinstance(cfg, dict) and isinstance(manifest.get("shards"), dict) \
        and isinstance(manifest.get("key"), str) and all(
            type(c.get(k)) is int and 1 <= c[k] <= 100_000 for k in ("gaits", "shapes", "views", "poses"))
    shape = cfg.get("shape") if ok else None
    if not ok or not (isinstance(shape, list) and len(shape) == 2 and
                      all(type(n) is int and 1 <= n <= 4096 for n in shape)):
        raise DualgaitInputError(where, "damaged manifest (counts, shape, key or shards missing or "
                                 "out of range); render the training set again")
    return manifest


def _read_member(path: Path, sha256: str | None, keys: tuple[str, ...] | None) -> dict:
    """One file of the set through :func:`load_npz`, after checking its sha256 against the manifest."""
    try:
        digest = sha256_of(path)
    except OSError as err:
        raise DualgaitInputError(path, f"cannot read training set file ({err.strerror or err}); "
                                 "render it again") from None
    if digest != sha256:
        raise DualgaitInputError(path, "not the file the training set's manifest lists (sha256 "
                                 "differs: changed, damaged or a mix of two renders); render it again")
    return load_npz(path, keys, what="a training set file")


#: The arrays of a shard (see the module docstring) and the largest magnitude of their numbers.
SHARD_ARRAYS = ("masks", "hip2d", "height_px", "K", "R", "t", "config_key")
SHARD_MAX_ABS = 1e7


def _check_shard(path: Path, d: dict[str, np.ndarray], expect: tuple[int, ...]) -> None:
    """A shard's arrays: shapes from the manifest's counts (``expect`` is the packed masks'),
    dtypes, finite numbers within :data:`SHARD_MAX_ABS`, rotations within one."""
    vn = expect[:2]
    shapes = {"masks": expect, "hip2d": vn + (2,), "height_px": vn, "K": vn + (3, 3),
              "R": vn + (3, 3), "t": vn + (3,)}
    for name, want in shapes.items():
        a = d[name]
        if a.shape != want or a.dtype.kind != ("u" if name == "masks" else "f"):
            raise DualgaitInputError(path, f"damaged shard: {name} is {a.shape} {a.dtype}, expected "
                                     f"{want} {'uint8' if name == 'masks' else 'float'} from the manifest")
    require_finite(path, d, *[k for k in shapes if k != "masks"])
    if any(np.abs(d[k]).max() > SHARD_MAX_ABS for k in ("hip2d", "height_px", "K", "t")) or \
            np.abs(d["R"]).max() > 1 + 1e-6 or (d["height_px"] <= 0).any():
        raise DualgaitInputError(path, f"damaged shard: cameras or heights beyond {SHARD_MAX_ABS:g} "
                                 "px or m, rotations beyond 1, or heights not > 0")


_KINEMATICS = {  # array -> its shape from the counts (G gaits, N poses) and the others
    "rotations": lambda k, g, n: (g, n, len(k["joint_names"]), 3, 3),
    "channels": lambda k, g, n: (g, n) + k["channels"].shape[2:],
    "offsets": lambda k, g, n: (g, len(k["joint_names"]), 3),
    "joint_parents": lambda k, g, n: (len(k["joint_names"]),),
    "joint_channels": lambda k, g, n: (len(k["joint_names"]),),
    "end_site_offsets": lambda k, g, n: (g, len(k["end_site_parents"]), 3),
    "positions": lambda k, g, n: (g, n, len(CANONICAL_JOINTS), 3),
    "phases": lambda k, g, n: (n,),
    "gait_names": lambda k, g, n: (g,),
    "stride_time_s": lambda k, g, n: (g,),
    "speed_m_s": lambda k, g, n: (g,),
    "unit_m": lambda k, g, n: (),
    "canonical_joints": lambda k, g, n: (len(CANONICAL_JOINTS),),
    "end_site_parents": lambda k, g, n: k["end_site_parents"].shape[:1],
}


def _check_kinematics(path: Path, kin: dict[str, np.ndarray], counts: dict) -> None:
    """Shapes of ``kinematics.npz`` that follow from the counts, finite values, joint indices."""
    try:
        for name, expected in _KINEMATICS.items():
            want = expected(kin, counts["gaits"], counts["poses"])
            if kin[name].shape != want:
                raise DualgaitInputError(path, f"damaged training set file: {name} has shape "
                                         f"{kin[name].shape}, expected {want}")
        n_joints = len(kin["joint_names"])
        for name in ("joint_parents", "end_site_parents"):
            idx = kin[name]
            low = -1 if name == "joint_parents" else 0
            if idx.dtype.kind not in "iu" or ((idx < low) | (idx >= n_joints)).any():
                raise DualgaitInputError(path, f"damaged training set file: {name} holds "
                                         "indices outside the joints")
        parents = kin["joint_parents"]
        if (parents >= np.arange(n_joints)).any():  # BVH order, so no cycle
            raise DualgaitInputError(path, "damaged training set file: joint_parents is not a "
                                     "hierarchy (each parent before its child)")
    except KeyError as err:
        raise DualgaitInputError(path, f"damaged training set file: missing {err}") from None
    numbers = ("rotations", "channels", "offsets", "end_site_offsets", "positions", "phases",
               "stride_time_s", "speed_m_s", "unit_m")
    if any(kin[k].dtype.kind != "f" for k in numbers) or \
            tuple(str(j) for j in kin["canonical_joints"]) != CANONICAL_JOINTS:
        raise DualgaitInputError(path, "damaged training set file: kinematics that are not numbers, "
                                 "or canonical joints that are not dualgait's")
    require_finite(path, kin, *numbers)
    phases = kin["phases"]
    if not ((phases >= 0) & (phases <= 2 * np.pi)).all() or (np.diff(phases) <= 0).any() or \
            not 0 < kin["unit_m"] < 1e3 or (kin["stride_time_s"] <= 0).any() or \
            (np.abs(kin["stride_time_s"]) > 1e3).any() or (np.abs(kin["speed_m_s"]) > 1e3).any():
        raise DualgaitInputError(path, "damaged training set file: phases, unit, stride times or "
                                 "speeds out of range")


def training_skeleton(kinematics: dict[str, np.ndarray], gait: int | None = None) -> Skeleton:
    """The skeleton of one training gait, or with the median offsets of all (``gait=None``)."""
    k = kinematics
    pick = (lambda a: np.median(a, axis=0)) if gait is None else (lambda a: a[gait])
    sites = pick(k["end_site_offsets"])
    return Skeleton(tuple(str(n) for n in k["joint_names"]), k["joint_parents"].astype(int),
                    pick(k["offsets"]), tuple(tuple(str(c).split()) for c in k["joint_channels"]),
                    tuple((int(p), o) for p, o in zip(k["end_site_parents"], sites)))
