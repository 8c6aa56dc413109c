"""``dualgait addon``: build the Blender add-on's extension zip, or render a preview of a result.

``build`` packs ``blender_addon/`` (with the bone maps of ``assets/bone_maps``)
with Blender's own extension tool, ``blender_ext.py build``, and checks the zip
with ``blender_ext.py validate`` (what ``blender --command extension build``
runs); ``preview`` registers the add-on under the ``bpy`` module, imports a
result as Blender users would, and renders one frame through the recorded
camera, the estimate over the silhouette, to a PNG. Both need ``bpy``
(``pip install 'dualgait[blender]'``).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from dualgait.render.errors import DualgaitInputError

ADDON_MODULE = "dualgait.blender_addon"
TOOL = "scripts/addons_core/bl_pkg/cli/blender_ext.py"
TAGS = "scripts/modules/_bpy_internal/extensions/tags.py"
SILHOUETTE_RGB = (255, 255, 255)  # the silhouettes over the footage, a white veil ...
SILHOUETTE_ALPHA = 0.45  # ... and this opaque


def addon_dir() -> Path:
    """The add-on's source folder, as installed with the package."""
    spec = importlib.util.find_spec(ADDON_MODULE)  # without importing it: it needs bpy
    return Path(spec.origin).resolve().parent


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v

    p = sub.add_parser("addon", help="the Blender add-on: build its zip, preview a result",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    asub = p.add_subparsers(dest="addon_command", required=True, metavar="COMMAND")
    q = asub.add_parser("build", help="an installable extension zip, validated by Blender's tool",
                        description="Build the add-on's extension zip with Blender's blender_ext.py "
                        "(build, then validate). Install it with Edit > Preferences > Get Extensions > "
                        "Install from Disk, or: blender --command extension install-file "
                        "-r user_default -e FILE.zip")
    q.add_argument("--out", required=True, metavar="FILE.zip")
    q.set_defaults(run=run_build)
    q = asub.add_parser("preview", help="a PNG of the estimate over the silhouette, through the camera",
                        description="Import a result folder into an empty Blender scene with the "
                        "add-on and render one frame through the recorded camera: the estimate "
                        "(green) over the observed silhouette, and the truth (red) if given. A "
                        "result of known footage (a tracked video) is drawn over its footage frame "
                        "through the fitted camera, every person of a --all-people folder in their "
                        "colour.")
    q.add_argument("result", metavar="RESULT", help="a result folder (from dualgait track), or a "
                   "--all-people folder")
    q.add_argument("--out", required=True, metavar="FILE.png")
    q.add_argument("--frame", type=v.int_in(0, 10_000_000), default=None,
                   help="result frame, 0-based as silhouettes/NNNNN.png (default: the middle one)")
    q.add_argument("--truth", default=None, metavar="TRUTH.npz",
                   help="ground truth to overlay: truth.npz (render sequence) or a BVH file")
    q.add_argument("--engine", choices=("auto", "workbench", "cycles"), default="auto",
                   help="Blender render engine (default: Workbench where OpenGL works, else Cycles)")
    q.add_argument("--silhouettes", action="store_true",
                   help="over a result's footage, lay its silhouettes on it too")
    q.set_defaults(run=run_preview)


def _require_bpy():
    """The ``bpy`` module's import spec, or the one-line error that it is not installed."""
    spec = importlib.util.find_spec("bpy")
    if spec is None:
        raise DualgaitInputError(None, "the add-on commands need bpy (pip install 'dualgait[blender]')")
    return spec


def blender_root() -> Path:
    """The installed ``bpy`` package's version folder (``.../bpy/5.0``), found without importing it."""
    spec = _require_bpy()
    places = list(spec.submodule_search_locations or []) or [os.path.dirname(spec.origin or "")]
    for place in places:
        found = sorted(Path(place).glob(f"*/{TOOL}"))
        if found:
            return found[-1].parents[len(Path(TOOL).parts) - 1]
    raise DualgaitInputError(None, f"bpy is installed but its extension tool ({TOOL}) is missing")


def _tool(args: list[str], root: Path) -> subprocess.CompletedProcess:
    tags = root / TAGS
    valid_tags = [f"--valid-tags={tags}"] if tags.is_file() else []
    return subprocess.run([sys.executable, str(root / TOOL), *args, *valid_tags],
                          capture_output=True, text=True)


def build_addon(out: str | os.PathLike) -> Path:
    """Build and validate the extension zip at ``out`` (written only if both steps succeed)."""
    from dualgait.assets import ROOT as ASSETS
    from dualgait.render.io import atomic_path

    root = blender_root()
    out = Path(out)
    if out.suffix.lower() != ".zip":
        raise DualgaitInputError(out, "the add-on package must be a .zip file")
    with tempfile.TemporaryDirectory(prefix="dualgait-addon-") as tmp:
        src = Path(tmp) / "dualgait"
        shutil.copytree(addon_dir(), src, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.zip"))
        maps = src / "bone_maps"
        shutil.rmtree(maps, ignore_errors=True)
        maps.mkdir()
        for path in sorted((ASSETS / "bone_maps").glob("*.json")):
            shutil.copy2(path, maps / path.name)
        built = Path(tmp) / "dualgait.zip"
        for step in (["build", "--source-dir", str(src), "--output-filepath", str(built)],
                     ["validate", str(built)]):
            run = _tool(step, root)
            if run.returncode != 0 or not built.is_file():
                text = (run.stdout + run.stderr).strip().splitlines()
                raise RuntimeError(f"blender_ext.py {step[0]} failed: {text[-1] if text else run.returncode}")
        with atomic_path(out) as target:
            shutil.copyfile(built, target)
    return out


def run_build(args: argparse.Namespace) -> int:
    try:
        out = build_addon(args.out)
    except RuntimeError as err:
        print(f"dualgait: {err}", file=sys.stderr)
        return 1
    print(f"{out}: Blender extension, validated; install it with "
          f"blender --command extension install-file -r user_default -e {out}")
    return 0



def enable_addon():
    """Register the add-on through Blender's own add-on loader (``addon_utils.enable``)."""
    import addon_utils

    errors: list[BaseException] = []
    module = addon_utils.enable(ADDON_MODULE, handle_error=errors.append)
    if module is None:
        raise RuntimeError(f"the Dual Gait add-on did not register: {errors[0] if errors else '?'}")
    return module


def _operator(call, **kwargs) -> None:
    """Run a Blender operator; its error report becomes a DualgaitInputError."""
    try:
        call(**kwargs)
    except RuntimeError as err:
        raise DualgaitInputError(None, str(err).removeprefix("Error: ").strip()) from None


@contextlib.contextmanager
def quiet_native():
    """Silence what Blender prints, from C on file descriptors 1 and 2 (render progress, the EGL
    probe's lines) and from Python: the command's own line is its only output; errors still come
    as exceptions."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = [os.dup(fd) for fd in (1, 2)]
    try:
        with open(os.devnull, "wb") as null:
            for fd in (1, 2):
                os.dup2(null.fileno(), fd)
        with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink), \
                contextlib.redirect_stderr(sink):
            yield  # the importers' Python prints too, wherever sys.stdout points
    finally:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        for fd, old in zip((1, 2), saved):
            os.dup2(old, fd)
            os.close(old)


def footage_frame(result, index: int) -> np.ndarray:
    """Frame ``index`` of a result's footage (BGR), read as the tracker read it."""
    import cv2

    if result.footage_kind == "video":
        capture = cv2.VideoCapture(str(result.footage))
        try:
            capture.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok, image = capture.read()
        finally:
            capture.release()
    else:
        from dualgait.track.observe import IMAGE_SUFFIXES

        files = sorted(f for f in result.footage.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        image = cv2.imread(str(files[index]), cv2.IMREAD_COLOR) if index < len(files) else None
        ok = image is not None
    if not ok:
        raise DualgaitInputError(result.footage, f"cannot read its frame {index}")
    return image


def overlay_silhouette(image: np.ndarray, result, frame: int, rgb=SILHOUETTE_RGB,
                       alpha: float = SILHOUETTE_ALPHA) -> np.ndarray:
    """``image`` with result frame ``frame``'s silhouette laid where it lies in the footage."""
    import cv2

    path = result.folder / "silhouettes" / f"{frame:05d}.png"
    mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        return image
    x, y = np.round(result.arrays["image_offset"][frame]).astype(int)
    h, w = image.shape[:2]
    sy, sx = max(0, -y), max(0, -x)
    ey, ex = min(mask.shape[0], h - y), min(mask.shape[1], w - x)
    if ey <= sy or ex <= sx:
        return image
    region = image[y + sy:y + ey, x + sx:x + ex]
    on = mask[sy:ey, sx:ex] > 127
    region[on] = (1 - alpha) * region[on] + alpha * np.array(rgb[::-1], float)
    return image


def composite(footage: np.ndarray, rgba: np.ndarray) -> np.ndarray:
    """A transparent render (RGBA, as cv2 reads it: BGRA) laid over the footage frame (BGR)."""
    if rgba.shape[:2] != footage.shape[:2]:
        raise RuntimeError(f"the render is {rgba.shape[1]}x{rgba.shape[0]}, the footage "
                           f"{footage.shape[1]}x{footage.shape[0]}")
    a = rgba[..., 3:4].astype(float) / 255.0
    return np.round(footage * (1 - a) + rgba[..., :3] * a).astype(np.uint8)


def render_preview(result: str | os.PathLike, out: str | os.PathLike, frame: int | None = None,
                   truth: str | os.PathLike | None = None, engine: str = "auto",
                   silhouettes: bool = False) -> tuple[Path, int, bool, int]:
    """Render result frame ``frame`` (default the middle one) to the PNG ``out``: over the footage
    (and its silhouettes if asked) when the result has it, else over the silhouette plane;
    (out, frame, over the footage, how many people)."""
    _require_bpy()
    import bpy
    from dualgait.render.backends.blender import choose_engine

    with quiet_native():
        engine_id = choose_engine(None if engine == "auto" else engine)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        enable_addon()
        from dualgait.blender_addon.errors import AddonInputError
        from dualgait.blender_addon.preview import render_png
        from dualgait.blender_addon.results import read_results

        try:
            results = read_results(result)
        except AddonInputError as err:
            raise DualgaitInputError(None, str(err)) from None
        first = results[0]
        over_footage = first.placed and first.has_image and first.footage is not None
        _operator(bpy.ops.import_anim.dualgait_result, filepath=os.fspath(result),
                  truth_path=os.fspath(truth) if truth else "",
                  observation="NONE" if over_footage else "PLANE", sticks=True)
        scene = bpy.context.scene
        n = scene.frame_end - scene.frame_start + 1
        frame = n // 2 if frame is None else frame
        if not 0 <= frame < n:
            raise DualgaitInputError(None, f"--frame must be within 0..{n - 1}, not {frame}")
        scene.frame_set(scene.frame_start + frame)
        if not over_footage:
            _operator(bpy.ops.dualgait.render_preview, filepath=os.path.abspath(out), engine=engine_id)
            return Path(out), frame, False, len(results)
        import cv2
        from dualgait.render.io import atomic_imwrite

        index = min(int(r.arrays["image_frames"][0]) for r in results) + frame  # as the import has it
        image = footage_frame(first, index)
        if silhouettes:
            for r in results:
                own = index - int(r.arrays["image_frames"][0])
                if 0 <= own < r.n_frames:
                    image = overlay_silhouette(image, r, own)
        with tempfile.TemporaryDirectory(prefix="dualgait-preview-") as tmp:
            render_png(scene, Path(tmp) / "render.png", engine_id, transparent=True)
            rgba = cv2.imread(str(Path(tmp) / "render.png"), cv2.IMREAD_UNCHANGED)
        atomic_imwrite(out, composite(image, rgba))
    return Path(out), frame, True, len(results)


def run_preview(args: argparse.Namespace) -> int:
    out, frame, over_footage, people = render_preview(args.result, args.out, args.frame, args.truth,
                                                      args.engine, args.silhouettes)
    drawn = "estimate (green)" if people == 1 else f"{people} people's estimates (green, blue, ...)"
    under = ("the footage" + (" and its silhouettes" if args.silhouettes else "")) if over_footage \
        else "the silhouette"
    print(f"{out}: frame {frame} of {args.result}, {drawn} over {under}"
          + (", truth (red)" if args.truth else ""))
    return 0
