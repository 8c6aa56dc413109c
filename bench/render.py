"""Benchmark: render the paper-size training set and compare the backends, in one run.

    python bench/render.py [--backends raster,pyrender,bpy] [--full BACKEND ...]

The paper-size set is 20 gaits x 5 characters x 12 views x 30 poses = 36,000
silhouettes (the embedded default gaits and the first five shipped
characters). ``raster`` renders it whole with one worker per core; the other
backends render one gait x one character (360 silhouettes) and their time for
the whole set is projected from that rate (``--full`` renders them whole too).
Peak memory is the largest resident set of the job and its workers.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.assets import default_motions  # noqa: E402
from dualgait.render.characters import default_characters  # noqa: E402
from dualgait.render.dataset import RenderConfig, render_training  # noqa: E402

TARGETS_S = {"raster": 60.0, "bpy": 600.0}


def peak_rss_mb() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0


def run(backend: str, motions, characters, workers: int) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        m = render_training(motions, characters, tmp, RenderConfig(backend=backend), workers,
                            progress=False)
        return time.perf_counter() - t0, m["counts"]["silhouettes"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backends", default="raster,pyrender,bpy")
    p.add_argument("--full", nargs="*", default=["raster"], help="backends to render whole")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = p.parse_args()
    motions, chars = default_motions()[:20], default_characters()[:5]
    total = len(motions) * len(chars) * 12 * 30
    rows = []
    for backend in args.backends.split(","):
        try:
            if backend in args.full:
                secs, n = run(backend, motions, chars, args.workers)
                whole = secs
            else:
                secs, n = run(backend, motions[:1], chars[:1], 1)
                whole = secs / n * total / args.workers
        except Exception as err:  # a backend that cannot run here is reported, not fatal
            print(f"{backend:9s} unavailable: {type(err).__name__}: {err}")
            continue
        rows.append((backend, n, secs, n / secs, whole))
        target = TARGETS_S.get(backend)
        goal = f"  (target {target:.0f} s: {whole / target:.2f} of it)" if target else ""
        how = "measured" if backend in args.full else "projected"
        print(f"{backend:9s} {n:6d} silhouettes in {secs:7.1f} s = {n / secs:7.0f}/s; "
              f"paper-size set {whole:7.1f} s {how}{goal}")
    base = next((r for r in rows if r[0] == "raster"), None)
    if base:
        for r in rows:
            print(f"  {r[0]:9s} speed relative to raster: {r[3] / base[3]:.3f}")
    print(f"peak memory of the render jobs: {peak_rss_mb():.0f} MB (target 2048 MB)")
    print(f"{os.cpu_count()} cores, workers {args.workers}, paper-size set {total} silhouettes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
