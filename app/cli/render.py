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
    add_ray_argument(q, "one Ray task per shard; --out must be a folder every node sees")
    q.add_argument("--out", required=True, metavar="DIR")
    q.set_defaults(run=run_training)

    q = rsub.add_parser("sequence", help="a whole trial as a camera sees it, with truth.npz",
                        description="Render full-frame silhouettes (PNG) of the walker moving "
                        "through the scene, and truth.npz (joints, cameras, view, elevation, hip, "
                        "cycles, per-frame visibility, every person's truth). With --background "
                        "also video.mp4, an RGB composite (the subject and any distractors in "
                        "clothing colours, shaded, with contact shadows, over the background) "
                        "and masks/ (the subject's visible mask in it). Subject size: a person "
                        "of stature S metres at depth D metres is focal * S / D pixels tall, so "
                        "the default 800 px focal length shows a 1.7 m walker 80-250 px tall from "
                        "about 5.5 to 17 m; --subject-px H picks the focal length that makes "
                        "the subject H px tall at the middle of the walk (80-250 is typical of "
                        "real footage).")
    q.add_argument("--motion", required=True, nargs="+", metavar="BVH",
                   help="the walk (several, or several characters: a batch, every motion on every "
                   "character, into --out/MOTION_CHARACTER)")
    q.add_argument("--character", required=True, nargs="+", metavar="MESH")
    where = q.add_mutually_exclusive_group()
    where.add_argument("--view", type=v.angle, default=None, metavar="DEG",
                       help="fixed camera at this view angle from the middle of the walk, at "
                       "1.2 m height (default 90)")
    where.add_argument("--orbit", type=v.orbit, default=None, metavar="START_DEG:DEG_PER_S",
                       help="camera orbiting the walker")
    where.add_argument("--camera-at", type=v.float_in(-1e4, 1e4), nargs=3, default=None,
                       metavar=("X", "Y", "Z"),
                       help="camera fixed in the world at this point (metres, Y up)")
    where.add_argument("--static-view", type=v.angle, default=None, metavar="DEG",
                       help="camera fixed in the world, placed --distance from the walker's hip "
                       "at the middle of the walk and seeing the walker from this body view "
                       "there (0 = faces the walker, 90 = their left side); the walk crosses "
                       "its view and the view angle changes along the path")
    q.add_argument("--look-at", type=v.float_in(-1e4, 1e4), nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="with --camera-at: the point it looks at (default: the walker's hip at "
                   "the middle of the walk)")
    high = q.add_mutually_exclusive_group()
    high.add_argument("--height", type=v.float_in(-100, 1000), default=None, metavar="M",
                      help="with --static-view: camera height above the floor (default 1.2)")
    high.add_argument("--elevation", type=v.float_in(-85, 85), default=None, metavar="DEG",
                      help="with --static-view: look down at the walker this much (10-45 like "
                      "a surveillance camera)")
    q.add_argument("--fps", type=v.float_in(1, 1000), default=30.0)
    q.add_argument("--distance", type=v.float_in(0.1, 1000), default=6.0,
                   help="camera distance in metres (default 6)")
    size = q.add_mutually_exclusive_group()
    size.add_argument("--focal", type=v.float_in(1, 1e5), default=800.0, metavar="PX",
                      help="focal length in pixels (default 800)")
    size.add_argument("--subject-px", type=v.float_in(4, 1e4), default=None, metavar="H",
                      help="choose the focal length so the subject is H px tall at the middle "
                      "of the walk")
    q.add_argument("--size", type=v.int_in(16, 8192), nargs=2, default=(640, 480), metavar=("W", "H"),
                   help="image size in pixels (default 640 480)")
    q.add_argument("--background", default=None, metavar="FILE",
                   help="a video (frames used in turn, looping) or an image, resized and "
                   "cropped to --size: write video.mp4, the RGB composite, and masks/")
    q.add_argument("--distractors", type=v.int_in(0, 50), default=0, metavar="N",
                   help="N other people walking other motions, directions and speeds, "
                   "crossing in front of and behind the subject (default 0); their truth is "
                   "in truth.npz, with or without --background")
    q.add_argument("--distractor-motions", nargs="+", default=None, metavar="BVH_OR_DIR",
                   help="their motions (default: the embedded default gaits)")
    q.add_argument("--distractor-characters", nargs="+", default=None, metavar="MESH_OR_DIR",
                   help="their characters (default: the shipped characters other than the "
                   "subject's)")
    q.add_argument("--noise", type=v.float_in(0, 255), default=None, metavar="LEVELS",
                   help="sensor noise, standard deviation in 8-bit levels (default 2)")
    q.add_argument("--blur", type=v.float_in(0, 50), default=None, metavar="PX",
                   help="Gaussian blur sigma in pixels (default 0.7)")
    q.add_argument("--drift", type=v.float_in(0, 1), default=None, metavar="GAIN",
                   help="global illumination drift amplitude, relative (default 0.08)")
    q.add_argument("--seed", type=v.seed, default=0, help="seed of everything drawn (default 0)")
    q.add_argument("--backend", choices=BACKENDS, default="raster",
                   help="renderer of the silhouettes in frames/ (the composite is always "
                   "the numpy raster)")
    q.add_argument("--bone-map", default=None, metavar="JSON", help="as for render training")
    add_ray_argument(q, "a batch: one Ray task per sequence; --out must be a folder every node sees")
    q.add_argument("--out", required=True, metavar="DIR")
    q.set_defaults(run=run_sequence)

    q = rsub.add_parser("opengait", help="export silhouettes in OpenGait's 64x64 .pkl layout",
                        description="Export a training set or a rendered sequence as OpenGait "
                        "data: ROOT/subject/type/view/view.pkl, uint8 (frames, 64, 64).")
    q.add_argument("source", metavar="DIR", help="a training set or a sequence folder")
    q.add_argument("--out", required=True, metavar="ROOT")
    q.set_defaults(run=run_opengait)


def add_ray_argument(p: argparse.ArgumentParser, what: str) -> None:
    """``--ray [ADDRESS]``: run on a Ray cluster (the ``cluster`` extra)."""
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help=f"run on a Ray cluster: 'auto', HOST:PORT or ray://HOST:PORT; alone, a "
                   f"local Ray instance ({what}; needs pip install 'dualgait[cluster]')")


def ray_nodes_line(nodes: dict[str, str], addresses: dict[str, str], unit: str) -> str:
    """``on 2 Ray nodes: 10.0.0.1 (7 shards), 10.0.0.2 (5 shards)``."""
    from collections import Counter

    counts = Counter(nodes.values())
    parts = [f"{addresses.get(n, n[:8])} ({k} {unit if k != 1 else unit.rstrip('s')})"
             for n, k in counts.most_common()]
    return f"on {len(counts)} Ray node{'s' if len(counts) != 1 else ''}: " + ", ".join(parts)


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

    if args.ray is not None:
        from dualgait.cluster import import_ray

        import_ray()  # before any work: without Ray, one line naming the extra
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
    if args.ray is None:
        manifest = render_training(motions, characters, args.out, config, args.workers, args.force,
                                   bone_map=args.bone_map)
    else:
        from dualgait.cluster import ClusterSettings, RayShardRunner, connected

        runner = RayShardRunner(ClusterSettings())
        with connected(args.ray):
            manifest = render_training(motions, characters, args.out, config, force=args.force,
                                       bone_map=args.bone_map, runner=runner)
        if getattr(runner, "nodes_", None):
            print(ray_nodes_line(runner.nodes_, runner.addresses_, "shards"))
    data = load_training(args.out)
    write_training_montage(data.masks[0, 0], Path(args.out) / "montage.png", scale=2)
    c = manifest["counts"]
    print(f"{args.out}: {c['silhouettes']} silhouettes ({c['gaits']} gaits x {c['shapes']} shapes "
          f"x {c['views']} views x {c['poses']} poses); montage.png")
    return 0


def run_sequence(args: argparse.Namespace) -> int:
    from dualgait.render.characters import CHARACTER_SUFFIXES
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.sequence import SceneSpec, SequenceCamera, parse_orbit, render_sequence

    if args.look_at is not None and args.camera_at is None:
        raise DualgaitInputError(None, "--look-at goes with --camera-at")
    if (args.height is not None or args.elevation is not None) and args.static_view is None:
        raise DualgaitInputError(None, "--height and --elevation go with --static-view")
    if args.distractors < 0:
        raise DualgaitInputError(None, "--distractors must be >= 0")
    if not args.distance > 0:
        raise DualgaitInputError(None, "--distance must be > 0")
    common = {"distance": args.distance, "size": tuple(args.size), "focal_px": args.focal,
              "subject_px": args.subject_px}
    if not args.fps > 0:
        raise DualgaitInputError(None, f"--fps must be > 0, not {args.fps}")
    if args.orbit is not None:
        try:
            start, rate = parse_orbit(args.orbit)
        except DualgaitInputError:
            raise DualgaitInputError(None, "--orbit must be START_DEG:DEG_PER_S, "
                                     f"not {args.orbit!r}") from None
        spec = SequenceCamera(view_deg=start, orbit_deg_s=rate, **common)
    elif args.camera_at is not None:
        spec = SequenceCamera(camera_at=tuple(args.camera_at),
                              look_at=None if args.look_at is None else tuple(args.look_at), **common)
    elif args.static_view is not None:
        spec = SequenceCamera(static_view_deg=args.static_view, elevation_deg=args.elevation,
                              height_m=1.2 if args.height is None else args.height, **common)
    else:
        spec = SequenceCamera(view_deg=90.0 if args.view is None else args.view, **common)
    motions = () if args.distractor_motions is None else \
        tuple(_expand(args.distractor_motions, (".bvh",), "--distractor-motions"))
    characters = () if args.distractor_characters is None else tuple(
        p for p in _expand(args.distractor_characters, CHARACTER_SUFFIXES, "--distractor-characters")
        if not (p.endswith(".glb") and Path(p[:-4] + "_rig.npz").exists()))  # one file a character
    scene = SceneSpec(background=args.background, distractors=args.distractors,
                      distractor_motions=motions, distractor_characters=characters,
                      noise=args.noise, blur=args.blur,
                      drift=args.drift, seed=args.seed)
    batch = len(args.motion) * len(args.character) > 1
    if (batch or args.ray is not None) and scene != SceneSpec(seed=args.seed):
        raise DualgaitInputError(None, "--background, --distractors, --noise, --blur and --drift "
                                 "render one sequence at a time, without --ray")
    if args.ray is not None:
        from dualgait.cluster import import_ray

        import_ray()
    if batch:
        return run_sequences(args, spec)
    if args.ray is None:
        try:
            info = render_sequence(args.motion[0], args.character[0], args.out, spec, args.fps,
                                   args.backend, bone_map=args.bone_map, scene=scene)
        except ValueError as err:  # the library names its parameter; one line, not a traceback
            raise DualgaitInputError(None, str(err)) from None
    else:  # one sequence as one Ray task, into --out itself
        from dataclasses import replace

        from dualgait.batch import sequence_jobs
        from dualgait.cluster import ClusterSettings, connected, run_on_cluster

        (job,) = sequence_jobs(args.motion, args.character, args.out, spec, args.fps, args.backend,
                               args.bone_map)
        job = replace(job, out=os.path.abspath(args.out))
        Path(job.out).parent.mkdir(parents=True, exist_ok=True)
        with connected(args.ray):
            ((_, info, _),) = run_on_cluster(_render_one, [job], ClusterSettings(),
                                             Path(job.out).parent, lambda j: j.out)
    extra = ", video.mp4, masks/" if info.get("video") else ""
    who = "1 person" if info.get("people", 1) == 1 else f"{info['people']} people"
    print(f"{args.out}: {info['frames']} frames, {who}, truth.npz{extra}")
    return 0


def _render_one(job) -> dict:
    """One sequence on a Ray worker (errors fail the command, as a local run's would)."""
    from dualgait.render.sequence import render_sequence

    return render_sequence(job.motion, job.character, job.out, job.camera, job.fps, job.backend,
                           progress=False, bone_map=job.bone_map)


def run_sequences(args: argparse.Namespace, spec) -> int:
    """Every motion on every character, one folder each under --out; 1 if any failed."""
    from dualgait.batch import (
        local_sequences,
        render_sequence_or_report,
        report_rows,
        run_jobs,
        sequence_jobs,
    )

    jobs = sequence_jobs(args.motion, args.character, args.out, spec, args.fps, args.backend,
                         args.bone_map)
    if args.ray is None:
        rows = run_jobs(jobs, local_sequences, "render sequences")
    else:
        from dualgait.cluster import ClusterSettings, connected, run_on_cluster

        Path(args.out).mkdir(parents=True, exist_ok=True)
        with connected(args.ray):
            rows = run_jobs(jobs, lambda js: run_on_cluster(render_sequence_or_report, js,
                                                            ClusterSettings(), Path(args.out),
                                                            lambda j: j.out), "render sequences")
    return report_rows(rows, args.out, "sequences, each frames/ and truth.npz")
