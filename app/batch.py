"""Batch tracking: many sequences or videos, one result folder each, and a summary table.

Each input is tracked exactly as ``dualgait track MODEL INPUT --out DIR/NAME`` would
track it (same seed, same arrays), here or as Ray tasks; an input that fails is a
row of the summary and the others finish.
"""

from __future__ import annotations

import csv
import io
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

from dualgait.render.errors import DualgaitInputError, DualgaitWriteError
from dualgait.track.settings import DEFAULT_RESTARTS

SUMMARY_FIELDS = ("input", "status", "folder", "frames", "used", "seconds", "node", "error")


@dataclass(frozen=True)
class TrackSettings:
    """The options of one tracking run (those of ``dualgait track``)."""

    algorithm: str = "alg3"
    particles: int = 300
    seed: int = 0
    camera: str | None = None  # K, R, t file
    fps: float | None = None
    subtractor: str = "mog2"
    init: tuple[float, float] | None = None  # phase and view, degrees
    focal: float | None = None  # pixels, of the fitted camera without a calibration (default: assumed)
    static_camera: bool = False  # a folder's masks come from a camera that does not move
    restarts: int = DEFAULT_RESTARTS  # independent runs of the tracker, the most evident kept
    elevation: float | None = None  # how far an uncalibrated camera looks down, degrees (None: level)

    def tracker(self, model, progress: bool = False):
        """The :class:`GaitTracker` these settings describe."""
        import numpy as np
        from dualgait.track.tracker import GaitTracker

        init = dict(init_phase=np.radians(self.init[0]), init_view_deg=self.init[1]) if self.init else {}
        return GaitTracker(model, algorithm=self.algorithm, n_particles=self.particles, n_init=self.restarts,
                           elevation_deg=self.elevation, random_state=self.seed, progress=progress, **init)

    def check(self) -> None:
        if self.particles < 10:
            raise DualgaitInputError(None, "--particles must be >= 10")
        if not isinstance(self.restarts, int) or isinstance(self.restarts, bool) or self.restarts < 1:
            raise DualgaitInputError(None, "--restarts must be an integer >= 1")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise DualgaitInputError(None, "--fps must be a positive number")
        if self.elevation is not None and not (math.isfinite(self.elevation) and abs(self.elevation) <= 85):
            raise DualgaitInputError(None, "--elevation must be within +-85 deg")
        if self.init is not None and not all(math.isfinite(v) for v in self.init):
            raise DualgaitInputError(None, "--init takes two finite angles in degrees")


@dataclass(frozen=True)
class TrackJob:
    """One input to track into its own result folder."""

    model: str
    input: str
    out: str
    settings: TrackSettings
    progress: bool = False


def track_input(job: TrackJob) -> dict:
    """Track one input and write its result folder; return its summary row."""
    from dualgait.model.dual import load_model
    from dualgait.track.globalmotion import load_camera
    from dualgait.track.observe import load_observation

    s = job.settings
    out = Path(job.out)
    if out.exists() and not out.is_dir():
        raise DualgaitInputError(out, "--out exists and is not a folder")
    obs = load_observation(job.input, s.fps, s.subtractor, s.static_camera)  # bad input fails first
    camera_path = camera_file(s.camera, job.input)
    if camera_path is not None and obs.precropped:
        raise DualgaitInputError(job.input, "pre-cropped silhouettes keep no image position: "
                                 "--camera cannot apply to them")
    camera = load_camera(camera_path, len(obs.masks)) if camera_path else None
    tracker = s.tracker(load_model(job.model), job.progress)
    t0 = time.perf_counter()
    result = tracker.track(obs, camera=camera)
    secs = time.perf_counter() - t0
    if camera is None:
        from dualgait.track.placement import place_results

        place_results([result], s.focal, None if s.elevation is None else (s.elevation, 0.0))
    result.meta.update({"model": str(Path(job.model).resolve()), "seed": s.seed,
                        "camera": str(Path(camera_path).resolve()) if camera_path else None,
                        "seconds": round(secs, 3)})
    result.save(out)
    return {"input": job.input, "name": out.name, "status": "ok", "folder": str(out),
            "frames": result.n_frames,
            "used": int(result.valid.sum()), "seconds": round(secs, 3), "flags": dict(obs.flags)}


def track_or_report(job: TrackJob) -> dict:
    """:func:`track_input`, with a failure (bad input, or a bug) turned into a ``failed`` row; a
    failed write (a full or read-only disk) stops the batch: every next input would fail too."""
    try:
        return track_input(job)
    except DualgaitWriteError:
        raise
    except Exception as err:  # one input's failure must not stop the batch: it is reported
        return {"input": job.input, "name": Path(job.out).name, "status": "failed", "folder": "",
                "error": _one_line(err)}


def frames_of(path: str) -> str:
    """A rendered sequence folder stands for its ``frames/``; other inputs for themselves."""
    p = Path(path)
    if p.is_dir() and (p / "frames").is_dir() and not any(f.is_file() for f in p.glob("*.png")):
        return str(p / "frames")
    return path


def result_names(inputs: Sequence[str]) -> list[str]:
    """One folder name per input: its name (a ``frames`` folder: its parent's), made unique."""
    names, seen = [], {}
    for path in inputs:
        p = Path(path)
        base = (p.parent.name if p.name == "frames" else p.stem) or "input"
        k = seen.get(base, 0)
        seen[base] = k + 1
        names.append(base if k == 0 else f"{base}_{k + 1}")
    return names


def batch_jobs(model: str, inputs: Sequence[str], out: str | os.PathLike,
               settings: TrackSettings) -> list[TrackJob]:
    """The jobs of a batch: ``out/NAME`` per input, the model path absolute for remote workers."""
    settings.check()
    if not Path(model).is_file():
        raise DualgaitInputError(model, "no such model file")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DualgaitInputError(out, "--out exists and is not a folder")
    camera = settings.camera if settings.camera in (None, "truth") else os.path.abspath(settings.camera)
    absolute = replace(settings, camera=camera)  # "truth": each input's own truth.npz
    paths = [frames_of(os.path.abspath(p)) for p in inputs]
    return [TrackJob(os.path.abspath(model), p, str(out.resolve() / n), absolute)
            for p, n in zip(paths, result_names(paths))]


Runner = Callable[[Sequence], Iterable[tuple[object, dict, "str | None"]]]


def local_jobs(jobs: Sequence[TrackJob]) -> Iterator[tuple[TrackJob, dict, None]]:
    """Track the jobs one after the other in this process."""
    for job in jobs:
        yield job, track_or_report(job), None


def run_jobs(jobs: Sequence, runner: Runner, desc: str, progress: bool = True) -> list[dict]:
    """Every job's row, in job order, with the node that ran it; one bar over the jobs."""
    from tqdm import tqdm

    rows: dict[int, dict] = {}
    index = {id(j): k for k, j in enumerate(jobs)}
    nodes = set()
    with tqdm(total=len(jobs), unit="job", desc=desc, disable=not progress) as bar:
        for job, row, node in runner(jobs):
            rows[index[id(job)]] = {**row, "node": node or ""}
            if node:
                nodes.add(node)
                bar.set_postfix(nodes=len(nodes), refresh=False)
            bar.update()
    return [rows[k] for k in range(len(jobs))]


def track_batch(jobs: Sequence[TrackJob], out: str | os.PathLike, runner: Runner = local_jobs,
                progress: bool = True) -> list[dict]:
    """Run every job, write ``out/summary.csv`` and return its rows in input order."""
    from dualgait.render.io import atomic_write_text

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DualgaitWriteError(out, f"cannot write: {err.strerror or err}") from None
    rows = run_jobs(jobs, runner, "track", progress)
    atomic_write_text(out / "summary.csv", summary_csv(rows))
    return rows


@dataclass(frozen=True)
class SequenceJob:
    """One test sequence to render: a motion on a character, into its own folder."""

    motion: str
    character: str
    out: str
    camera: object  # render.sequence.SequenceCamera
    fps: float = 30.0
    backend: str = "raster"
    bone_map: str | None = None


def sequence_jobs(motions: Sequence[str], characters: Sequence[str], out: str | os.PathLike,
                  camera, fps: float, backend: str, bone_map: str | None) -> list[SequenceJob]:
    """Every motion on every character: ``out/MOTION_CHARACTER`` each (absolute paths)."""
    pairs = [(m, c) for m in motions for c in characters]
    names = result_names([f"{Path(m).stem}_{Path(c).stem}" for m, c in pairs])
    bone_map = os.path.abspath(bone_map) if bone_map else None
    return [SequenceJob(os.path.abspath(m), os.path.abspath(c), str(Path(out).resolve() / n), camera,
                        fps, backend, bone_map) for (m, c), n in zip(pairs, names)]


def render_sequence_or_report(job: SequenceJob) -> dict:
    """Render one sequence; a failure is a ``failed`` row, as in :func:`track_or_report`."""
    from dualgait.render.sequence import render_sequence

    name = f"{Path(job.motion).name} on {Path(job.character).name}"
    t0 = time.perf_counter()
    try:
        info = render_sequence(job.motion, job.character, job.out, job.camera, job.fps, job.backend,
                               progress=False, bone_map=job.bone_map)
    except DualgaitWriteError:
        raise
    except Exception as err:  # one pair's failure must not stop the batch: it is reported
        return {"input": name, "name": Path(job.out).name, "status": "failed", "folder": "",
                "error": _one_line(err)}
    return {"input": name, "name": Path(job.out).name, "status": "ok", "folder": job.out,
            "frames": info["frames"],
            "seconds": round(time.perf_counter() - t0, 3)}


def local_sequences(jobs: Sequence[SequenceJob]) -> Iterator[tuple[SequenceJob, dict, None]]:
    for job in jobs:
        yield job, render_sequence_or_report(job), None


def _one_line(err: Exception) -> str:
    why = str(err).strip().splitlines()
    if isinstance(err, DualgaitInputError) and why:
        return why[0]
    return f"{type(err).__name__}: {why[-1] if why else ''}"


def summary_csv(rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, SUMMARY_FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def format_summary(rows: Sequence[dict]) -> str:
    """The summary as an aligned text table."""
    head = ("input", "status", "frames", "used", "seconds", "result / error")
    table = [head] + [(r["name"],
                       r["status"], str(r.get("frames", "")), str(r.get("used", "")),
                       f"{r['seconds']:.1f}" if r.get("seconds") is not None and r["status"] == "ok"
                       else "", r.get("folder") or r.get("error", "")) for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(head) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) + "  " + row[-1]
                     for row in table)


def error_line(row: dict) -> str:
    """``dualgait: error: ...`` for a failed row, naming its input once."""
    err = row["error"]
    return f"dualgait: error: {err}" if row["input"] in err else f"dualgait: error: {row['input']}: {err}"


def find_truth(result_input: str | None) -> Path | None:
    """The truth of a tracked input: ``truth.npz`` in its folder or beside it (a rendered sequence)."""
    if not result_input:
        return None
    p = Path(result_input)
    for cand in (p / "truth.npz", p.parent / "truth.npz", p.with_suffix(".truth.npz")):
        if cand.is_file():
            return cand
    return None


def result_folders(folder: str | os.PathLike) -> list[Path]:
    """The result folders of a batch folder (those holding a result.npz), sorted by name."""
    return sorted(p.parent for p in Path(folder).glob("*/result.npz"))


def camera_file(camera: str | None, input_path: str) -> Path | None:
    """``--camera``'s file: a path as given, or ``truth``: the input sequence folder's truth.npz."""
    from dualgait.render.errors import DualgaitInputError

    if camera is None or camera != "truth" or Path(camera).is_file():
        return Path(camera) if camera else None
    src = Path(input_path)
    folder = src.parent if src.name == "frames" else src  # the sequence folder, or its frames/
    if src.is_dir() and (folder / "truth.npz").is_file():
        return folder / "truth.npz"
    raise DualgaitInputError(src, "--camera truth needs a `render sequence` folder with truth.npz")


def report_rows(rows: list[dict], out: str | os.PathLike, what: str) -> int:
    """Print a batch's summary table, a stderr line per failed row and the count; 1 if any failed."""
    print(format_summary(rows))
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        print(error_line(r), file=sys.stderr)
    print(f"{out}: {len(rows) - len(failed)} of {len(rows)} {what}")
    return 1 if failed else 0
