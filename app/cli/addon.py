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
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from dualgait.render.errors import DualgaitInputError

ADDON_MODULE = "dualgait.blender_addon"
TOOL = "scripts/addons_core/bl_pkg/cli/blender_ext.py"
TAGS = "scripts/modules/_bpy_internal/extensions/tags.py"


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
                        "(green) over the observed silhouette, and the truth (red) if given.")
    q.add_argument("result", metavar="RESULT", help="a result folder (from dualgait track)")
    q.add_argument("--out", required=True, metavar="FILE.png")
    q.add_argument("--frame", type=v.int_in(0, 10_000_000), default=None,
                   help="result frame, 0-based as silhouettes/NNNNN.png (default: the middle one)")
    q.add_argument("--truth", default=None, metavar="TRUTH.npz",
                   help="ground truth to overlay: truth.npz (render sequence) or a BVH file")
    q.add_argument("--engine", choices=("auto", "workbench", "cycles"), default="auto",
                   help="Blender render engine (default: Workbench where OpenGL works, else Cycles)")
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


def render_preview(result: str | os.PathLike, out: str | os.PathLike, frame: int | None = None,
                   truth: str | os.PathLike | None = None, engine: str = "auto") -> tuple[Path, int]:
    """Render result frame ``frame`` (default the middle one) to the PNG ``out``; (out, frame)."""
    _require_bpy()
    import bpy
    from dualgait.render.backends.blender import choose_engine, quiet_stdout

    engine_id = choose_engine(None if engine == "auto" else engine)
    with quiet_stdout():
        bpy.ops.wm.read_factory_settings(use_empty=True)
        enable_addon()
        _operator(bpy.ops.import_anim.dualgait_result, filepath=os.fspath(result),
                  truth_path=os.fspath(truth) if truth else "", observation="PLANE", sticks=True)
        scene = bpy.context.scene
        n = scene.frame_end - scene.frame_start + 1
        frame = n // 2 if frame is None else frame
        if not 0 <= frame < n:
            raise DualgaitInputError(None, f"--frame must be within 0..{n - 1}, not {frame}")
        scene.frame_set(scene.frame_start + frame)
        _operator(bpy.ops.dualgait.render_preview, filepath=os.path.abspath(out), engine=engine_id)
    return Path(out), frame


def run_preview(args: argparse.Namespace) -> int:
    out, frame = render_preview(args.result, args.out, args.frame, args.truth, args.engine)
    print(f"{out}: frame {frame} of {args.result}, estimate (green) over the silhouette"
          + (", truth (red)" if args.truth else ""))
    return 0
