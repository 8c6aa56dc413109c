"""``dualgait demo``: render, fit, track, evaluate and report, on a fresh machine, offline."""

from __future__ import annotations

import argparse

from dualgait import demo
from dualgait.cli.args import seed


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job: render, fit, track, evaluate, report",
                       description=demo.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="dualgait-demo", metavar="DIR",
                   help="output folder (default ./dualgait-demo)")
    p.add_argument("--quick", action="store_true", help="fewer gaits, characters and views (about a minute)")
    p.add_argument("--motions", default=None, metavar="DIR",
                   help="your own BVH walks (default: the embedded default gaits); the last is held out")
    p.add_argument("--characters", default=None, metavar="DIR",
                   help="your own rigged characters (.glb/.gltf/_rig.npz/.fbx/.blend); the last is held out")
    p.add_argument("--force", action="store_true", help="redo every stage")
    p.add_argument("--seed", type=seed, default=0, help="tracking seed (default 0)")
    p.set_defaults(run=demo.run)
