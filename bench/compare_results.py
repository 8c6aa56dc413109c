"""Compare two output folders of dualgait (a demo, a result, a training set) array for array.

    python bench/compare_results.py REFERENCE NEW [--ignore NAME ...]

Every ``.npz`` under REFERENCE is opened beside its namesake under NEW and each array compared
for exact equality (bit for bit, NaN equal to NaN); ``.json`` files are compared as data, less
keys that measure time or name paths (``--ignore``); ``.bvh`` and ``.csv`` files byte for byte.
Prints one line per file and a summary; exit status 1 when anything differs. Used to show a
refactoring left behaviour unchanged: run the same command at two commits, compare the folders.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

TIMING_KEYS = {"seconds", "secs", "elapsed", "rate", "rate_per_s", "time", "times", "fps_measured",
               "frames_per_s", "created", "model", "input", "camera", "source", "path", "out"}


def _strip(value, ignore: set[str]):
    if isinstance(value, dict):
        return {k: _strip(v, ignore) for k, v in value.items() if k not in ignore}
    if isinstance(value, list):
        return [_strip(v, ignore) for v in value]
    return value


def compare_npz(a: Path, b: Path) -> list[str]:
    problems = []
    with np.load(a, allow_pickle=False) as da, np.load(b, allow_pickle=False) as db:
        if set(da.files) != set(db.files):
            problems.append(f"arrays differ: {sorted(set(da.files) ^ set(db.files))}")
        for k in sorted(set(da.files) & set(db.files)):
            x, y = da[k], db[k]
            if k == "meta" and x.dtype.kind == y.dtype.kind == "U" and x.shape == y.shape == ():
                if _strip(json.loads(str(x)), TIMING_KEYS) != _strip(json.loads(str(y)), TIMING_KEYS):
                    problems.append("meta: data differ")  # a JSON string: compared as data
            elif x.shape != y.shape or x.dtype != y.dtype:
                problems.append(f"{k}: {x.shape} {x.dtype} vs {y.shape} {y.dtype}")
            elif x.dtype.kind in "fc" and not np.array_equal(x, y, equal_nan=True):
                problems.append(f"{k}: max |diff| {np.nanmax(np.abs(x - y)):.3g}")
            elif x.dtype.kind not in "fc" and not np.array_equal(x, y):
                problems.append(f"{k}: values differ")
    return problems


def compare_folders(ref: Path, new: Path, ignore: set[str]) -> tuple[int, int]:
    """Print one line per compared file; return (files compared, files that differ)."""
    n = bad = 0
    for a in sorted(ref.rglob("*")):
        if a.suffix not in (".npz", ".json", ".bvh", ".csv") or not a.is_file():
            continue
        rel = a.relative_to(ref)
        b = new / rel
        n += 1
        if not b.is_file():
            problems = ["missing"]
        elif a.suffix == ".npz":
            problems = compare_npz(a, b)
        elif a.suffix == ".json":
            ja, jb = (_strip(json.loads(p.read_text()), ignore) for p in (a, b))
            problems = [] if ja == jb else ["data differ"]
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
    args = p.parse_args(argv)
    n, bad = compare_folders(args.reference, args.new, TIMING_KEYS | set(args.ignore))
    print(f"{n - bad} of {n} files equal" + ("" if not bad else f", {bad} differ"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
