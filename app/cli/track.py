"""``dualgait track``: estimate a walk's 3-D kinematics from one camera's silhouettes."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from dualgait.track.settings import DEFAULT_PARTICLES
from dualgait.track.tracker import ALGORITHMS


def add_parser(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument("--particles", type=int, default=DEFAULT_PARTICLES,
                   help=f"pose-and-view particles (default {DEFAULT_PARTICLES})")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--camera", metavar="NPZ", default=None,
                   help="calibration: K, R, t (one or per frame), e.g. a sequence's truth.npz; "
                   "enables the hip filter, the global motion and ERR-II")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the video's, or 30)")
    p.add_argument("--subtractor", choices=("mog2", "knn"), default="mog2",
                   help="background subtraction for a video with --camera (default mog2; "
                   "without --camera a video's people are found as by `dualgait people`)")
    p.add_argument("--init", type=float, nargs=2, default=None, metavar=("PHASE_DEG", "VIEW_DEG"),
                   help="a rough initial pose phase and view; default: search")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_people_arguments(p)
    p.set_defaults(run=run_track)


def add_people_arguments(p: argparse.ArgumentParser) -> None:
    """--person, --all-people, --roi: whom of a video's people to track (see `dualgait people`)."""
    g = p.add_argument_group("people in a video", "a video's people are found and followed as by "
                             "`dualgait people`; by default the person with the most usable frames "
                             "is tracked")
    who = g.add_mutually_exclusive_group()
    who.add_argument("--person", type=int, default=None, metavar="ID",
                     help="track this person (an id of `dualgait people`)")
    who.add_argument("--all-people", action="store_true",
                     help="track everyone: one result folder person_ID per person under --out, with "
                     "people.json beside them")
    who.add_argument("--roi", type=float, nargs=4, default=None, metavar=("X", "Y", "W", "H"),
                     help="track the person inside this region (pixels) in their first usable frame")


def run_people_track(args: argparse.Namespace, tracker_for) -> int:
    """``track`` on a video: find its people, track the chosen ones, one result folder each."""
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.io import atomic_write_text
    from dualgait.track.people import find_people, select_people

    out = Path(args.out)
    people = find_people(args.input, fps=args.fps, progress=not args.quiet)
    roi = tuple(args.roi) if args.roi else None
    if roi is not None and not (roi[2] > 0 and roi[3] > 0 and all(map(math.isfinite, roi))):
        raise DualgaitInputError(None, "--roi needs finite X Y and a positive W H")
    chosen = select_people(people, args.person, roi, args.all_people)
    if args.person is None and roi is None and not args.all_people:
        print(f"tracking person {chosen[0].id} of {len(people.people)} (the most usable frames; "
              "see `dualgait people`, choose with --person ID)")
    if args.all_people:
        import json
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "people.json", json.dumps(people.to_json(), indent=1) + "\n")
    for person in chosen:
        obs = people.observation(person.id)
        where = out / f"person_{person.id}" if args.all_people else out
        if obs.valid.sum() < 2:
            print(f"person {person.id}: fewer than 2 usable frames, not tracked")
            continue
        tracker = tracker_for()
        t0 = time.perf_counter()
        result = tracker.track(obs)
        secs = time.perf_counter() - t0
        record = person.record(people.fps)
        result.meta.update({"model": str(Path(args.model).resolve()), "seed": args.seed, "camera": None,
                            "seconds": round(secs, 3), "video": str(Path(args.input).resolve()),
                            "person": person.id, "first_frame": record["first_frame"],
                            "image_motion": record["image_motion"]})
        result.save(where)
        reasons: dict[str, int] = {}
        for why in obs.flags.values():
            reasons[why] = reasons.get(why, 0) + 1
        bridged = ", ".join(f"{n} {why}" for why, n in sorted(reasons.items(), key=lambda kv: -kv[1]))
        bridged = f"; bridged: {bridged}" if bridged else ""
        print(f"{where}: person {person.id}, video frames {record['first_frame']}-{record['last_frame']} "
              f"({int(result.valid.sum())} of {result.n_frames} used{bridged}) in {secs:.1f} s")
    return 0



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
    from dualgait.track.observe import VIDEO_SUFFIXES
    is_video = Path(args.input).suffix.lower() in VIDEO_SUFFIXES and not Path(args.input).is_dir()
    if (not is_video or args.camera) and (args.person is not None or args.all_people or args.roi):
        raise DualgaitInputError(args.input, "--person, --all-people and --roi need a video input "
                                 "and no --camera")
    init = dict(init_phase=np.radians(args.init[0]), init_view_deg=args.init[1]) if args.init else {}
    if is_video and args.camera is None:
        model = load_model(args.model)
        return run_people_track(args, lambda: GaitTracker(model, algorithm=args.algorithm,
                                                          n_particles=args.particles, random_state=args.seed,
                                                          progress=not args.quiet, **init))
    model = load_model(args.model)
    obs = load_observation(args.input, args.fps, args.subtractor)
    camera = load_camera(args.camera, len(obs.masks)) if args.camera else None
    tracker = GaitTracker(model, algorithm=args.algorithm, n_particles=args.particles,
                          random_state=args.seed, progress=not args.quiet, **init)
    t0 = time.perf_counter()
    result = tracker.track(obs, camera=camera)
    secs = time.perf_counter() - t0
    result.meta.update({"model": str(Path(args.model).resolve()), "seed": args.seed,
                        "camera": str(Path(args.camera).resolve()) if args.camera else None,
                        "seconds": round(secs, 3)})
    result.save(out)
    for frame, why in obs.flags.items():
        print(f"frame {frame}: {why} (bridged by prediction)")
    print(f"{out}: {result.n_frames} frames ({int(result.valid.sum())} used) with {args.algorithm} "
          f"in {secs:.1f} s ({result.n_frames / secs:.1f} frames/s); estimated.bvh, result.npz, plots/")
    return 0

