"""``dualgait demo``: the main job on a fresh machine.

For now it synthesizes the embedded default gaits and reports on their
motion (layout, speed, cadence, gait cycles); the full pipeline (render,
fit, track, Blender) grows into this command stage by stage.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job: synthesize default gaits and report",
                       description=__doc__)
    p.add_argument("--out", default="dualgait-demo", metavar="DIR",
                   help="output folder (default ./dualgait-demo)")
    p.add_argument("--count", type=int, default=12, help="how many gaits (default 12)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from render.errors import DualgaitInputError
    from render.io import atomic_write_text
    from render.motion.report import format_report, inspect_motion
    from render.motion.synth import write_default_gaits

    if args.count < 1:
        raise DualgaitInputError(None, "--count must be >= 1")
    out = Path(args.out)
    paths = write_default_gaits(out / "motions", args.count, np.random.default_rng(args.seed))
    infos = [inspect_motion(p) for p in paths]
    for info in infos:
        print(format_report(info))
    ok = sum(bool(i["cycles"]) for i in infos)
    print(f"\n{ok} of {len(infos)} synthesized gaits yield a complete walking cycle; "
          f"motions in {out / 'motions'}")
    atomic_write_text(out / "motion_report.json", json.dumps(infos, indent=1) + "\n")
    return 0 if ok == len(infos) else 1
