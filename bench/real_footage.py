"""Benchmark: real silhouettes (CASIA-B) and realistic composites with truth (issue 12's numbers).

    python bench/real_footage.py [--quick] [--data DIR] [--cache DIR] [--subjects 001,011,012,013,014,015]
                                 [--algorithm alg3] [--particles 200] [--restarts 1] [--seed 0]
                                 [--out bench/results/real_footage.md] [--sheets DIR]

CASIA-B (``DATA/real/casiab``, OpenGait ``.pkl``): every sequence of the
subjects asked for (001: nm/bg/cl x 11 views = 110; 011-015: nm-01 x 11 views)
is tracked uncalibrated (the silhouettes are pre-cropped) with one model
trained on the shared CMU level walks and the shipped characters, rendered by
a horizontal camera (CASIA-B's geometry). Per view: the error of the
sequence's view estimate (circular mean over its usable frames) raw and
modulo the front/back mirror (theta vs 180 - theta), its mean and the share
within 15 deg, and the tracked view over the first and the last fifth of the
used frames (a camera's label is the walker's view at one point of their
path; nearer or farther along it they are seen from another angle); per
sequence: the cadence (steps/min) from the tracked phase speed beside one
from the silhouette's own leg-width periodicity.

CASIA-B's view convention is worked out from the data, not assumed: side-on
(``090``) silhouettes are matched against renders of a walker seen from its
left (dualgait's 90 deg) and their mirror image (seen from its right, 270 deg);
the better match decides the side, and CASIA-B's 0 (camera in front), 90
(side-on) and 180 (behind) map onto dualgait's angle accordingly.

Composites (CMU walks over the real videos and empty backgrounds made from
them, static cameras at 0/20/40 deg elevation, 0 and 3 distractors, one model
per left-out CMU subject trained at the case's elevation, characters not in
the model) are rendered by
``dualgait render sequence --background`` and tracked from their video and
from the subject's clean silhouettes.

Models and renders are cached under ``--cache`` (re-runs skip them). Contact
sheets (PNG) go to ``--sheets`` (default: the cache): CASIA-B's silhouettes
are for research use only and never committed. ``--quick`` is the test
suite's short version (a small model, a few sequences and frames).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.model.dual import DualGaitModel, load_model  # noqa: E402
from dualgait.model.fit import fit_dual_model  # noqa: E402
from dualgait.render.characters import default_characters  # noqa: E402
from dualgait.render.dataset import RenderConfig, load_training, render_training  # noqa: E402
from dualgait.render.silhouette import opengait_silhouette  # noqa: E402
from dualgait.track.appearance import AppearanceModel  # noqa: E402
from dualgait.track.circular import angle_diff, circular_mean  # noqa: E402
from dualgait.track.dynamics import VIEW_SCAN  # noqa: E402
from dualgait.track.observe import Observation, load_observation  # noqa: E402
from dualgait.track.opengait import OpenGaitSequence, opengait_sequences  # noqa: E402
from dualgait.track.settings import TrackerSettings  # noqa: E402
from dualgait.track.tracker import GaitTracker  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
# Level-ground walking trials of the shared CMU set (its SOURCES.md categories; as tests/conftest.py)
LEVEL_WALKS = ["02_01", "02_02", "05_01", "06_01"] + [f"07_{i:02d}" for i in range(1, 13)] + \
    [f"08_{i:02d}" for i in range(1, 12)]
CASIAB_VIEWS = tuple(range(0, 181, 18))
WITHIN_DEG = 15.0
STEP_PERIOD_S = (0.3, 0.9)  # one step of adult walking: 67-200 steps/min
DRIFT_SHARE = 0.2  # the first and last fifth of a sequence's used frames


@dataclass(frozen=True)
class BenchSettings:
    """Sizes of the models and the tracking, full or ``--quick``."""

    walks: tuple[str, ...] = tuple(LEVEL_WALKS[::2])  # 14 of the 27 level walks, every subject
    n_characters: int = 6
    views: int = 12
    n_poses: int = 24
    algorithm: str = "alg3"
    particles: int = 200
    restarts: int = 1
    max_frames: int | None = None
    seed: int = 0


QUICK = BenchSettings(walks=("02_01", "05_01", "07_01", "07_05", "08_01", "08_04"), n_characters=2,
                      views=12, n_poses=16, algorithm="alg1", particles=60, max_frames=40)


# -- models ---------------------------------------------------------------------------------------
def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:12]


def usable_walks(paths: list[Path], n_poses: int) -> list[Path]:
    """The walks with a complete gait cycle (some level-walk trials stop before one closes)."""
    from dualgait.render.dataset import first_cycle
    from dualgait.render.errors import DualgaitInputError

    ok = []
    for p in paths:
        try:
            first_cycle(p, n_poses)
        except DualgaitInputError:
            continue
        ok.append(p)
    return ok


def cached_model(motions: list[Path], characters: list[Path], config: RenderConfig, cache: Path,
                 name: str) -> tuple[DualGaitModel, Path]:
    """Render and fit once, then reuse ``cache/models/<name>-<key>.npz`` (keyed by inputs and config)."""
    key = _key([(m.name, m.stat().st_size) for m in motions], [c.name for c in characters], asdict(config))
    path = cache / "models" / f"{name}-{key}.npz"
    if not path.is_file():
        train = cache / "training" / f"{name}-{key}"
        render_training(motions, characters, train, config, workers=2, progress=False)
        model = fit_dual_model(load_training(train), progress=False)
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
    return load_model(path), path


# -- CASIA-B's view convention, from the data ---------------------------------------------------------
def _iou_best(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each silhouette of ``a`` (N, H, W) the best IoU against any of ``b`` (M, H, W)."""
    fa, fb = a.reshape(len(a), -1).astype(np.float32), b.reshape(len(b), -1).astype(np.float32)
    inter = fa @ fb.T
    union = fa.sum(1)[:, None] + fb.sum(1)[None, :] - inter
    return (inter / np.maximum(union, 1)).max(axis=1)


def side_convention(casia: list[np.ndarray], motion: Path, character: Path, cache: Path) -> dict:
    """Which side CASIA-B's 090 camera sees, from the silhouettes' own asymmetry (lean, feet).

    A walk is rendered by a fixed camera at dualgait's 90 deg (the walker's
    left side); each CASIA-B side-on frame is matched to its best render and to
    its best mirrored render (the right side, 270 deg). Also measured: which
    way the walker crosses that camera's image (the projected hip's motion).
    """
    from dualgait.render.sequence import SequenceCamera, render_sequence
    from dualgait.track.observe import from_folder

    seq = cache / "convention" / f"{motion.stem}-{character.stem}"
    if not (seq / "truth.npz").is_file():
        render_sequence(motion, character, seq, SequenceCamera(view_deg=90.0, distance=8.0), fps=25,
                        progress=False)
    rendered = np.stack([opengait_silhouette(m) >= 128 for m in from_folder(seq / "frames").masks])
    left = float(np.mean([_iou_best(c, rendered).mean() for c in casia]))
    right = float(np.mean([_iou_best(c, rendered[:, :, ::-1]).mean() for c in casia]))
    with np.load(seq / "truth.npz") as t:
        dx = float(np.polyfit(np.arange(len(t["hip2d"])), t["hip2d"][:, 0], 1)[0])
    return {"iou_left": left, "iou_right": right, "left": left >= right,
            "dualgait_90_moves": "right to left" if dx < 0 else "left to right"}


def casia_to_dualgait(view: float, left: bool) -> float:
    """CASIA-B's view (0 front, 90 side, 180 behind) as dualgait's (0 front, 90 the left side)."""
    return float(view % 360.0) if left else float((360.0 - view) % 360.0)


def view_errors(est_deg, true_deg) -> tuple[float, float]:
    """Mean raw error and mean error modulo the front/back mirror (theta vs 180 - theta), degrees."""
    raw = np.abs(angle_diff(np.asarray(est_deg, float), np.asarray(true_deg, float), 360.0))
    mirror = np.abs(angle_diff(np.asarray(est_deg, float), 180.0 - np.asarray(true_deg, float), 360.0))
    return float(np.mean(raw)), float(np.mean(np.minimum(raw, mirror)))


def view_drift(view_deg: np.ndarray, true_deg: float, share: float = DRIFT_SHARE) -> tuple[float, float]:
    """The tracked view's signed offset from ``true_deg`` (degrees) over the first and the last
    ``share`` of the frames, each frame's view taken as itself or its front/back mirror
    (180 - theta), whichever is nearer the truth: how the view moves over the sequence, where
    the raw offsets would jump between the mirror views."""
    view = np.asarray(view_deg, float)
    if len(view) == 0:
        return float("nan"), float("nan")
    raw = angle_diff(view, true_deg, 360.0)
    mirrored = angle_diff(180.0 - view, true_deg, 360.0)
    offset = np.where(np.abs(raw) <= np.abs(mirrored), raw, mirrored)
    n = max(1, int(round(share * len(view))))
    return float(np.mean(offset[:n])), float(np.mean(offset[-n:]))


# -- cadence --------------------------------------------------------------------------------------
def cadence_from_phase(phase: np.ndarray, valid: np.ndarray, fps: float) -> float:
    """Steps/min from the tracked phase speed: one cycle (2 pi) is two steps."""
    unwrapped = np.unwrap(phase)
    idx = np.flatnonzero(valid)
    if len(idx) < 3:
        return float("nan")
    slope = np.polyfit(idx, unwrapped[idx], 1)[0]  # radians per frame
    return float(abs(slope) * fps / (2 * np.pi) * 2 * 60)


def cadence_from_legs(masks: np.ndarray, fps: float) -> float:
    """Steps/min from the silhouette alone: the period of its leg-region width (autocorrelation peak).

    The width of the lowest quarter of each silhouette opens and closes once
    per step; the first autocorrelation peak inside :data:`STEP_PERIOD_S`
    is the step period. NaN where no peak stands out (a front view's legs
    hardly widen).
    """
    h = masks.shape[1]
    legs = masks[:, -h // 4:].any(axis=1)
    cols = np.arange(legs.shape[1])
    width = np.where(legs.any(axis=1), np.where(legs, cols, -1).max(1) - np.where(legs, cols, 1e9).min(1),
                     np.nan)
    width = width[np.isfinite(width)]
    lo, hi = int(np.floor(STEP_PERIOD_S[0] * fps)), int(np.ceil(STEP_PERIOD_S[1] * fps))
    if len(width) < 2 * hi:
        return float("nan")
    x = (width - width.mean()) / (width.std() + 1e-9)
    ac = np.array([np.mean(x[:-k] * x[k:]) for k in range(1, hi + 1)])
    window = ac[lo - 1:]
    k = int(np.argmax(window))
    if window[k] < 0.2 or k in (0, len(window) - 1):  # no clear peak inside the range
        return float("nan")
    return float(60.0 * fps / (k + lo))


# -- contact sheets -------------------------------------------------------------------------------
def _tile(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A silhouette (bool) or grey image (uint8) scaled to ``size`` (height, width), aspect kept."""
    import cv2

    img = image.astype(np.uint8) * 255 if image.dtype == bool else image.astype(np.uint8)
    scale = min(size[0] / img.shape[0], size[1] / img.shape[1])
    w, h = max(1, int(img.shape[1] * scale)), max(1, int(img.shape[0] * scale))
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    out = np.zeros(size, np.uint8)
    y, x = (size[0] - h) // 2, (size[1] - w) // 2
    out[y:y + h, x:x + w] = img
    return out


def contact_sheet(rows: list[tuple[str, list[list[np.ndarray]]]], path: Path, n_cols: int = 6,
                  tile: tuple[int, int] = (80, 56), titles: tuple[str, ...] = ()) -> Path:
    """A PNG: per row a label and groups of images (e.g. input | the fit | the truth) side by side,
    ``n_cols`` evenly spread frames of each."""
    import cv2
    from dualgait.render.io import atomic_imwrite

    label_w, gap = 120, 8
    lines = []
    for label, groups in rows:
        parts = [np.full((tile[0], label_w), 40, np.uint8)]
        cv2.putText(parts[0], label, (4, tile[0] // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1)
        for group in groups:
            pick = np.linspace(0, len(group) - 1, n_cols).round().astype(int) if len(group) else []
            parts += [_tile(group[i], tile) for i in pick] + [np.full((tile[0], gap), 128, np.uint8)]
        lines.append(np.hstack(parts))
    if titles:  # a header over each group
        head = np.full((18, lines[0].shape[1]), 40, np.uint8)
        for g, title in enumerate(titles):
            x = label_w + g * (n_cols * tile[1] + gap) + 4
            cv2.putText(head, title, (x, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 255, 1)
        lines.insert(0, head)
    width = max(line.shape[1] for line in lines)
    sheet = np.vstack([np.pad(line, ((0, 2), (0, width - line.shape[1])), constant_values=128)
                       for line in lines])
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_imwrite(path, sheet)
    return path


def model_silhouettes(app: AppearanceModel, result, frames: np.ndarray,
                      view_deg: np.ndarray | None = None) -> list[np.ndarray]:
    """The model's silhouette at ``frames``' estimates (or at ``view_deg`` instead of their view)."""
    shape = app.model.appearance_shape
    out = []
    for i in frames:
        view = result.view_deg[i] if view_deg is None else view_deg[i]
        d = app.synthesize(result.phase[i], view, result.shape_weights[i], result.gait_angle[i])
        out.append(d.reshape(shape) > 0)
    return out


# -- CASIA-B ----------------------------------------------------------------------------------------
def track_observation(model: DualGaitModel, obs: Observation, settings: BenchSettings):
    tracker = GaitTracker(model, algorithm=settings.algorithm, n_particles=settings.particles,
                          n_init=settings.restarts, random_state=settings.seed)
    return tracker.track(obs)


def _truncated(obs: Observation, n: int | None) -> Observation:
    if n is None or len(obs.masks) <= n:
        return obs
    return replace(obs, masks=obs.masks[:n], flags={k: v for k, v in obs.flags.items() if k < n})


_MODELS: dict[str, tuple[DualGaitModel, AppearanceModel]] = {}  # per worker process


def _casiab_one(task: tuple[OpenGaitSequence, str, bool, BenchSettings]) -> tuple[dict, tuple]:
    """Track one CASIA-B sequence: its row, and its contact-sheet line (six frames of each group)."""
    s, model_path, left, settings = task
    if model_path not in _MODELS:
        model = load_model(model_path)
        _MODELS[model_path] = model, AppearanceModel(model, TrackerSettings().sigma)
    model, app = _MODELS[model_path]
    obs = _truncated(load_observation(s.path), settings.max_frames)
    t0 = time.perf_counter()
    result = track_observation(model, obs, settings)
    secs = time.perf_counter() - t0
    truth = casia_to_dualgait(s.view_deg, left)
    est = circular_mean(result.view_deg[result.valid], period=360.0)
    raw, mirror = view_errors(est, truth)
    early, late = view_drift(result.view_deg[result.valid], truth)
    row = {"subject": s.subject, "type": s.kind, "view": s.view, "truth_deg": truth,
           "est_deg": est % 360.0, "raw_deg": raw, "mirror_deg": mirror,
           "early_deg": early, "late_deg": late,
           "frames": len(obs.masks), "used": int(result.valid.sum()),
           "cadence_phase": cadence_from_phase(result.phase, result.valid, obs.fps),
           "cadence_legs": cadence_from_legs(obs.masks, obs.fps), "seconds": secs,
           "command": f"dualgait track {Path(model_path).name} {s.subject}/{s.kind}/{s.view} "
           f"--algorithm {settings.algorithm} --particles {settings.particles} "
           + (f"--restarts {settings.restarts} " if settings.restarts > 1 else "")
           + f"--seed {settings.seed}" + (f" (first {settings.max_frames} frames)"
                                        if settings.max_frames else "")}
    used = np.flatnonzero(result.valid)
    pick = used[np.linspace(0, len(used) - 1, 6).round().astype(int)] if len(used) else used
    line = (f"{s.view} est {est % 360:.0f}",
            [list(obs.masks[pick]), model_silhouettes(app, result, pick),
             model_silhouettes(app, result, pick, np.full(result.n_frames, truth))])
    return row, line


def run_casiab(seqs: list[OpenGaitSequence], model_path: Path, left: bool, settings: BenchSettings,
               sheets: Path, workers: int = 1) -> list[dict]:
    """Track each sequence (in ``workers`` processes); one row per sequence, in order, and a
    contact sheet per subject and type."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    tasks = [(s, str(model_path), left, settings) for s in seqs]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            done = list(tqdm(pool.map(_casiab_one, tasks), total=len(tasks), desc="CASIA-B", unit="seq"))
    else:
        done = [_casiab_one(t) for t in tqdm(tasks, desc="CASIA-B", unit="seq")]
    sheet_rows: dict[tuple[str, str], list] = {}
    for s, (_, line) in zip(seqs, done):
        sheet_rows.setdefault((s.subject, s.kind), []).append(line)
    for (subject, kind), lines in sheet_rows.items():
        contact_sheet(lines, sheets / f"casiab_{subject}_{kind}.png",
                      titles=("input silhouettes", "model at the estimate", "model at the true view"))
    return [row for row, _ in done]


def summarize_views(rows: list[dict]) -> list[dict]:
    """Per CASIA-B view: sequences, mean raw and mirror error, share within 15 deg of each, and
    the median offsets of the first and last fifth's view from the truth (:func:`view_drift`)."""
    out = []
    for view in sorted({r["view"] for r in rows}) + ["all"]:
        sel = [r for r in rows if view in ("all", r["view"])]
        raw, mir = np.array([r["raw_deg"] for r in sel]), np.array([r["mirror_deg"] for r in sel])
        early, late = (np.array([r[k] for r in sel]) for k in ("early_deg", "late_deg"))
        out.append({"view": view, "n": len(sel), "raw_mean": raw.mean(), "mirror_mean": mir.mean(),
                    "raw_within": (raw <= WITHIN_DEG).mean(), "mirror_within": (mir <= WITHIN_DEG).mean(),
                    "early": np.nanmedian(early), "late": np.nanmedian(late),
                    "moved": np.nanmedian(np.abs(late - early))})
    return out


def casiab_subjects(root: Path, subjects: list[str]) -> list[OpenGaitSequence]:
    seqs = [s for s in opengait_sequences(root) if s.subject in subjects]
    if not seqs:
        raise SystemExit(f"no CASIA-B sequences of {subjects} under {root}")
    return seqs


# -- composites (against render sequence --background, issue 12's other half) ----------------------
COMPOSITE_WALKS = ("07_03", "08_02")  # one walk per left-out subject (07, 08)
COMPOSITE_RENDERS = 2  # in the cached folders' names: bumped when render sequence's scenes change
ELEVATIONS = (0.0, 20.0, 40.0)
DISTRACTORS = (0, 3)
SUBJECT_PX = (80, 250)


def composites_supported() -> bool:
    """Whether ``dualgait render sequence`` takes ``--background`` (and the static cameras with it)."""
    from dualgait.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
        main(["render", "sequence", "--help"])
    text = buf.getvalue()
    return all(flag in text for flag in ("--background", "--distractors", "--static-view", "--elevation"))


def empty_background(video: Path, out: Path, n: int = 60) -> Path:
    """The temporal median of ``n`` evenly spread frames: the scene without its walkers."""
    import cv2
    from dualgait.render.io import atomic_imwrite

    if out.is_file():
        return out
    cap = cv2.VideoCapture(str(video))
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    frames = []
    for i in np.linspace(0, max(count - 1, 0), n).round().astype(int):
        cap.set(cv2.CAP_PROP_POS_FRAMES, int(i))
        ok, frame = cap.read()
        if ok:
            frames.append(frame)
    cap.release()
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_imwrite(out, np.median(np.stack(frames), axis=0).astype(np.uint8))
    return out


def composite_cases(data: Path, cache: Path, settings: BenchSettings, quick: bool) -> list[dict]:
    """The case matrix: background (the videos and their empty scenes) x elevation x distractors,
    the walks taking turns.

    The camera is placed per case from its seed: a view 30-150 deg off the
    walking direction, a distance that makes the subject 80-250 px tall at
    the background's size, focal length the background's width.
    """
    import cv2

    videos = [data / "real" / "video" / f for f in ("vtest.avi", "demo1.mp4", "demo4.mp4")]
    backgrounds = []
    for v in videos:
        backgrounds += [v, empty_background(v, cache / "backgrounds" / f"{v.stem}_empty.png")]
    walks = COMPOSITE_WALKS[:1] if quick else COMPOSITE_WALKS
    elevations, distractors = (ELEVATIONS[1:2], DISTRACTORS[1:]) if quick else (ELEVATIONS, DISTRACTORS)
    backgrounds = backgrounds[:2] if quick else backgrounds
    cases = []
    for bg in backgrounds:
        cap = cv2.VideoCapture(str(bg))
        ok, frame = cap.read()
        cap.release()
        h, w = frame.shape[:2]
        for elev in elevations:
            for n in distractors:
                seed = settings.seed + len(cases)
                rng = np.random.default_rng(seed)
                px = rng.uniform(*SUBJECT_PX)
                focal = float(w)
                walk = walks[(len(cases) // len(distractors)) % len(walks)]  # not tied to the distractors
                cases.append({"walk": walk, "background": bg, "elevation": elev,
                              "distractors": n, "seed": seed, "view": float(rng.uniform(30, 150)),
                              "size": (w, h), "focal": focal, "distance": round(focal * 1.7 / px, 2)})
    return cases


def composite_command(case: dict, character: Path, out: Path, data: Path) -> list[str]:
    """The ``dualgait render sequence`` arguments of a case (the agreed interface)."""
    w, h = case["size"]
    return ["render", "sequence", "--motion", str(data / "cmu_walk" / f"{case['walk']}.bvh"),
            "--character", str(character), "--out", str(out),
            "--static-view", f"{case['view']:.1f}", "--distance", f"{case['distance']}",
            "--elevation", f"{case['elevation']:g}", "--focal", f"{case['focal']:g}",
            "--size", str(w), str(h), "--background", str(case["background"]),
            "--distractors", str(case["distractors"]), "--seed", str(case["seed"])]


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def _video_frames(path: Path) -> list[np.ndarray]:
    import cv2

    cap, frames = cv2.VideoCapture(str(path)), []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
    cap.release()
    return frames


def subject_roi(people_box: np.ndarray, visible: np.ndarray, cut: np.ndarray) -> tuple[int, tuple]:
    """The frame and region (x, y, w, h) a user would point at: the subject's box in its first
    frame seen whole (or its most visible frame), as ``track --roi --roi-frame`` take them."""
    seen = np.isfinite(people_box[0]).all(axis=1)
    whole = np.flatnonzero(seen & (visible >= 0.95) & ~cut)
    f = int(whole[0]) if len(whole) else int(np.argmax(np.where(seen, visible, -1)))
    x0, y0, x1, y1 = people_box[0, f]
    return f, (float(x0), float(y0), float(x1 - x0), float(y1 - y0))


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one (x, y, w, h) box with (P, 4) x0 y0 x1 y1 boxes (NaN rows: 0)."""
    ix = np.minimum(box[0] + box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0])
    iy = np.minimum(box[1] + box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1])
    inter = np.clip(np.nan_to_num(ix), 0, None) * np.clip(np.nan_to_num(iy), 0, None)
    union = box[2] * box[3] + np.nan_to_num((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])) - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0)


def identity_labels(person, people_box: np.ndarray, min_iou: float = 0.3) -> np.ndarray:
    """Per usable frame of a followed person, which true person its box is (0 the subject, k a
    distractor, -1 nobody in the truth: a real pedestrian of the background or a stray region)."""
    labels = []
    for i in np.flatnonzero(person.usable):
        iou = box_iou(person.boxes[i], people_box[:, person.frames[i]])
        labels.append(int(np.argmax(iou)) if iou.max() >= min_iou else -1)
    return np.array(labels, int)


def identity_switches(labels: np.ndarray) -> int:
    """How often the followed identity changes hands between consecutive usable frames."""
    return int((np.diff(labels) != 0).sum()) if len(labels) > 1 else 0


def run_composite(case: dict, models: dict[float, DualGaitModel], character: Path, cache: Path,
                  data: Path, settings: BenchSettings, sheets: Path) -> dict:
    """Render a case; track the subject in its video as a user would and its clean masks; score.

    The video goes through ``dualgait people``'s path (:func:`track.people.find_people`) and the
    subject is chosen as ``track --roi --roi-frame`` does, by its box in the first frame it is
    seen whole, and tracked as ``track --elevation`` (the case's) tracks it, with the model of
    ``models`` (by the elevation each was trained at) trained at it; where the people in the scene
    measure the camera's elevation (:mod:`track.horizon`), also as ``track`` without
    ``--elevation`` tracks it, with the model trained nearest the measured elevation (a user who
    trains for it). The clean masks (``frames/``, straight from the renderer) are tracked as a
    folder, at the case's elevation with its model. All are
    uncalibrated; the clean masks also calibrated (the render's camera), for reference. ERR-I is
    the subject's (the truth's ``joints``, on the frames the person covers); a frame's silhouette
    is wrong where its IoU with the subject's visible true mask (``masks/``) is below 0.7, counted
    over the frames the subject is visible in; identity switches are changes of the true person
    under the followed box.
    """
    import cv2
    from dualgait.cli import main
    from dualgait.render.errors import DualgaitInputError
    from dualgait.track.evaluate import aligned_truth, evaluate, load_truth
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import from_folder
    from dualgait.track.people import find_people

    name = f"{case['walk']}_{Path(case['background']).stem}_e{case['elevation']:g}_d{case['distractors']}"
    seq = cache / "composites" / f"{name}-s{case['seed']}-v{COMPOSITE_RENDERS}"
    argv = composite_command(case, character, seq, data)
    if not (seq / "truth.npz").is_file():
        with contextlib.redirect_stdout(io.StringIO()):
            if main(argv) != 0:
                raise RuntimeError(f"dualgait {' '.join(argv)} failed")
    truth = load_truth(seq / "truth.npz")
    with np.load(seq / "truth.npz") as t:
        visible, cut, people_box = (np.asarray(t[k], float) for k in ("visible", "cut", "people_box"))
    cut = cut.astype(bool)
    size = tuple(case["size"])
    clean = from_folder(seq / "frames", float(truth.fps))
    camera = load_camera(seq / "truth.npz", len(clean.masks))
    extracted = np.zeros((len(visible), size[1], size[0]), bool)
    scores, person, switches, subject_share = {}, None, np.nan, np.nan
    roi_frame, roi = subject_roi(people_box, visible, cut)
    measured = None
    for label in ("video", "video_measured", "clean", "clean_cal"):
        elevation = trained = float(case["elevation"])
        try:
            if label == "video":
                people = find_people(seq / "video.mp4", progress=False)
                measured = people.camera_elevation
                person = people.person_in(roi, roi_frame)
                for i, f in enumerate(person.frames):
                    extracted[f] = person.frame_mask(i, size)
                labels = identity_labels(person, people_box)
                switches, subject_share = identity_switches(labels), float(np.mean(labels == 0))
            elif label == "video_measured":
                if measured is None or person is None:
                    continue
                elevation = round(measured.elevation_deg, 1)
                trained = min(models, key=lambda e: abs(e - elevation))
            tracker = GaitTracker(models[trained], algorithm=settings.algorithm,
                                  n_particles=settings.particles, n_init=settings.restarts,
                                  elevation_deg=elevation, random_state=settings.seed)
            if label.startswith("video"):
                result = tracker.track(people.observation(person.id))
            else:
                result = tracker.track(clean, camera=camera if label == "clean_cal" else None)
        except DualgaitInputError as err:  # a case the tracker refuses is a result, not a crash
            scores[label] = {"err1": np.nan, "used": 0, "raw": np.nan, "mirror": np.nan, "failed": err.why}
            continue
        ev = evaluate(result, truth)
        ok = result.valid
        true_view = aligned_truth(result, truth).view_deg
        raw, mirror = view_errors(result.view_deg[ok], true_view[ok])
        scores[label] = {"err1": ev["err1_mm"], "used": int(ok.sum()), "raw": raw, "mirror": mirror,
                         "prior": prior_error(result, true_view)}
    true_masks = np.stack([cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) > 127
                           for f in sorted((seq / "masks").glob("*.png"))])
    n = min(len(true_masks), len(visible))
    ious = np.array([_iou(a, b) for a, b in zip(extracted[:n], true_masks[:n])])
    seen = visible[:n] > 0
    unoccluded = (visible >= 0.95) & ~cut
    used_unoccluded = 0
    if person is not None and "failed" not in scores["video"]:
        ok_frames = person.frames[person.usable]
        used_unoccluded = int(unoccluded[ok_frames[ok_frames < len(unoccluded)]].sum())
    contact_sheet([("frames", [_video_frames(seq / "video.mp4")]), ("extracted", [list(extracted)]),
                   ("true mask", [list(true_masks)])], sheets / f"composite_{name}.png", tile=(96, 128),
                  titles=(f"{name}, seed {case['seed']}",))
    return {"case": name, "seed": case["seed"], "command": "dualgait " + " ".join(argv),
            "roi": [round(v) for v in roi], "roi_frame": roi_frame,
            "err1_video": scores["video"]["err1"], "err1_clean": scores["clean"]["err1"],
            "err1_video_measured": scores.get("video_measured", {}).get("err1", np.nan),
            "raw_video_measured": scores.get("video_measured", {}).get("raw", np.nan),
            "err1_clean_cal": scores["clean_cal"]["err1"],
            "used": scores["video"]["used"], "used_clean": scores["clean"]["used"],
            "frames": len(clean.masks), "unoccluded": int(unoccluded.sum()),
            "used_unoccluded": used_unoccluded, "switches": switches, "subject_share": subject_share,
            "bad_iou": int(((ious < 0.7) & seen).sum()), "visible": int(seen.sum()),
            "raw_deg": scores["video"]["raw"], "mirror_deg": scores["video"]["mirror"],
            "raw_clean": scores["clean"]["raw"],
            "prior_deg": scores["video"].get("prior", (np.nan, 0))[0],
            "prior_frames": scores["video"].get("prior", (np.nan, 0))[1],
            "elevation": float(case["elevation"]),
            "elevation_est": np.nan if measured is None else measured.elevation_deg,
            "elevation_spread": np.nan if measured is None else measured.spread_deg,
            "failed": "; ".join(f"{k}: {v['failed']}" for k, v in scores.items() if "failed" in v)}


def prior_error(result, true_view: np.ndarray) -> tuple[float, int]:
    """The median error (deg) of the view prior the tracker was given against the true view, over
    the frames used that had one, and their count (NaN, 0: none): a bad prior explains a bad view.
    A view scan's prior is around its path and the path's mirror alike (the mirror hypotheses
    decide), so its error is the nearer one's."""
    if result.view_prior is None:
        return np.nan, 0
    centre = result.view_prior["view_prior_deg"]
    has = np.isfinite(centre) & result.valid
    if not has.any():
        return np.nan, 0
    err = np.abs(angle_diff(centre[has], true_view[has], 360.0))
    if (result.meta.get("view_prior") or {}).get("kind") == VIEW_SCAN:
        err = np.minimum(err, np.abs(angle_diff(180.0 - centre[has], true_view[has], 360.0)))
    return float(np.median(err)), int(has.sum())


def _composite_one(task: tuple) -> dict:
    case, model_paths, character, cache, data, settings, sheets = task
    for path in model_paths.values():
        if path not in _MODELS:
            model = load_model(path)
            _MODELS[path] = model, AppearanceModel(model, TrackerSettings().sigma)
    models = {e: _MODELS[path][0] for e, path in model_paths.items()}
    return run_composite(case, models, character, cache, data, settings, sheets)


def run_composites(data: Path, cache: Path, settings: BenchSettings, sheets: Path, quick: bool,
                   workers: int = 1) -> list[dict]:
    """Every composite case (in ``workers`` processes), with one cached model per left-out CMU
    subject and camera elevation (trained at the case's, as the README says to train for a
    surveillance camera): 4 shipped characters in training, the other 2 walk in the composites."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    chars = default_characters()
    train_chars, test_chars = chars[:4], chars[4:]
    views = tuple(float(v) for v in np.arange(settings.views) * 360.0 / settings.views)
    cases = composite_cases(data, cache, settings, quick)
    model_paths = {}
    for subject, elevation in sorted({(c["walk"].split("_")[0], c["elevation"]) for c in cases}):
        walks = usable_walks([data / "cmu_walk" / f"{w}.bvh" for w in settings.walks
                              if not w.startswith(subject + "_")], settings.n_poses)
        config = RenderConfig(views=views, n_poses=settings.n_poses, elevation=float(elevation))
        name = f"cmu-without-{subject}" + (f"-e{elevation:g}" if elevation else "")
        model_paths[subject, elevation] = str(cached_model(walks, train_chars, config, cache, name)[1])
    def subject_models(case: dict) -> dict[float, str]:  # the case's subject's, by elevation
        return {float(e): path for (subject, e), path in model_paths.items()
                if subject == case["walk"].split("_")[0]}

    tasks = [(c, subject_models(c), test_chars[k % len(test_chars)], cache, data, settings, sheets)
             for k, c in enumerate(cases)]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            return list(tqdm(pool.map(_composite_one, tasks), total=len(tasks), desc="composites",
                             unit="case"))
    return [_composite_one(t) for t in tqdm(tasks, desc="composites", unit="case")]


# -- report -----------------------------------------------------------------------------------------
def _f(v, fmt="{:.1f}") -> str:
    return "n/a" if v is None or not np.isfinite(v) else fmt.format(v)


def view_table(rows: list[dict]) -> list[str]:
    out = ["| view | sequences | raw error (deg) | mirror error (deg) | raw within 15 | mirror within 15 "
           "| offset first / last fifth (deg) | moved (deg) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in summarize_views(rows):
        offsets = "" if r["view"] == "all" else f"{_f(r['early'], '{:+.0f}')} / {_f(r['late'], '{:+.0f}')}"
        out.append(f"| {r['view']} | {r['n']} | {r['raw_mean']:.1f} | {r['mirror_mean']:.1f} | "
                   f"{r['raw_within']:.0%} | {r['mirror_within']:.0%} | {offsets} | "
                   f"{_f(r['moved'], '{:.0f}')} |")
    return out + ["", "Offsets: the median over the view's sequences of the tracked view's offset from the "
                  "label, each frame's view or its mirror, whichever is nearer (`view_drift`; away from 90, "
                  "negative below it and positive above, is a view nearer the line of walking, front or "
                  "back); moved: the median of |last - first| per "
                  "sequence. A camera's label is the walker's view at one point of the path; where the "
                  "tracked view moves steadily over a sequence, the walker is seen from another angle "
                  "nearer or farther along it, and the label is not each frame's truth."]


def cadence_summary(rows: list[dict]) -> str:
    ph = np.array([r["cadence_phase"] for r in rows])
    legs = np.array([r["cadence_legs"] for r in rows])
    both = np.isfinite(ph) & np.isfinite(legs)
    agree = np.abs(ph[both] - legs[both]) <= 0.1 * legs[both]
    human = (ph >= 70) & (ph <= 150)
    med_legs = float(np.median(legs[np.isfinite(legs)])) if np.isfinite(legs).any() else np.nan
    return (f"cadence from the tracked phase: median {_f(np.nanmedian(ph))} steps/min, "
            f"{human.mean():.0%} of sequences in 70-150 steps/min; from the leg-width period "
            f"(where it has a clear peak, {both.sum()} sequences): median {_f(med_legs)}; "
            f"the two agree within 10 % in {_f(100 * agree.mean() if both.any() else np.nan, '{:.0f}')} % "
            "of those")


def casiab_report(rows: list[dict], conv: dict, model_note: str, groups: dict[str, list[str]]) -> list[str]:
    side = "left" if conv["left"] else "right"
    lines = ["## CASIA-B (real silhouettes, uncalibrated, pre-cropped 64 x 64)", "",
             f"View convention, from the data: CASIA-B's side-on (090) silhouettes match renders of a "
             f"walker seen from its left (dualgait 90 deg) with best-frame IoU {conv['iou_left']:.3f} and "
             f"their mirror image (its right, 270 deg) with {conv['iou_right']:.3f}: CASIA-B's cameras see "
             f"the walker's **{side}** side, so CASIA-B view v is dualgait "
             + ("v" if conv["left"] else "(360 - v) mod 360")
             + f" (0 = walking towards the camera, 180 = away). A static camera at dualgait 90 sees the "
             f"walker cross its image {conv['dualgait_90_moves']}; the pre-treated silhouettes keep no "
             "image motion, so 0 and 180 (and every v, 180 - v pair) are told apart only modulo the mirror.",
             "", model_note, ""]
    for label, subjects in groups.items():
        sel = [r for r in rows if r["subject"] in subjects]
        if not sel:
            continue
        lines += [f"### {label}: {len(sel)} sequences", ""] + view_table(sel) + ["", cadence_summary(sel), ""]
        kinds = sorted({r["type"][:2] for r in sel})
        if len(kinds) > 1:
            lines += ["| condition | sequences | mirror error (deg) | mirror within 15 |",
                      "|---|---|---|---|"]
            for k in kinds:
                m = np.array([r["mirror_deg"] for r in sel if r["type"].startswith(k)])
                lines.append(f"| {k} | {len(m)} | {m.mean():.1f} | {(m <= WITHIN_DEG).mean():.0%} |")
            lines.append("")
    lines += ["<details><summary>Per sequence (command and seed each)</summary>", "",
              "| sequence | true (dualgait deg) | estimate | raw | mirror | offset first / last fifth | "
              "frames used | cadence phase | cadence legs | command |", "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['subject']}/{r['type']}/{r['view']} | {r['truth_deg']:.0f} | "
                     f"{r['est_deg']:.0f} | {r['raw_deg']:.0f} | {r['mirror_deg']:.0f} | "
                     f"{_f(r['early_deg'], '{:+.0f}')} / {_f(r['late_deg'], '{:+.0f}')} | "
                     f"{r['used']}/{r['frames']} | "
                     f"{_f(r['cadence_phase'], '{:.0f}')} | {_f(r['cadence_legs'], '{:.0f}')} | "
                     f"`{r['command']}` |")
    return lines + ["", "</details>", ""]


def composite_report(rows: list[dict] | None) -> list[str]:
    lines = ["## Composites (CMU walks over real backgrounds, static cameras, distractors)", ""]
    if rows is None:
        return lines + ["composites: needs render sequence --background (issue 12's static cameras and RGB "
                        "footage, not on this branch yet); the cases, their commands and the scoring are "
                        "written against that interface.", ""]
    video, clean = (np.array([r[k] for r in rows]) for k in ("err1_video", "err1_clean"))
    ratio = np.where(np.isfinite(video) & np.isfinite(clean), video / clean, np.inf)  # refused: fails
    raw = np.nan_to_num(np.array([r["raw_deg"] for r in rows], float), nan=180.0)
    used = np.array([r["used_unoccluded"] / max(r["unoccluded"], 1) for r in rows])
    switches = np.nan_to_num(np.array([r["switches"] for r in rows], float), nan=1.0)
    prior = np.array([r.get("prior_deg", np.nan) for r in rows], float)
    crowd = np.array(["_d0" not in r["case"] for r in rows])

    def row(label: str, per_case: np.ndarray, summary, target: str) -> str:
        return f"| {label} | {summary(per_case)} | {summary(per_case[crowd])} | {target} |"

    def count(ok: np.ndarray) -> str:
        return f"{int(ok.sum())} of {len(ok)}"

    lines += [f"{len(rows)} cases. The subject is followed in the video as `dualgait people` finds its "
              "people, chosen as `track --roi --roi-frame` does (its true box in the first "
              "frame it is seen whole, column roi); its clean silhouettes are the renderer's masks. "
              "All tracks uncalibrated; ERR-I clean cal is the clean masks with the render's camera, "
              "for reference. "
              f"{int((~np.isfinite(video)).sum())} video and {int((~np.isfinite(clean)).sum())} clean "
              "tracks refused (reason in the table; a refused case fails every target).", "",
              "| measure | all cases | 3 distractors | issue 13's target |", "|---|---|---|---|",
              row("ERR-I video / clean, median", ratio, lambda v: _f(np.median(v), "{:.2f}"), "<= 1.15"),
              row("ERR-I video <= 1.15 x clean", ratio <= 1.15, count, "every case"),
              row("unoccluded frames used, median share", used, lambda v: f"{np.median(v):.0%}", ">= 90 %"),
              row("no identity switch", switches == 0, count, "every case"),
              row("view error raw <= 15 deg", raw <= 15, count, ">= 90 % of cases"),
              row("its view prior within 15 deg (median over the frames used; of the cases with one)",
                  prior, lambda v: count(v[np.isfinite(v)] <= 15), "(a diagnosis, not a target)"), "",
              elevation_summary(rows), ""]
    lines += ["| case | seed | roi (frame: x y w h) | ERR-I video (mm) | ERR-I clean (mm) | "
              "ERR-I clean cal (mm) | frames used (clean) | unoccluded used | switches (subject share) | "
              "IoU < 0.7 (of visible) | view raw (deg) | view mirror (deg) | view raw clean | "
              "view prior error (deg; frames used) | "
              "elevation measured (deg; ERR-I video at it, mm) | refused | command |", "|" + "---|" * 17]
    for r in rows:
        roi = f"{r['roi_frame']}: {' '.join(str(v) for v in r['roi'])}"
        lines.append(f"| {r['case']} | {r['seed']} | {roi} | {_f(r['err1_video'], '{:.0f}')} | "
                     f"{_f(r['err1_clean'], '{:.0f}')} | {_f(r['err1_clean_cal'], '{:.0f}')} | "
                     f"{r['used']}/{r['frames']} ({r['used_clean']}) | "
                     f"{r['used_unoccluded']}/{r['unoccluded']} | "
                     f"{_f(r['switches'], '{:.0f}')} ({_f(r['subject_share'], '{:.0%}')}) | "
                     f"{r['bad_iou']}/{r['visible']:.0f} | {_f(r['raw_deg'], '{:.0f}')} | "
                     f"{_f(r['mirror_deg'], '{:.0f}')} | {_f(r['raw_clean'], '{:.0f}')} | "
                     f"{_f(r.get('prior_deg'), '{:.0f}')} ({r.get('prior_frames', 0)}) | "
                     f"{_f(r.get('elevation_est'), '{:.1f}')} +- {_f(r.get('elevation_spread'), '{:.1f}')} "
                     f"({_f(r.get('err1_video_measured'), '{:.0f}')}) | "
                     f"{r.get('failed') or ''} | `{r['command']}` |")
    return lines + [""]


def elevation_summary(rows: list[dict]) -> str:
    """How well the people in each composite measured its camera's elevation (track.horizon)."""
    true = np.array([r["elevation"] for r in rows], float)
    est = np.array([r.get("elevation_est", np.nan) for r in rows], float)
    found = np.isfinite(est)
    err = np.abs(est[found] - true[found])
    if not found.any():
        return f"The camera's elevation, as the people in the scene measure it: in none of {len(rows)} cases."
    empty = np.array(["_empty_" in r["case"] for r in rows])
    parts = [f"The camera's elevation, as the people in the scene measure it (`track/horizon.py`, the "
             f"focal length assumed): measured in {int(found.sum())} of {len(rows)} cases (level "
             f"assumed in the others), off by {np.median(err):.1f} deg in median, within 5 deg in "
             f"{int((err <= 5).sum())} and within 10 deg in {int((err <= 10).sum())}"]
    for label, sel in (("empty scenes", empty),
                       ("scenes with their own pedestrians (whose camera is not the rendered one)", ~empty)):
        e = np.abs(est[sel & found] - true[sel & found])
        if len(e):
            parts.append(f"{label}: {len(e)} measured of {int(sel.sum())}, median {np.median(e):.1f} deg off")
    given, measured = (np.array([r.get(k, np.nan) for r in rows], float)
                       for k in ("err1_video", "err1_video_measured"))
    both = np.isfinite(given) & np.isfinite(measured)
    text = "; ".join(parts) + "."
    if both.sum() >= 2:
        d = np.log(measured[both] / given[both])
        raw_g, raw_m = (np.nan_to_num(np.array([r.get(k, np.nan) for r in rows], float)[both], nan=180.0)
                        for k in ("raw_deg", "raw_video_measured"))
        text += (f" Tracked at the measured elevation (the model trained nearest it) instead of the "
                 f"given one, on the {int(both.sum())} cases with both: the subject's video ERR-I "
                 f"median {np.median(measured[both]):.1f} mm against {np.median(given[both]):.1f}, "
                 f"a paired log difference of {d.mean():+.3f} +- {d.std(ddof=1) / np.sqrt(len(d)):.3f}; "
                 f"view raw within 15 deg {int((raw_m <= 15).sum())} against {int((raw_g <= 15).sum())}.")
    return text


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished worker processes."""
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get("DUALGAIT_DATA", str(REPO.parent / "shared" / "data")))
    ap.add_argument("--cache", default=os.environ.get("DUALGAIT_BENCH_CACHE", str(
        Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "dualgait" / "real_footage")))
    ap.add_argument("--subjects", default=None, help="CASIA-B subjects (default 001,011,...,015)")
    ap.add_argument("--algorithm", default=None)
    ap.add_argument("--particles", type=int, default=None)
    ap.add_argument("--restarts", type=int, default=1, help="runs per track, the most evident kept")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "real_footage.md"))
    ap.add_argument("--sheets", default=None, help="contact sheets folder (default CACHE/sheets)")
    ap.add_argument("--quick", action="store_true", help="the test suite's short version")
    ap.add_argument("--workers", type=int, default=2, help="tracking processes (default 2)")
    args = ap.parse_args(argv)
    data, cache = Path(args.data), Path(args.cache)
    sheets = Path(args.sheets) if args.sheets else cache / "sheets"
    settings = QUICK if args.quick else BenchSettings()
    settings = replace(settings, seed=args.seed, algorithm=args.algorithm or settings.algorithm,
                       particles=args.particles or settings.particles, restarts=args.restarts)
    t0, cpu0 = time.perf_counter(), _cpu_seconds()
    cached = len(list(cache.glob("models/*.npz"))) + len(list(cache.glob("composites/*/truth.npz")))
    root = data / "real" / "casiab"
    if args.subjects:
        subjects = args.subjects.split(",")
    else:
        subjects = ["001", "011"] if args.quick else ["001", "011", "012", "013", "014", "015"]
    seqs = casiab_subjects(root, subjects)
    if args.quick:  # front, side-on and behind of nm-01, and the side-on bag and coat walks of 001
        seqs = [s for s in seqs if s.view in ("000", "090", "180") and s.kind == "nm-01"
                or s.view == "090" and s.kind in ("bg-01", "cl-01")]
    chars = default_characters()[:settings.n_characters]
    config = RenderConfig(views=tuple(float(v) for v in np.arange(settings.views) * 360.0 / settings.views),
                          n_poses=settings.n_poses)
    walks = usable_walks([data / "cmu_walk" / f"{w}.bvh" for w in settings.walks], settings.n_poses)
    _, model_path = cached_model(walks, chars, config, cache, "casiab")
    side_on = [load_observation(s.path).masks for s in casiab_subjects(root, subjects) if s.view == "090"]
    conv = side_convention(side_on, walks[0], default_characters()[0], cache)
    model_note = (f"Model `{model_path.name}` (cached in `{cache}`): {len(walks)} CMU level walks "
                  f"({', '.join(w.stem for w in walks)}) x {len(chars)} shipped characters x "
                  f"{settings.views} views x {settings.n_poses} poses, horizontal camera (elevation 0) "
                  f"as CASIA-B's; tracked with {settings.algorithm}, {settings.particles} particles, "
                  f"{settings.restarts} run(s) per track, "
                  f"seed {settings.seed}, uncalibrated.")
    rows = run_casiab(seqs, model_path, conv["left"], settings, sheets, args.workers)
    comp = run_composites(data, cache, settings, sheets, args.quick, args.workers) \
        if composites_supported() else None
    secs, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
    load = os.getloadavg()[1] if hasattr(os, "getloadavg") else float("nan")
    groups = {"subject 001": ["001"], "subjects 011-015": ["011", "012", "013", "014", "015"]}
    cmd = "python bench/real_footage.py" + (" --quick" if args.quick else "") + \
        (f" --subjects {args.subjects}" if args.subjects else "") + f" --seed {args.seed}" + \
        (f" --restarts {args.restarts}" if args.restarts > 1 else "")
    head = ["# Real footage benchmark (issue 12)", "",
            f"`{cmd}` — {secs / 60:.1f} min wall, {cpu / 60:.1f} min CPU (with its workers), on "
            f"{os.cpu_count()} cores at load average {load:.1f} ("
            + ("a cold cache: every model and render made in this run" if not cached else
               f"{cached} models and renders cached by an earlier run reused, their time excluded")
            + f"; contact sheets in `{sheets}`).", ""]
    text = "\n".join(head + casiab_report(rows, conv, model_note, groups) + composite_report(comp)) + "\n"
    from dualgait.render.io import atomic_path

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        Path(tmp).write_text(text)
    print("\n".join(line for line in text.splitlines() if "`dualgait track" not in line))  # no per-seq rows
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
