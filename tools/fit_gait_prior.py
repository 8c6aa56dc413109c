"""Refit render/motion/gait_prior.json from CMU MotionBuilder-layout walks.

    python tools/fit_gait_prior.py ../shared/data/cmu_walk/*.bvh

Every accepted walking cycle of every file is used (runs and irregular cycles
are rejected by the cycle detector, not by name). The fitted prior holds only
summary statistics: the mean walk, parameter distribution and median skeleton.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.render.motion.fk import motion_unit  # noqa: E402
from dualgait.render.motion.gait_prior import DEFAULT_PRIOR, fit_gait_prior  # noqa: E402
from dualgait.render.motion.skeletons import detect_layout  # noqa: E402
from dualgait.render.motion.walks import load_walk  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", nargs="+")
    parser.add_argument("--out", default=str(DEFAULT_PRIOR))
    parser.add_argument("--poses", type=int, default=64, help="phase samples per cycle")
    args = parser.parse_args()
    cycles, unit = [], None
    for f in args.files:
        walk = load_walk(f, args.poses)
        if detect_layout(walk.motion.skeleton.names)[0].name != "cmu_mb":
            print(f"skip {f}: not the CMU MB layout", file=sys.stderr)
            continue
        unit = motion_unit(walk.motion)
        cycles += walk.cycles
    prior = fit_gait_prior(cycles, unit)
    prior.save(args.out)
    print(f"{args.out}: {prior.n_cycles} cycles from {len(args.files)} files")
    for name, lo, mu, hi in zip(__import__("dualgait.render.motion.gait_prior", fromlist=["x"]).PARAMETERS,
                                prior.param_min, prior.param_mean, prior.param_max):
        print(f"  {name:16s} {lo:8.3f} {mu:8.3f} {hi:8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
