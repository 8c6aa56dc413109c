"""The demo: the whole mission on a fresh machine, in one command (``dualgait demo``).

Stages: render the training set (gaits x characters x views), fit the dual
model, render a test sequence of a gait and a character both held out of
training (camera orbiting the walker), track it with alg3 and alg1, score
both, and write ``report.md`` and ``report.html`` with the numbers and the
plots. Finished stages are reused when run again into the same folder
(``--force`` redoes them); every stage shows progress and its time.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from dualgait.report import write_reports

CHARACTER_SUFFIXES = ("_rig.npz", ".glb", ".gltf", ".fbx", ".blend")
SEQUENCE_CAMERA = {"view_deg": 60.0, "orbit_deg_s": 20.0}  # the test camera orbits the walker
SEQUENCE_FPS = 30.0


def _inputs(args: argparse.Namespace) -> tuple[list[Path], list[Path]]:
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters
    from dualgait.render.errors import DualgaitInputError

    if args.motions:
        root = Path(args.motions)
        motions = sorted(root.glob("*.bvh")) if root.is_dir() else []
        if len(motions) < 4:
            raise DualgaitInputError(root, "--motions needs a folder of at least 4 BVH walks")
    else:
        motions = default_motions()
    if args.characters:
        root = Path(args.characters)
        chars = sorted(p for p in root.iterdir() if p.name.endswith(CHARACTER_SUFFIXES)) \
            if root.is_dir() else []
        if len(chars) < 2:
            raise DualgaitInputError(root, "--characters needs a folder of at least 2 rigged characters")
    else:
        chars = default_characters()
    return motions, chars


def _walking(motions: list[Path]) -> list[Path]:
    """The motions that have a complete walking cycle (the others are reported and left out)."""
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.motion.artefacts import drop_artefacts
    from dualgait.render.motion.bvh import read_bvh
    from dualgait.render.motion.cycles import find_cycles

    keep = []
    for m in motions:
        if any(c.ok for c in find_cycles(drop_artefacts(read_bvh(m)))):
            keep.append(m)
        else:
            print(f"demo: {m.name} has no walking cycle; left out")
    if len(keep) < 4:
        raise DualgaitInputError(None, "the demo needs at least 4 motions with a walking cycle")
    return keep


class _Stages:
    """Stage timing, kept in ``stages.json`` so a re-run reports what it reused."""

    def __init__(self, out: Path, force: bool):
        self.path, self.force = out / "stages.json", force
        self.done = {} if force or not self.path.is_file() else json.loads(self.path.read_text())

    def changed(self, name: str, key: str) -> bool:
        """Whether an earlier run did stage ``name`` with other inputs."""
        return name in self.done and self.done[name].get("key") != key

    def run(self, name: str, outputs: list[Path], work, frames: int | None = None, key: str = "") -> bool:
        """Run ``work`` unless an earlier run with the same ``key`` left its outputs; record its time.

        ``frames / seconds`` is recorded as the stage's rate; ``work`` may
        return the seconds of its core part to rate that instead.
        """
        from dualgait.render.io import atomic_write_text

        same = name in self.done and self.done[name].get("key") == key
        if not self.force and same and all(p.exists() for p in outputs):
            print(f"demo: {name}: reused ({self.done[name]['seconds']:.1f} s when made)")
            self.done[name]["reused"] = True
            return False
        print(f"demo: {name} ...", flush=True)
        t0 = time.perf_counter()
        core = work()
        secs = time.perf_counter() - t0
        self.done[name] = {"seconds": round(secs, 2), "reused": False, "key": key}
        if frames:
            core = core if isinstance(core, float) else secs
            self.done[name]["per_second"] = round(frames / core, 1)
        atomic_write_text(self.path, json.dumps(self.done, indent=1) + "\n")
        return True


def run(args: argparse.Namespace) -> int:
    from dualgait.model.dual import load_model
    from dualgait.model.fit import fit_dual_model
    from dualgait.model.lowerbound import lower_bound
    from dualgait.model.plots import write_manifold_plots
    from dualgait.render.dataset import RenderConfig, load_training, render_training
    from dualgait.render.io import atomic_write_bytes
    from dualgait.render.montage import write_training_montage
    from dualgait.render.sequence import SequenceCamera, render_sequence
    from dualgait.track.evaluate import load_truth, write_evaluation
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import from_folder
    from dualgait.track.tracker import GaitTracker

    out = Path(args.out)
    motions, chars = _inputs(args)
    motions = _walking(motions)
    n_gaits, n_chars = (6, 2) if args.quick else (min(20, len(motions) - 1), min(5, len(chars) - 1))
    test_motion, test_char = motions[-1], chars[-1]
    train_motions, train_chars = motions[:-1][:n_gaits], chars[:-1][:n_chars]
    views = tuple(float(v) for v in range(0, 360, 45 if args.quick else 30))
    config = RenderConfig(views=views, n_poses=30)
    out.mkdir(parents=True, exist_ok=True)
    stages = _Stages(out, args.force)
    n_sil = len(train_motions) * len(train_chars) * len(views) * config.n_poses
    print(f"demo: training {len(train_motions)} gaits x {len(train_chars)} characters x {len(views)} views; "
          f"held out: gait {test_motion.stem}, character {test_char.name}")
    train_key = json.dumps([[str(p) for p in train_motions], [str(p) for p in train_chars], views])
    seq_key = train_key + json.dumps([str(test_motion), str(test_char), SEQUENCE_CAMERA, SEQUENCE_FPS])
    rebuild = args.force or stages.changed("render training", train_key)  # else resume
    stages.run("render training", [out / "training" / "manifest.json"], lambda: render_training(
        train_motions, train_chars, out / "training", config, workers=2, force=rebuild), n_sil, train_key)
    plots = out / "plots"
    model_path = out / "model.npz"

    def fit() -> None:
        data = load_training(out / "training")
        model = fit_dual_model(data)
        model.save(model_path)
        write_manifold_plots(model, plots)
        write_training_montage(data.masks[0, 0], plots / "training_montage.png", scale=2)

    stages.run("fit", [model_path, plots / "training_montage.png"], fit, n_sil, train_key)
    model = load_model(model_path)
    seq = out / "sequence"
    stages.run("render sequence", [seq / "truth.npz"], lambda: render_sequence(
        test_motion, test_char, seq, SequenceCamera(**SEQUENCE_CAMERA), fps=SEQUENCE_FPS), key=seq_key)
    obs = from_folder(seq / "frames", SEQUENCE_FPS)
    camera = load_camera(seq / "truth.npz", len(obs.masks))
    truth = load_truth(seq / "truth.npz")
    reports = {}
    for alg in ("alg3", "alg1"):
        folder = out / ("result" if alg == "alg3" else f"result_{alg}")

        def track(alg=alg, folder=folder) -> float:
            tracker = GaitTracker(model, algorithm=alg, random_state=args.seed, progress=True)
            t0 = time.perf_counter()
            result = tracker.track(obs, camera=camera)
            secs = time.perf_counter() - t0
            result.meta.update({"model": str(model_path.resolve()), "seed": args.seed})
            result.save(folder)
            write_evaluation(result, truth, model, folder, seq / "truth.npz")
            return secs

        stages.run(f"track {alg}", [folder / "evaluation.json"], track, len(obs.masks),
                   seq_key + str(args.seed))
        reports[alg] = json.loads((folder / "evaluation.json").read_text())
    atomic_write_bytes(out / "estimated.bvh", (out / "result" / "estimated.bvh").read_bytes())
    bound = lower_bound(model, test_motion)
    write_reports(out, stages.done, reports, bound, {
        "training": f"{len(train_motions)} gaits x {len(train_chars)} characters x {len(views)} views x "
                    f"{config.n_poses} poses = {n_sil} silhouettes",
        "test_motion": test_motion.name, "test_character": test_char.name, "frames": len(obs.masks),
        "fps": SEQUENCE_FPS, **SEQUENCE_CAMERA,
        "quick": args.quick})
    r = reports["alg3"]
    print(f"demo: ERR-I alg3 {r['err1_mm']:.1f} mm, alg1 {reports['alg1']['err1_mm']:.1f} mm, LEB "
          f"{r['leb_mm']:.1f} mm, mean-gait oracle {r['oracle_mean_gait_mm']:.1f} mm, view error "
          f"{r['view_error_deg']:.1f} deg; report in {out / 'report.html'}")
    return 0
