"""``dualgait fit``: learn KGGM, VGGM and the manifolds from a rendered training set."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v

    p = sub.add_parser("fit", help="learn KGGM, VGGM and the manifolds from a training set",
                       description="Fit the dual gait model to a rendered training set "
                       "(dualgait render training) and save it as one model file.")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--out", required=True, metavar="MODEL", help="model file (.npz)")
    p.add_argument("--gaits", type=v.count, default=None, help="use the first N gaits (default all)")
    p.add_argument("--shapes", nargs="+", default=None, metavar="SHAPE",
                   help="characters to use, by name or index (default all)")
    p.add_argument("--plots", default=None, metavar="DIR", help="write manifold PNGs here")
    p.add_argument("--ranks", type=v.count, nargs=3, default=None, metavar=("VIEW", "SHAPE", "GAIT"),
                   help="VGGM dimensions kept per mode (default all)")
    p.add_argument("--pixel-rank", type=v.count, default=500, help="VGGM appearance dimensions")
    p.add_argument("--kernels", type=v.int_in(3, 1000), nargs=2, default=(10, 20), metavar=("KGGM", "VGGM"),
                   help="RBF centres on the pose circle (default 10 20)")
    p.set_defaults(run=run_fit)



def run_fit(args: argparse.Namespace) -> int:
    from dualgait.model.fit import fit_dual_model, select
    from dualgait.model.plots import write_manifold_plots
    from dualgait.render.dataset import load_training
    from dualgait.render.errors import DualgaitInputError

    if not args.out.endswith(".npz"):
        raise DualgaitInputError(args.out, "--out must end in .npz")
    from dualgait.model.kggm import KGGM
    from dualgait.model.vggm import VGGM

    if min(args.kernels) < 3 or args.pixel_rank < 1 or (args.ranks and min(args.ranks) < 1):
        raise DualgaitInputError(None, "--kernels must be >= 3, --ranks and --pixel-rank >= 1")
    data = load_training(args.dataset)
    select([str(n) for n in data.kinematics["gait_names"]], args.gaits, "--gaits")  # flag named in errors
    select([c["name"] for c in data.manifest["characters"]], args.shapes, "--shapes")
    model = fit_dual_model(data, gaits=args.gaits, shapes=args.shapes, kggm=KGGM(args.kernels[0]),
                           vggm=VGGM(args.kernels[1], ranks=args.ranks or (None, None, None),
                                     pixel_rank=args.pixel_rank))
    model.save(args.out)
    if args.plots:
        write_manifold_plots(model, args.plots)
    print(f"{args.out}: {model.n_gaits} gaits, {len(model.shape_names)} shapes, "
          f"{len(model.view_angles)} views; gait order {' '.join(map(str, model.kinematic_order))}")
    return 0
