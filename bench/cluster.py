"""Benchmark: Ray against the local process pool, and bpy on a two-node cluster.

    python bench/cluster.py [--gaits 20] [--characters 5] [--views 12] [--poses 30]
                            [--workers 2] [--rounds 2] [--bpy 4x2x6x10] [--skip-bpy]

1. A bpy set (``GxCxVxP``) through a two-node Ray cluster started on this machine
   (one CPU per node, as in tests/test_cluster.py), in silhouettes per second,
   beside the same set with a local pool of two processes.
2. The paper-size raster training set (20 gaits x 5 characters x 12 views x 30
   poses: 100 shards) rendered with ``--workers`` local processes and through a
   local Ray instance with as many CPUs, rounds alternating so that background
   load hits both alike; the ratio of the best times is Ray's overhead (target
   <= 1.2). Ray's start-up is timed apart (a session pays it once); the first
   round also starts Ray's worker processes.

Both datasets are checked equal to the local run's, shard hash for shard hash.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.assets import default_motions  # noqa: E402
from dualgait.render.camera import DEFAULT_VIEWS  # noqa: E402
from dualgait.render.characters import default_characters  # noqa: E402
from dualgait.render.dataset import RenderConfig, render_training  # noqa: E402


def _timed(fn) -> tuple[float, dict]:
    t0 = time.perf_counter()
    manifest = fn()
    return time.perf_counter() - t0, manifest


def raster_overhead(args, root: Path) -> None:
    from dualgait.cluster import RayShardRunner, connected

    motions = [str(p) for p in default_motions()[:args.gaits]]
    chars = [str(p) for p in default_characters()[:args.characters]]
    views = tuple(float(DEFAULT_VIEWS[k * len(DEFAULT_VIEWS) // args.views]) for k in range(args.views)) \
        if args.views <= len(DEFAULT_VIEWS) else tuple(360.0 * k / args.views for k in range(args.views))
    config = RenderConfig(views=views, n_poses=args.poses)
    n = len(motions) * len(chars) * len(views) * args.poses
    print(f"raster: {len(motions)} gaits x {len(chars)} characters x {len(views)} views x "
          f"{args.poses} poses = {n} silhouettes in {len(motions) * len(chars)} shards")
    t0 = time.perf_counter()
    with connected("local") as ray:
        print(f"ray: local instance with {ray.cluster_resources().get('CPU', 0):g} CPUs up in "
              f"{time.perf_counter() - t0:.1f} s")
        local, remote = [], []
        for r in range(args.rounds):
            t, ref = _timed(lambda: render_training(motions, chars, root / f"local{r}", config,
                                                    workers=args.workers, progress=False))
            local.append(t)
            t, got = _timed(lambda: render_training(motions, chars, root / f"ray{r}", config,
                                                    runner=RayShardRunner(), progress=False))
            remote.append(t)
            print(f"round {r + 1}: local pool ({args.workers} processes) {local[-1]:.1f} s, "
                  f"ray {remote[-1]:.1f} s; {_differences(ref, got, root / f'local{r}', root / f'ray{r}')}")
    best_l, best_r = min(local), min(remote)
    print(f"raster: local {n / best_l:.0f} silhouettes/s, ray {n / best_r:.0f} silhouettes/s; "
          f"overhead ray / local = {best_r / best_l:.2f}x (target <= 1.2x)")


def _differences(a: dict, b: dict, dir_a: Path, dir_b: Path) -> str:
    """'shards identical', or which shards differ and by how many mask bits."""
    import numpy as np

    differ = sorted(k for k in a["shards"] if a["shards"][k] != b["shards"][k])
    if not differ:
        return "shards identical"
    notes = []
    for name in differ:
        with np.load(dir_a / "shards" / name) as x, np.load(dir_b / "shards" / name) as y:
            bits = int(np.unpackbits(x["masks"] ^ y["masks"]).sum())
            other = [k for k in x.files if k != "masks" and not np.array_equal(x[k], y[k])]
        notes.append(f"{name}: {bits} mask bits{', ' + ' '.join(other) if other else ''}")
    return f"{len(differ)} shards DIFFER ({'; '.join(notes)})"


def bpy_two_nodes(args, root: Path) -> None:
    from dualgait.cluster import RayShardRunner, connected

    from tests.ray_cluster import LoopbackCluster

    g, c, v, p = (int(x) for x in args.bpy.split("x"))
    motions = [str(m) for m in default_motions()[:g]]
    chars = [str(ch) for ch in default_characters()[:c]]
    config = RenderConfig(views=tuple(360.0 * k / v for k in range(v)), n_poses=p, backend="bpy")
    n = g * c * v * p
    print(f"bpy: {g} gaits x {c} characters x {v} views x {p} poses = {n} silhouettes in {g * c} shards")
    t, ref = _timed(lambda: render_training(motions, chars, root / "bpy_local", config, workers=2,
                                            progress=False))
    print(f"bpy: local pool of 2 processes {t:.1f} s = {n / t:.1f} silhouettes/s")
    cluster = LoopbackCluster(cpus=1)
    t0 = time.perf_counter()
    try:
        cluster.start()
        os.environ.update({k: cluster.env[k] for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")})
        print(f"bpy: two-node cluster (1 CPU each) up in {time.perf_counter() - t0:.1f} s")
        runner = RayShardRunner()
        with connected(cluster.address):
            t, got = _timed(lambda: render_training(motions, chars, root / "bpy_ray", config,
                                                    runner=runner, progress=False))
        assert got["shards"] == ref["shards"], "bpy shards from the cluster differ from the local ones"
        print(f"bpy: 2 Ray nodes ({len(set(runner.nodes_.values()))} used) {t:.1f} s = "
              f"{n / t:.1f} silhouettes/s (Blender start-up in each worker included); shards identical")
    finally:
        cluster.stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gaits", type=int, default=20)
    ap.add_argument("--characters", type=int, default=5)
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--poses", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--bpy", default="4x2x6x10", metavar="GxCxVxP", help="the bpy set")
    ap.add_argument("--skip-bpy", action="store_true")
    args = ap.parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix="dgbench"))
    try:
        if not args.skip_bpy:  # first: a local Ray would settle this process's auth token
            bpy_two_nodes(args, root)
        raster_overhead(args, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
