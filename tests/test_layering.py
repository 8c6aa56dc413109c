"""The data flow as import rules: motion -> render -> model -> track -> app, one import name.

Each folder of the repository is a subpackage of ``dualgait`` (``app/`` is the package
itself: the facade, the command line, the demo and the report). A library package imports
only itself and the packages before it; nothing imports the app layer; no package imports
another through a circle; ``track/`` holds no command line.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# folder -> its package name; the order is the data flow (assets are data any layer may read)
FOLDERS = {
    "assets": "dualgait.assets",
    "render/motion": "dualgait.render.motion",
    "render": "dualgait.render",
    "model": "dualgait.model",
    "track": "dualgait.track",
    "app": "dualgait",
}
LAYERS = ["dualgait.assets", "dualgait.render.motion", "dualgait.render", "dualgait.model",
          "dualgait.track", "dualgait"]
ALLOWED = {
    "dualgait.assets": set(),
    "dualgait.render.motion": {"dualgait.render.motion"},
    "dualgait.render": {"dualgait.render.motion", "dualgait.render"},
    "dualgait.model": {"dualgait.render.motion", "dualgait.render", "dualgait.model"},
    "dualgait.track": {"dualgait.assets", "dualgait.render.motion", "dualgait.render",
                       "dualgait.model", "dualgait.track"},
    "dualgait": set(LAYERS) | {"dualgait.blender_addon"},
}
# the foundation every layer stands on: the input error and the atomic writes; they import no
# other module of the project
FOUNDATION = ("dualgait.render.errors", "dualgait.render.io")
ADDON_EXTERNAL = {"bpy", "mathutils", "numpy", "bl_ui", "bpy_extras", "addon_utils"}
OLD_ROOTS = {"render", "model", "track", "assets", "blender_addon", "app"}


def layer_of(module: str) -> str | None:
    """The layer a dotted ``dualgait.`` module name belongs to (longest prefix)."""
    best = None
    for layer in LAYERS:
        if (module == layer or module.startswith(layer + ".")) and (best is None or len(layer) > len(best)):
            best = layer
    if best == "dualgait" and module.split(".")[1:2] == ["blender_addon"]:
        return "dualgait.blender_addon"
    return best


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    folder, package = next((f, p) for f, p in sorted(FOLDERS.items(), key=lambda kv: -len(kv[0]))
                           if rel.as_posix().startswith(f + "/"))
    parts = rel.relative_to(folder).parts
    parts = parts[:-1] if parts[-1] == "__init__" else parts
    return ".".join((package, *parts))


def _runtime_nodes(tree: ast.AST):
    """Every node but those under ``if TYPE_CHECKING:`` (annotations, never imported)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            stack.extend(node.orelse)
            continue
        yield node
        stack.extend(ast.iter_child_nodes(node))


def imports(path: Path) -> set[str]:
    """Absolute module names imported at run time by a file (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    names = set()
    for node in _runtime_nodes(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            names.add(mod)
            names |= {f"{mod}.{a.name}" for a in node.names}
    return names


def library_files():
    for folder in ("assets", "render", "model", "track", "app"):
        yield from (REPO / folder).rglob("*.py")


def test_packages_import_only_leftwards():
    for path in library_files():
        me = layer_of(module_name(path))
        for name in imports(path):
            if name.split(".")[0] in OLD_ROOTS:
                pytest.fail(f"{path.relative_to(REPO)} imports {name}: use dualgait.{name}")
            layer = layer_of(name) if name.startswith("dualgait") else None
            if module_name(path) in FOUNDATION and name.startswith("dualgait"):
                assert name.startswith(FOUNDATION), f"{path.relative_to(REPO)} imports {name}"
            elif name.startswith(FOUNDATION):
                continue
            elif layer is not None and name != "dualgait":
                assert layer in ALLOWED[me], f"{path.relative_to(REPO)} ({me}) imports {name}"


def test_nothing_imports_the_app_layer():
    app = {module_name(p) for p in (REPO / "app").rglob("*.py")}
    for path in library_files():
        if path.is_relative_to(REPO / "app"):
            continue
        wrong = {n for n in imports(path) if n in app or n == "dualgait"}
        assert not wrong, f"{path.relative_to(REPO)} imports the app layer: {wrong}"


def test_no_import_circles():
    modules = {module_name(p): p for p in library_files()}
    graph = {m: {n for n in imports(p) if n in modules and n != m} for m, p in modules.items()}
    # a package's __init__ re-exporting its own modules is not a circle through them
    for m in graph:
        graph[m] = {n for n in graph[m] if not m.startswith(n + ".")}
    state: dict[str, int] = {}
    for start in sorted(graph):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                pytest.fail("import circle: " + " -> ".join(cycle))
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(graph[nxt]))))
                path.append(nxt)


def test_track_holds_no_command_line():
    for path in (REPO / "track").rglob("*.py"):
        assert "argparse" not in imports(path), f"{path.relative_to(REPO)} imports argparse"
    for folder in ("render", "model", "track"):
        for path in (REPO / folder).rglob("*.py"):
            assert "argparse" not in imports(path), f"{path.relative_to(REPO)}: argparse belongs in app/"


def test_addon_imports_only_blender_numpy_and_itself():
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    for path in (REPO / "blender_addon").rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        roots = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                roots |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                roots.add(node.module.split(".")[0])
        extra = roots - stdlib - ADDON_EXTERNAL
        assert not extra, f"{path.relative_to(REPO)} imports {extra}"


def test_importing_the_package_does_not_need_blender():
    code = ("import sys, dualgait, dualgait.render.motion, dualgait.cli; "
            "assert 'bpy' not in sys.modules and 'ray' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
