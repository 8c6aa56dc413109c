"""``dualgait track``: estimate a walk's 3-D kinematics from one camera's silhouettes."""

from __future__ import annotations

import argparse
from pathlib import Path

from dualgait.batch import write_result_folder  # noqa: F401  (the demo writes its folders with it)
from dualgait.track.tracker import ALGORITHMS


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli.render import add_ray_argument

    p = sub.add_parser("track", help="estimate a walk's 3-D kinematics from one camera's silhouettes",
                       description="Track pose, view, shape and gait through a silhouette sequence "
                       "(a folder of images or a static-camera video) with a fitted model, and write "
                       "a result folder: result.npz, estimated.bvh, latents.csv, silhouettes/, plots/. "
                       "Several inputs: one result folder each under --out (a rendered sequence "
                       "folder stands for its frames/), summary.csv and a printed table.")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("input", metavar="INPUT", nargs="+",
                   help="folder of silhouette images, or a video file (several: a batch)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="the result folder (several inputs: the folder of their result folders)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="alg3",
                   help="alg1 no segmental gait model, alg2 offline alg1 with the gait fixed, alg3 "
                   "SJD-MCMC with online modes (default), alg4 offline with alg3's modes")
    p.add_argument("--particles", type=int, default=300, help="pose-and-view particles (default 300)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0; every input of a batch)")
    p.add_argument("--camera", metavar="NPZ", default=None,
                   help="calibration: K, R, t (one or per frame), e.g. a sequence's truth.npz; "
                   "enables the hip filter, the global motion and ERR-II (a batch: every input)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the video's, or 30)")
    p.add_argument("--subtractor", choices=("mog2", "knn"), default="mog2",
                   help="background subtraction for video (default mog2)")
    p.add_argument("--init", type=float, nargs=2, default=None, metavar=("PHASE_DEG", "VIEW_DEG"),
                   help="a rough initial pose phase and view; default: search")
    add_ray_argument(p, "a batch: one Ray task per input; --out must be a folder every node sees")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=run_track)


def settings_of(args: argparse.Namespace):
    from dualgait.batch import TrackSettings

    return TrackSettings(args.algorithm, args.particles, args.seed, args.camera, args.fps,
                         args.subtractor, tuple(args.init) if args.init else None)


def run_track(args: argparse.Namespace) -> int:
    from dualgait.batch import TrackJob, track_input

    if args.ray is not None:
        from dualgait.cluster import import_ray

        import_ray()  # before any work: without Ray, one line naming the extra
    settings = settings_of(args)
    settings.check()
    if len(args.input) > 1:
        return run_batch(args, settings)
    if args.ray is not None:
        from dualgait.cluster import ClusterSettings, connected, run_on_cluster

        job = TrackJob(str(Path(args.model).resolve()), str(Path(args.input[0]).resolve()),
                       str(Path(args.out).resolve()), settings)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with connected(args.ray):
            ((_, row, _),) = run_on_cluster(track_input, [job], ClusterSettings(),
                                            Path(job.out).parent, lambda j: j.input)
    else:
        row = track_input(TrackJob(args.model, args.input[0], args.out, settings,
                                   progress=not args.quiet))
    for frame, why in row["flags"].items():
        print(f"frame {frame}: {why} (bridged by prediction)")
    secs = row["seconds"]
    print(f"{args.out}: {row['frames']} frames ({row['used']} used) with {args.algorithm} "
          f"in {secs:.1f} s ({row['frames'] / secs:.1f} frames/s); estimated.bvh, result.npz, plots/")
    return 0


def run_batch(args: argparse.Namespace, settings) -> int:
    """Several inputs: one result folder each under --out, a summary; 1 if any input failed."""
    import sys

    from dualgait.batch import batch_jobs, error_line, format_summary, local_jobs, track_batch

    jobs = batch_jobs(args.model, args.input, args.out, settings)
    if args.ray is None:
        rows = track_batch(jobs, args.out, local_jobs, progress=not args.quiet)
    else:
        from dualgait.batch import track_or_report
        from dualgait.cluster import ClusterSettings, connected, run_on_cluster

        Path(args.out).mkdir(parents=True, exist_ok=True)
        with connected(args.ray):
            rows = track_batch(jobs, args.out, lambda js: run_on_cluster(
                track_or_report, js, ClusterSettings(), Path(args.out), lambda j: j.input),
                progress=not args.quiet)
    print(format_summary(rows))
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        print(error_line(r), file=sys.stderr)
    print(f"{args.out}: {len(rows) - len(failed)} of {len(rows)} inputs tracked; summary.csv")
    return 1 if failed else 0
