"""Compare two output folders of dualgait (a demo, a result, a training set) array for array.

    python bench/compare_results.py REFERENCE NEW [--ignore NAME ...] [--allow-new]

Every ``.npz`` under REFERENCE is opened beside its namesake under NEW and each array compared
for exact equality (bit for bit, NaN equal to NaN); an array holding one JSON text (a model
file's ``meta``) is compared as data like a ``.json`` file; ``.json`` files are compared as data,
less keys that measure time or name paths (``--ignore``); ``.bvh`` and ``.csv`` files byte for byte.
``--allow-new`` accepts arrays and JSON keys that only NEW has (a newer file format that saves
more), never a change to what both have. Paths are compared as where they point: in every text
of REFERENCE (JSON strings and keys, text arrays) the REFERENCE folder is read as NEW, and each
``--map-path OLD NEW`` (e.g. another install's site-packages) as NEW.
Prints one line per file and a summary; exit status 1 when anything differs. Used to show a
refactoring left behaviour unchanged: run the same command at two commits, compare the folders.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

TIMING_KEYS = {"seconds", "secs", "elapsed", "rate", "rate_per_s", "per_second", "time", "times",
               "fps_measured",
               "frames_per_s", "created", "model", "input", "camera", "source", "path", "out"}


def _strip(value, ignore: set[str]):
    if isinstance(value, dict):
        return {k: _strip(v, ignore) for k, v in value.items() if k not in ignore}
    if isinstance(value, list):
        return [_strip(v, ignore) for v in value]
    return value


def _rewrite(value, paths: list[tuple[str, str]]):
    """``value`` with every OLD in its texts (strings, dict keys, text arrays) replaced by NEW."""
    if isinstance(value, str):
        for old, new in paths:
            value = value.replace(old, new)
        return value
    if isinstance(value, dict):
        return {_rewrite(k, paths): _rewrite(v, paths) for k, v in value.items()}
    if isinstance(value, list):
        return [_rewrite(v, paths) for v in value]
    if isinstance(value, np.ndarray) and value.dtype.kind == "U":
        for old, new in paths:
            value = np.char.replace(value, old, new)
        return value
    return value


def _only_shared(ref, new):
    """``new`` less the dict keys (at any depth) that ``ref`` does not have."""
    if isinstance(ref, dict) and isinstance(new, dict):
        return {k: _only_shared(ref[k], v) if k in ref else v for k, v in new.items() if k in ref}
    if isinstance(ref, list) and isinstance(new, list) and len(ref) == len(new):
        return [_only_shared(r, v) for r, v in zip(ref, new)]
    return new


def same_json(ref, new, ignore: set[str], allow_new: bool) -> bool:
    ref, new = _strip(ref, ignore), _strip(new, ignore)
    return ref == (_only_shared(ref, new) if allow_new else new)


def _json_text(x: np.ndarray):
    """The data of an array holding one JSON object or list, else None."""
    if x.ndim != 0 or x.dtype.kind != "U":
        return None
    try:
        value = json.loads(str(x))
    except ValueError:
        return None
    return value if isinstance(value, (dict, list)) else None


def compare_npz(a: Path, b: Path, ignore: set[str] = frozenset(), allow_new: bool = False,
                paths: list[tuple[str, str]] = ()) -> list[str]:
    problems = []
    with np.load(a, allow_pickle=False) as da, np.load(b, allow_pickle=False) as db:
        missing, extra = set(da.files) - set(db.files), set(db.files) - set(da.files)
        if missing or (extra and not allow_new):
            problems.append(f"arrays differ: {sorted(missing | (set() if allow_new else extra))}")
        for k in sorted(set(da.files) & set(db.files)):
            x, y = _rewrite(da[k], paths), db[k]
            jx, jy = _json_text(x), _json_text(y)
            if jx is not None and jy is not None:
                if not same_json(jx, jy, ignore, allow_new):
                    problems.append(f"{k}: JSON data differ")
            elif x.shape != y.shape or x.dtype != y.dtype:
                problems.append(f"{k}: {x.shape} {x.dtype} vs {y.shape} {y.dtype}")
            elif x.dtype.kind in "fc" and not np.array_equal(x, y, equal_nan=True):
                problems.append(f"{k}: max |diff| {np.nanmax(np.abs(x - y)):.3g}")
            elif x.dtype.kind not in "fc" and not np.array_equal(x, y):
                problems.append(f"{k}: values differ")
    return problems


def compare_folders(ref: Path, new: Path, ignore: set[str], allow_new: bool = False,
                    paths: list[tuple[str, str]] = ()) -> tuple[int, int]:
    """Print one line per compared file; return (files compared, files that differ)."""
    n = bad = 0
    paths = [(str(ref), str(new))] + list(paths)
    for a in sorted(ref.rglob("*")):
        if a.suffix not in (".npz", ".json", ".bvh", ".csv") or not a.is_file():
            continue
        rel = a.relative_to(ref)
        b = new / rel
        n += 1
        if not b.is_file():
            problems = ["missing"]
        elif a.suffix == ".npz":
            problems = compare_npz(a, b, ignore, allow_new, paths)
        elif a.suffix == ".json":
            ja, jb = _rewrite(json.loads(a.read_text()), paths), json.loads(b.read_text())
            problems = [] if same_json(ja, jb, ignore, allow_new) else ["data differ"]
        else:
            problems = [] if a.read_bytes() == b.read_bytes() else ["bytes differ"]
        bad += bool(problems)
        print(f"{'DIFF' if problems else 'same'}  {rel}" + (f": {'; '.join(problems)}" if problems else ""))
    return n, bad


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("reference", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--ignore", nargs="*", default=[], help="more JSON keys to leave out")
    p.add_argument("--allow-new", action="store_true",
                   help="accept arrays and JSON keys only NEW has (what both have must be equal)")
    p.add_argument("--map-path", nargs=2, action="append", default=[], metavar=("OLD", "NEW"),
                   help="read OLD in REFERENCE's paths as NEW (repeatable)")
    args = p.parse_args(argv)
    n, bad = compare_folders(args.reference, args.new, TIMING_KEYS | set(args.ignore), args.allow_new,
                             [tuple(m) for m in args.map_path])
    print(f"{n - bad} of {n} files equal" + ("" if not bad else f", {bad} differ"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
