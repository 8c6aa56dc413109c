"""What ``dualgait motions inspect`` reports about a motion file."""

from __future__ import annotations

import os

import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.artefacts import drop_artefacts
from dualgait.render.motion.bvh import Motion, read_bvh
from dualgait.render.motion.cycles import (
    classify_gait,
    detect_events,
    find_cycles,
    no_cycle_reason,
    step_intervals,
)
from dualgait.render.motion.fk import motion_unit
from dualgait.render.motion.local import root_trajectory
from dualgait.render.motion.skeletons import detect_layout
from scipy.ndimage import gaussian_filter1d


def walking_speed(motion: Motion) -> float:
    """Mean horizontal root speed (m/s), smoothed over about a stride."""
    traj = root_trajectory(motion)[:, [0, 2]] * motion_unit(motion)
    if motion.n_frames < 2:
        return 0.0
    traj = gaussian_filter1d(traj, 0.5 * motion.fps, axis=0, mode="nearest")
    return float(np.mean(np.linalg.norm(np.diff(traj, axis=0), axis=1)) * motion.fps)


def cadence(strikes: dict[str, np.ndarray], fps: float) -> float:
    """Steps per minute from the median time between alternate-foot heel strikes."""
    steps = step_intervals(strikes)
    return float(60.0 * fps / np.median(steps)) if steps else float("nan")


def inspect_motion(path: str | os.PathLike) -> dict:
    """A JSON-ready summary: layout, timing, dropped frames, speed, cadence and cycles."""
    raw = read_bvh(path)
    try:
        layout = detect_layout(raw.skeleton.names, raw.source)[0].name
    except DualgaitInputError:
        layout = "unknown"
    out = {"file": os.fspath(path), "layout": layout, "joints": raw.skeleton.n_joints,
           "channels": raw.skeleton.n_channels, "fps": round(raw.fps, 4), "frames": raw.n_frames,
           "unit_m": motion_unit(raw)}
    if layout == "unknown":
        out["note"] = "unknown skeleton layout: no cycles (give a bone map)"
        return out
    motion = drop_artefacts(raw)
    out["dropped_frames"] = list(motion.dropped)
    out["walking_speed_m_s"] = round(walking_speed(motion), 4)
    events = detect_events(motion)
    steps = cadence(events.heel_strikes, motion.fps)
    out["cadence_steps_min"] = None if np.isnan(steps) else round(steps, 2)
    gait, duty, aerial = classify_gait(events, motion.fps)
    out["gait"] = gait
    out["duty_factor"] = None if np.isnan(duty) else round(duty, 3)
    out["aerial_fraction"] = None if np.isnan(aerial) else round(aerial, 3)
    kept = np.setdiff1d(np.arange(raw.n_frames), motion.dropped)  # motion frame -> file frame

    def file_frame(t: float) -> float:
        return round(float(np.interp(t, np.arange(kept.size), kept)), 2)

    cycles = find_cycles(motion, events=events)
    out["cycles"] = [{"start": file_frame(c.start), "end": file_frame(c.end),
                      "duration_s": round(c.duration, 4), "duty_factor": round(c.duty_factor, 3)}
                     for c in cycles if c.ok]
    out["rejected"] = [{"start": file_frame(c.start), "end": file_frame(c.end),
                        "duration_s": round(c.duration, 4), "reason": c.rejected}
                       for c in cycles if not c.ok]
    if not cycles:
        out["rejected"].append({"reason": no_cycle_reason(events, "l", motion.fps, motion.n_frames)})
    if gait == "running":
        out["rejected"].append({"reason": f"not walking: running (both feet moving in "
                                          f"{aerial:.0%} of frames, duty factor {duty:.2f})"})
    return out


def format_report(info: dict) -> str:
    """A few readable lines for one file's :func:`inspect_motion` summary."""
    lines = [f"{info['file']}: {info['layout']}, {info['joints']} joints, {info['fps']:g} fps, "
             f"{info['frames']} frames (unit {info['unit_m']:g} m)"]
    if "note" in info:
        return "\n".join(lines + [f"  {info['note']}"])
    aerial, steps = info["aerial_fraction"], info["cadence_steps_min"]
    lines.append(f"  dropped frames: {info['dropped_frames'] or 'none'}; gait: {info['gait']}"
                 f" (duty factor {info['duty_factor']}, "
                 f"aerial {'n/a' if aerial is None else f'{aerial:.0%}'}); "
                 f"speed {info['walking_speed_m_s']:.2f} m/s; "
                 f"cadence {'n/a' if steps is None else f'{steps:.1f}'} steps/min")
    for c in info["cycles"]:
        lines.append(f"  cycle [{c['start']:g}, {c['end']:g}] {c['duration_s']:.3f} s")
    for c in info["rejected"]:
        span = f"[{c['start']:g}, {c['end']:g}] " if "start" in c else ""
        lines.append(f"  rejected {span}{c['reason']}")
    return "\n".join(lines)
