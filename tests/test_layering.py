"""Each package imports only itself and the packages before it in the data flow."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROJECT = ("assets", "render", "model", "track", "blender_addon")
ALLOWED = {
    "assets": set(),
    "render": {"render"},
    "model": {"render", "model"},
    "track": {"assets", "render", "model", "track"},
    "blender_addon": {"blender_addon"},
}
ADDON_EXTERNAL = {"bpy", "mathutils", "numpy", "bl_ui", "bpy_extras"}


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_packages_import_only_leftwards():
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    for package, allowed in ALLOWED.items():
        for path in (REPO / package).rglob("*.py"):
            roots = imported_roots(path)
            wrong = {r for r in roots if r in PROJECT and r not in allowed}
            assert not wrong, f"{path.relative_to(REPO)} imports {wrong}"
            if package == "blender_addon":
                extra = roots - stdlib - ADDON_EXTERNAL - {"blender_addon"}
                assert not extra, f"{path.relative_to(REPO)} imports {extra}"


def test_importing_render_does_not_need_blender():
    code = "import sys, render.motion, track.cli; assert 'bpy' not in sys.modules"
    import subprocess

    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
