"""``dualgait render``: multi-view training silhouettes and test sequences."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v
    from dualgait.render.backends import BACKENDS

    p = sub.add_parser("render", help="render training silhouettes and test sequences",
                       description=__doc__)
    rsub = p.add_subparsers(dest="render_command", required=True, metavar="COMMAND")
    q = rsub.add_parser("training", help="every gait x shape x view x pose silhouette",
                        description="Render one normalized silhouette per gait (the first walking "
                        "cycle of each motion), shape (character), view and pose, with the "
                        "kinematics, into a resumable dataset folder.")
    q.add_argument("--motions", nargs="+", required=True, metavar="PATH",
                   help="BVH files or folders of them (default gaits: assets/motions)")
    q.add_argument("--characters", nargs="+", required=True, metavar="PATH",
                   help="character files (.npz rig, .glb/.gltf, .fbx/.blend) or folders")
    views = q.add_mutually_exclusive_group()
    views.add_argument("--views", type=v.views, default=12, help="views 360/N degrees apart (default 12)")
    views.add_argument("--angles", type=v.angle, nargs="+", default=None, metavar="DEG",
                       help="view angles in degrees, instead of --views")
    q.add_argument("--elevation", type=v.float_in(-85, 85), default=0.0, help="camera elevation in degrees")
    q.add_argument("--distance", type=v.float_in(0.1, 1000), default=5.0, help="camera distance in metres")
    q.add_argument("--poses", type=v.int_in(1, 10_000), default=30, help="poses per gait cycle (default 30)")
    q.add_argument("--backend", choices=BACKENDS, default="raster")
    q.add_argument("--workers", type=v.int_in(1, 1024), default=os.cpu_count() or 1,
                   help="parallel processes (default: one per core)")
    q.add_argument("--force", action="store_true", help="render everything again")
    q.add_argument("--bone-map", default=None, metavar="JSON",
                   help="canonical joint -> rig joint names, for rigs no known layout fits "
                   "(examples in assets/bone_maps)")
    q.add_argument("--out", required=True, metavar="DIR")
    q.set_defaults(run=run_training)

    q = rsub.add_parser("sequence", help="a whole trial as a camera sees it, with truth.npz",
                        description="Render full-frame silhouettes (PNG) of the walker moving "
                        "through the scene, and truth.npz (joints, cameras, view, hip, cycles).")
    q.add_argument("--motion", required=True, metavar="BVH")
    q.add_argument("--character", required=True, metavar="MESH")
    where = q.add_mutually_exclusive_group()
    where.add_argument("--view", type=v.angle, default=None, metavar="DEG",
                       help="fixed camera at this view angle (default 90)")
    where.add_argument("--orbit", type=v.orbit, default=None, metavar="START_DEG:DEG_PER_S",
                       help="camera orbiting the walker")
    q.add_argument("--fps", type=v.float_in(1, 1000), default=30.0)
    q.add_argument("--distance", type=v.float_in(0.1, 1000), default=6.0, help="camera distance in metres")
    q.add_argument("--backend", choices=BACKENDS, default="raster")
    q.add_argument("--bone-map", default=None, metavar="JSON", help="as for render training")
    q.add_argument("--out", required=True, metavar="DIR")
    q.set_defaults(run=run_sequence)

    q = rsub.add_parser("opengait", help="export silhouettes in OpenGait's 64x64 .pkl layout",
                        description="Export a training set or a rendered sequence as OpenGait "
                        "data: ROOT/subject/type/view/view.pkl, uint8 (frames, 64, 64).")
    q.add_argument("source", metavar="DIR", help="a training set or a sequence folder")
    q.add_argument("--out", required=True, metavar="ROOT")
    q.set_defaults(run=run_opengait)


def run_opengait(args: argparse.Namespace) -> int:
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.opengait import export_sequence, export_training

    src = Path(args.source)
    if (src / "manifest.json").exists():
        n = export_training(src, args.out)
    elif (src / "frames").is_dir():
        n = export_sequence(src, args.out)
    else:
        raise DualgaitInputError(src, "neither a training set nor a rendered sequence")
    print(f"{args.out}: {n} OpenGait .pkl files")
    return 0


def _expand(paths: list[str], suffixes: tuple[str, ...], what: str) -> list[str]:
    from dualgait.render.errors import DualgaitInputError

    out = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            found = sorted(str(f) for f in path.iterdir() if f.suffix.lower() in suffixes
                           and not (what == "--characters" and f.suffix == ".glb"
                                    and (path / f"{f.stem}_rig.npz").exists()))
            if not found:
                raise DualgaitInputError(path, f"{what}: folder holds no {'/'.join(suffixes)} files")
            out += found
        elif path.is_file():
            out.append(str(path))
        else:
            raise DualgaitInputError(path, f"{what}: no such file or folder")
    return out


def run_training(args: argparse.Namespace) -> int:
    from dualgait.render.characters import CHARACTER_SUFFIXES
    from dualgait.render.dataset import RenderConfig, load_training, render_training
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.montage import write_training_montage

    for name in ("views", "poses", "workers"):
        if getattr(args, name) < 1:
            raise DualgaitInputError(None, f"--{name} must be >= 1")
    if not -85 <= args.elevation <= 85 or not args.distance > 0:
        raise DualgaitInputError(None, "--elevation must be within +-85 deg and --distance > 0")
    angles = args.angles if args.angles else [360.0 * k / args.views for k in range(args.views)]
    config = RenderConfig(views=tuple(float(a) for a in angles), n_poses=args.poses,
                          backend=args.backend, elevation=args.elevation, distance=args.distance,
                          focal_px=100.0 * args.distance)
    motions = _expand(args.motions, (".bvh",), "--motions")
    characters = _expand(args.characters, CHARACTER_SUFFIXES, "--characters")
    manifest = render_training(motions, characters, args.out, config, args.workers, args.force,
                               bone_map=args.bone_map)
    data = load_training(args.out)
    write_training_montage(data.masks[0, 0], Path(args.out) / "montage.png", scale=2)
    c = manifest["counts"]
    print(f"{args.out}: {c['silhouettes']} silhouettes ({c['gaits']} gaits x {c['shapes']} shapes "
          f"x {c['views']} views x {c['poses']} poses); montage.png")
    return 0


def run_sequence(args: argparse.Namespace) -> int:
    from dualgait.render.sequence import SequenceCamera, parse_orbit, render_sequence

    if args.orbit is not None:
        start, rate = parse_orbit(args.orbit)
        spec = SequenceCamera(view_deg=start, orbit_deg_s=rate, distance=args.distance)
    else:
        spec = SequenceCamera(view_deg=90.0 if args.view is None else args.view,
                              distance=args.distance)
    info = render_sequence(args.motion, args.character, args.out, spec, args.fps, args.backend,
                           bone_map=args.bone_map)
    print(f"{args.out}: {info['frames']} frames, truth.npz")
    return 0
