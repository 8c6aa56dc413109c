"""Benchmark: steady-state silhouettes per second, pyrender backend against the raster one.

    python bench/render_pyrender.py [--size 200] [--views 12] [--repeats 5]

Renders one default character through one walking cycle from ``--views``
views (0, 30, ... deg) at ``--size`` x ``--size`` with both backends in the
same run. The first pyrender call (context creation, shader compilation) is
timed apart; the rates are the best of ``--repeats`` timed passes, per frame,
skinning excluded. Also prints the IoU of the two backends' masks.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from dualgait.assets import default_motions  # noqa: E402
from dualgait.render.backends import get_backend  # noqa: E402
from dualgait.render.camera import view_camera  # noqa: E402
from dualgait.render.characters import default_characters, load_character  # noqa: E402
from dualgait.render.motion.walks import load_walk  # noqa: E402
from dualgait.render.retarget import retarget  # noqa: E402
from dualgait.render.skinning import ground, skin  # noqa: E402


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _gl_renderer() -> str:
    """The GL_RENDERER string of the cached 200x200-or-other context, if one can be queried."""
    try:
        from dualgait.render.backends import gl
        from OpenGL import GL

        ctx = next(iter(gl._contexts.values()))
        ctx.renderer._platform.make_current()
        return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception:  # noqa: BLE001 - informative only
        return "unknown"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=200)
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)

    c = load_character(default_characters()[3])
    cyc = load_walk(default_motions()[0]).cycles[0].motion
    pose = ground(c, retarget(cyc, c))
    V1 = skin(c, pose)
    degs = np.arange(args.views) * (360 / args.views)
    V = np.concatenate([V1] * args.views)
    cams = [view_camera(d, pose.positions[q, 0], width=args.size, height=args.size)
            for d in degs for q in range(len(V1))]
    n = len(cams)

    raster = get_backend("raster")
    t0 = time.perf_counter()
    gl_fn = get_backend("pyrender")
    t_import = time.perf_counter() - t0
    from dualgait.render.backends import gl

    t0 = time.perf_counter()
    gl_masks = gl_fn(V[:1], c.faces, cams[:1])
    t_first = time.perf_counter() - t0

    gl_masks = gl_fn(V, c.faces, cams)
    ref = raster(V, c.faces, cams)
    inter = (gl_masks & ref).sum(axis=(1, 2))
    iou = inter / np.maximum((gl_masks | ref).sum(axis=(1, 2)), 1)

    t_gl = _best(lambda: gl_fn(V, c.faces, cams), args.repeats)
    t_raster = _best(lambda: raster(V, c.faces, cams), args.repeats)

    print(f"character {c.name}: {len(c.vertices)} vertices, {len(c.faces)} triangles; "
          f"{n} frames ({args.views} views x {len(V1)} poses) at {args.size}x{args.size}; "
          f"{os.cpu_count()} CPUs")
    print(f"pyrender platform {gl.PLATFORM} ({_gl_renderer()}); import {t_import:.2f} s, "
          f"first frame (context, shaders) {t_first:.2f} s")
    print(f"pyrender: {n / t_gl:8.1f} silhouettes/s  ({1000 * t_gl / n:.2f} ms/frame)")
    print(f"raster:   {n / t_raster:8.1f} silhouettes/s  ({1000 * t_raster / n:.2f} ms/frame)")
    print(f"pyrender / raster: {t_raster / t_gl:.2f}x the rate")
    print(f"IoU pyrender vs raster: min {iou.min():.4f}, mean {iou.mean():.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
