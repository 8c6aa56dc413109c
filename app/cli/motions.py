"""``dualgait motions``: inspect motion files, export joint positions, synthesize gaits."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v

    p = sub.add_parser("motions", help="read, inspect and synthesize walking motions",
                       description=__doc__)
    msub = p.add_subparsers(dest="motions_command", required=True, metavar="COMMAND")

    q = msub.add_parser("inspect", help="report layout, timing, speed, cadence and gait cycles",
                        description="Report each file's layout, joints, fps, frames, dropped "
                        "frames, walking speed (m/s), cadence (steps/min) and gait cycles.")
    q.add_argument("files", nargs="+", metavar="FILE", help="BVH files")
    q.add_argument("--json", action="store_true", help="print one JSON list instead of text")
    q.set_defaults(run=run_inspect)

    q = msub.add_parser("joints", help="write per-frame world joint positions to .npz",
                        description="Write keys names, positions (F x J x 3, metres, Y up) and "
                        "fps of every joint of FILE (converter artefact frames dropped).")
    q.add_argument("file", metavar="FILE", help="a BVH file")
    q.add_argument("--out", required=True, metavar="NPZ", help="output .npz path")
    q.add_argument("--scale", type=v.positive_float, default=None,
                   help="metres per file unit (default: from the layout, or guessed)")
    q.add_argument("--keep-artefacts", action="store_true",
                   help="keep converter T-pose frames instead of dropping them")
    q.set_defaults(run=run_joints)

    q = msub.add_parser("synth", help="synthesize parametric walks as BVH (the default gaits)",
                        description="Synthesize walks with varied stride, cadence, arm swing, "
                        "knee flexion, trunk lean and pelvis rotation, in the CMU MB layout.")
    q.add_argument("--out", required=True, metavar="DIR", help="output folder")
    q.add_argument("--count", type=v.int_in(1, 10_000), default=12, help="how many gaits (default 12)")
    q.add_argument("--seed", type=v.seed, default=0, help="random seed (default 0)")
    q.add_argument("--cycles", type=v.int_in(1, 1000), default=4, help="gait cycles per file (default 4)")
    q.add_argument("--fps", type=v.float_in(1, 1000), default=120.0, help="frame rate (default 120)")
    q.set_defaults(run=run_synth)


def run_inspect(args: argparse.Namespace) -> int:
    from dualgait.render.motion.report import format_report, inspect_motion

    infos = [inspect_motion(f) for f in args.files]  # all parsed before anything is printed
    if args.json:
        json.dump(infos, sys.stdout, indent=1, allow_nan=False)
        print()
    else:
        print("\n".join(format_report(i) for i in infos))
    return 0


def run_joints(args: argparse.Namespace) -> int:
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.io import atomic_savez
    from dualgait.render.motion.artefacts import drop_artefacts
    from dualgait.render.motion.bvh import read_bvh
    from dualgait.render.motion.fk import forward_kinematics

    if not args.out.endswith(".npz"):
        raise DualgaitInputError(args.out, "--out must end in .npz")
    if args.scale is not None and not args.scale > 0:
        raise DualgaitInputError(None, f"--scale must be > 0, got {args.scale}")
    motion = read_bvh(args.file)
    if not args.keep_artefacts:
        motion = drop_artefacts(motion)
    pose = forward_kinematics(motion, args.scale)
    atomic_savez(args.out, names=np.array(pose.names), positions=pose.positions,
                 fps=np.float64(motion.fps))
    print(f"{args.out}: {motion.n_frames} frames x {len(pose.names)} joints")
    return 0


def run_synth(args: argparse.Namespace) -> int:
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.motion.synth import write_default_gaits

    for name in ("count", "cycles"):
        if getattr(args, name) < 1:
            raise DualgaitInputError(None, f"--{name} must be >= 1")
    if not args.fps > 0:
        raise DualgaitInputError(None, "--fps must be > 0")
    paths = write_default_gaits(Path(args.out), args.count, np.random.default_rng(args.seed),
                                n_cycles=args.cycles, fps=args.fps)
    print(f"wrote {len(paths)} gaits to {args.out}")
    return 0
