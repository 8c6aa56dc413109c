"""``dualgait track``: estimate a walk's 3-D kinematics from one camera's silhouettes."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from dualgait.track.tracker import ALGORITHMS


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v

    p = sub.add_parser("track", help="estimate a walk's 3-D kinematics from one camera's silhouettes",
                       description="Track pose, view, shape and gait through a silhouette sequence "
                       "(a folder of images or a static-camera video) with a fitted model, and write "
                       "a result folder: result.npz, estimated.bvh, latents.csv, silhouettes/, plots/.")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("input", metavar="INPUT", help="folder of silhouette images, or a video file")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="alg3",
                   help="alg1 no segmental gait model, alg2 offline alg1 with the gait fixed, alg3 "
                   "SJD-MCMC with online modes (default), alg4 offline with alg3's modes")
    p.add_argument("--particles", type=v.particles, default=300, help="pose-and-view particles (default 300)")
    p.add_argument("--seed", type=v.seed, default=0, help="random seed (default 0)")
    p.add_argument("--camera", metavar="NPZ", default=None,
                   help="calibration: K, R, t (one or per frame), e.g. a sequence's truth.npz; "
                   "enables the hip filter, the global motion and ERR-II")
    p.add_argument("--fps", type=v.fps, default=None, help="frame rate (default: the video's, or 30)")
    p.add_argument("--subtractor", choices=("mog2", "knn"), default="mog2",
                   help="background subtraction for video (default mog2)")
    p.add_argument("--init", type=v.angle, nargs=2, default=None, metavar=("PHASE_DEG", "VIEW_DEG"),
                   help="a rough initial pose phase and view; default: search")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=run_track)



def run_track(args: argparse.Namespace) -> int:
    import numpy as np
    from dualgait.model.dual import load_model
    from dualgait.render.errors import DualgaitInputError
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import load_observation
    from dualgait.track.tracker import GaitTracker

    if args.particles < 10:
        raise DualgaitInputError(None, "--particles must be >= 10")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise DualgaitInputError(None, "--fps must be a positive number")
    if args.init is not None and not all(math.isfinite(v) for v in args.init):
        raise DualgaitInputError(None, "--init takes two finite angles in degrees")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise DualgaitInputError(out, "--out exists and is not a folder")
    model = load_model(args.model)
    obs = load_observation(args.input, args.fps, args.subtractor)
    camera = load_camera(args.camera, len(obs.masks)) if args.camera else None
    init = dict(init_phase=np.radians(args.init[0]), init_view_deg=args.init[1]) if args.init else {}
    tracker = GaitTracker(args.algorithm, n_particles=args.particles, **init)
    t0 = time.perf_counter()
    result = tracker.track(model, obs, np.random.default_rng(args.seed), camera=camera,
                           progress=not args.quiet)
    secs = time.perf_counter() - t0
    result.meta.update({"model": str(Path(args.model).resolve()), "seed": args.seed,
                        "camera": str(Path(args.camera).resolve()) if args.camera else None,
                        "seconds": round(secs, 3)})
    write_result_folder(result, out, obs.masks, tracker.trace_)
    for frame, why in obs.flags.items():
        print(f"frame {frame}: {why} (bridged by prediction)")
    print(f"{out}: {result.n_frames} frames ({int(result.valid.sum())} used) with {args.algorithm} "
          f"in {secs:.1f} s ({result.n_frames / secs:.1f} frames/s); estimated.bvh, result.npz, plots/")
    return 0


def write_result_folder(result, out: Path, masks, trace) -> None:
    """The whole result folder (arrays, BVH, silhouettes, plots), built aside and moved in at once.

    A failure leaves ``out`` as it was; a finished folder replaces an earlier
    result there (and its stale evaluation).
    """
    from dualgait.render.io import atomic_dir
    from dualgait.track.plots import write_track_plots
    from dualgait.track.result import save_result

    with atomic_dir(out) as tmp:
        save_result(result, tmp, masks)
        write_track_plots(result, tmp / "plots", trace)
