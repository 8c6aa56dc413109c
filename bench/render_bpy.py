"""Benchmark: steady-state silhouettes per second of the bpy backend against the raster one.

    python bench/render_bpy.py [--frames N] [--size PX] [--engines workbench,cycles] [--rounds R]

Poses male_average with a 30-pose default walking cycle, one camera per frame
going round the 12 standard views, and renders N frames per round at PX x PX
with each backend after a warm-up call (Blender's first render sets up its
GL context and the mesh). Rounds alternate between backends, so background load
hits all of them alike; the best round is reported (the median in brackets).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.assets import default_motions  # noqa: E402
from dualgait.render.backends.raster import render_masks as raster_masks  # noqa: E402
from dualgait.render.camera import DEFAULT_VIEWS, view_camera  # noqa: E402
from dualgait.render.characters import default_characters, load_character  # noqa: E402
from dualgait.render.motion.walks import load_walk  # noqa: E402
from dualgait.render.retarget import retarget  # noqa: E402
from dualgait.render.skinning import ground, skin  # noqa: E402


def workload(n_frames: int, size: int):
    """Posed vertices (N, V, 3), faces and one camera per frame."""
    path = next(p for p in default_characters() if p.name.startswith("male_average"))
    character = load_character(path)
    motion = load_walk(default_motions()[0]).cycles[0].motion
    verts = skin(character, ground(character, retarget(motion, character)))
    idx = np.arange(n_frames) % len(verts)
    target = np.array([0.0, character.stature / 2, 0.0])
    cameras = [view_camera(DEFAULT_VIEWS[k % len(DEFAULT_VIEWS)], target, width=size, height=size)
               for k in range(n_frames)]
    return verts[idx], character.faces, cameras


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--engines", default="auto,cycles",
                    help="comma-separated bpy engines: auto (the backend's default), "
                    "workbench, cycles")
    args = ap.parse_args(argv)
    try:
        from dualgait.render.backends.blender import choose_engine
        from dualgait.render.backends.blender import render_masks as bpy_masks
    except ImportError as err:
        print(f"bench: bpy is not available ({err})", file=sys.stderr)
        return 2
    verts, faces, cameras = workload(args.frames, args.size)
    runs = {"raster": lambda: raster_masks(verts, faces, cameras)}
    for name in args.engines.split(","):
        engine = None if name == "auto" else name
        label = f"bpy {choose_engine(engine).removeprefix('BLENDER_').lower()}" + \
            (" (default)" if engine is None else "")
        runs[label] = (lambda e: lambda: bpy_masks(verts, faces, cameras, engine=e))(engine)
    masks = {}
    for label, run in runs.items():  # warm-up: GL context, mesh, caches
        masks[label] = run()
    times: dict[str, list[float]] = {label: [] for label in runs}
    for _ in range(args.rounds):
        for label, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[label].append((time.perf_counter() - t0) / args.frames)
    ref = masks["raster"]
    print(f"{args.frames} frames of {args.size}x{args.size}, {faces.shape[0]:,} triangles, "
          f"best of {args.rounds} rounds (median)")
    base = min(times["raster"])
    for label, ts in times.items():
        best, med = min(ts), float(np.median(ts))
        m = masks[label]
        iou = ((m & ref).sum(axis=(1, 2)) / np.maximum((m | ref).sum(axis=(1, 2)), 1)).min()
        print(f"{label:22s} {best * 1000:7.1f} ms/frame ({med * 1000:6.1f})  "
              f"{1 / best:7.1f} silhouettes/s  {best / base:5.1f}x raster's time  "
              f"min IoU vs raster {iou:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
