"""Library errors name parameters, the CLI names its flags."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from dualgait.cli import main
from dualgait.render.errors import DualgaitInputError

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ("render", "model", "track", "assets", "blender_addon")
FLAG = re.compile(r"(?<![\w-])--[a-z]")


def _raised_texts(tree: ast.AST):
    """(line, text) of every string literal inside a ``raise`` statement; in an f-string each
    replacement field reads as ``x`` (so ``f"--{name} ..."`` is a flag too)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    yield sub.lineno, sub.value
                elif isinstance(sub, ast.JoinedStr):
                    yield sub.lineno, "".join(v.value if isinstance(v, ast.Constant) else "x"
                                              for v in sub.values)


def test_no_library_error_names_a_cli_flag():
    found = []
    for package in LIBRARY:
        for path in sorted((ROOT / package).rglob("*.py")):
            for line, text in _raised_texts(ast.parse(path.read_text(), str(path))):
                if FLAG.search(text):
                    found.append(f"{path.relative_to(ROOT)}:{line}: {text!r}")
    assert not found, "library errors that name CLI flags:\n" + "\n".join(found)


def test_library_errors_name_the_parameter():
    from dualgait.render.backends import get_backend
    from dualgait.render.sequence import parse_orbit, render_sequence

    with pytest.raises(DualgaitInputError, match="^orbit must be START_DEG:DEG_PER_S, not 'x'$"):
        parse_orbit("x")
    with pytest.raises(DualgaitInputError, match="^fps must be > 0, not 0$"):
        render_sequence("no.bvh", "no.npz", "out", fps=0)
    with pytest.raises(DualgaitInputError, match="^backend must be one of"):
        get_backend("povray")


def test_the_cli_names_its_flags(tmp_path, capsys):
    assert main(["render", "sequence", "--motion", "x.bvh", "--character", "y.npz", "--fps", "0",
                 "--out", str(tmp_path / "s")]) == 2
    assert capsys.readouterr().err.startswith("dualgait: error: argument --fps: 0 is not within")
    assert main(["render", "sequence", "--motion", "x.bvh", "--character", "y.npz", "--orbit", "1:z",
                 "--out", str(tmp_path / "s")]) == 2
    assert capsys.readouterr().err.startswith("dualgait: error: argument --orbit: 'z' is not a number")
    assert not (tmp_path / "s").exists()


def test_input_errors_cross_process_boundaries_whole():
    """A worker process's error is pickled to its parent: the file, line and reason survive."""
    import pickle

    err = pickle.loads(pickle.dumps(DualgaitInputError("walk.bvh", "truncated", 12)))
    assert (type(err), str(err), err.source, err.why, err.line) == (
        DualgaitInputError, "walk.bvh:12: truncated", "walk.bvh", "truncated", 12)
