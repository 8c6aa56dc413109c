"""PNG plots of a tracking result: latent variables over the frames (Fig. 10-11), SJD samples, errors
and skeletons (Fig. 12). Matplotlib is imported only here."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dualgait.track.result import TrackResult


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    from dualgait.render.io import atomic_savefig

    fig.tight_layout()
    try:
        atomic_savefig(fig, path, dpi=110)
    finally:
        _plt().close(fig)
    return path


def plot_latents(result: TrackResult, out: Path, evaluation: dict | None = None,
                 truth_view: np.ndarray | None = None) -> Path:
    """Gait, pose and view over the frames, estimate +- spread, truth where known (Fig. 10-11)."""
    plt = _plt()
    frames = np.arange(result.n_frames)
    pf = (evaluation or {}).get("per_frame", {})
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    rows = [("gait angle (deg)", np.degrees(result.gait_angle), np.degrees(result.gait_std), None),
            ("pose phase (deg)", np.degrees(result.phase), np.degrees(result.phase_std),
             np.degrees(pf["true_phase"]) if "true_phase" in pf else None),
            ("view (deg)", result.view_deg, result.view_std, truth_view)]
    for ax, (label, est, std, true) in zip(axes, rows):
        ax.fill_between(frames, est - std, est + std, color="tab:green", alpha=0.25, lw=0)
        ax.plot(frames, est, ".", color="tab:green", ms=3, label="estimate")
        if true is not None:
            ax.plot(frames, true, ".", color="tab:red", ms=3, label="truth")
        ax.set_ylabel(label)
    _plot_view_prior(axes[2], frames, result)
    for ax in axes[:3]:
        ax.legend(loc="upper right", fontsize=7)
    if "leb_gait_angle" in pf:  # both on the kinematic manifold, the truth the per-frame LEB's
        axes[0].cla()
        axes[0].plot(frames, np.degrees(pf["gait_angle_kinematic"]), ".", color="tab:green", ms=3,
                     label="estimate")
        axes[0].plot(frames, np.degrees(pf["leb_gait_angle"]), ".", color="tab:red", ms=3,
                     label="per-frame lower-bound gait")
        axes[0].set_ylabel("gait angle (deg)\nkinematic manifold")
        axes[0].legend(loc="upper right", fontsize=7)
    bad = np.flatnonzero(~result.valid)
    for ax in axes:
        for f in bad:
            ax.axvspan(f - 0.5, f + 0.5, color="0.85", lw=0)
    names = result.meta.get("shape_names") or [str(i) for i in range(result.shape_weights.shape[1])]
    axes[3].stackplot(frames, result.shape_weights.T, labels=names)
    axes[3].set_ylabel("shape weights")
    axes[3].set_ylim(0, 1)
    axes[3].legend(loc="upper right", fontsize=6, ncol=3)
    axes[3].set_xlabel("frame (grey: flagged, bridged by prediction)")
    return _save(fig, out)


def _plot_view_prior(ax, frames: np.ndarray, result: TrackResult) -> None:
    """The view prior the tracker was given, centre +- spread, behind the view estimate (and its
    front/back mirror where the prior was the view scan's, which allows either)."""
    if result.view_prior is None:
        return
    from dualgait.track.algorithm1 import mirror_view
    from dualgait.track.dynamics import VIEW_SCAN

    centre, spread = result.view_prior["view_prior_deg"], result.view_prior["view_prior_std"]
    kind = (result.meta.get("view_prior") or {}).get("kind", "view prior")
    centres = [centre, mirror_view(centre)] if kind == VIEW_SCAN else [centre]
    for i, c in enumerate(centres):  # kept within the view axis, however vague
        ax.fill_between(frames, np.clip(c - spread, 0.0, 360.0), np.clip(c + spread, 0.0, 360.0),
                        color="tab:blue", alpha=0.12, lw=0, zorder=0,
                        label=f"prior: {kind}" if i == 0 else None)


def plot_sjd(proposed: list[np.ndarray], accepted: list[np.ndarray], modes: np.ndarray,
             out: Path) -> Path:
    """Fig. 10(b)-(d): generated and accepted gait samples, and the modes, per frame."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, samples, title in ((axes[0], proposed, "generated gait samples"),
                               (axes[1], accepted, "accepted gait samples")):
        xs = np.concatenate([np.full(len(s), f) for f, s in enumerate(samples)] or [np.empty(0)])
        ys = np.degrees(np.concatenate(samples or [np.empty(0)]))
        ax.plot(xs, ys, ".", ms=1.5, alpha=0.4, color="tab:blue")
        ax.set_ylabel("gait (deg)")
        ax.set_title(title, fontsize=9)
        ax.set_ylim(0, 360)
    frames = np.arange(len(modes))
    for r in range(modes.shape[1]):
        mu, sd = np.degrees(modes[:, r, 0]), np.degrees(modes[:, r, 1])
        axes[2].plot(frames, mu, "-", lw=1, label=f"mode {r + 1}")
        axes[2].fill_between(frames, mu - sd, mu + sd, alpha=0.15)
    axes[2].set_title("gait modes (mean +- spread)", fontsize=9)
    axes[2].set_ylim(0, 360)
    axes[2].set_xlabel("frame")
    axes[2].legend(fontsize=7, ncol=4)
    return _save(fig, out)


def plot_errors(evaluation: dict, out: Path) -> Path:
    """ERR-I (with the per-frame LEB) and ERR-II per frame."""
    plt = _plt()
    pf = evaluation["per_frame"]
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.plot(pf["err1_mm"], label=f"ERR-I (mean {evaluation['err1_mm']:.1f} mm)")
    if "leb_mm" in pf:
        ax.plot(pf["leb_mm"], label="per-frame lower bound", color="0.5")
    if "err2_mm" in pf:
        ax.plot(pf["err2_mm"], label=f"ERR-II (mean {evaluation['err2_mm']:.1f} mm)")
    ax.set_xlabel("frame")
    ax.set_ylabel("mm")
    ax.legend(fontsize=8)
    return _save(fig, out)


def plot_skeletons(estimate: np.ndarray, truth: np.ndarray, out: Path, n: int = 6) -> Path:
    """Estimated (green) and true (red) body-frame skeletons, side view, on ``n`` frames (Fig. 12)."""
    from dualgait.render.motion.skeletons import CANONICAL_PARENT_INDEX

    plt = _plt()
    frames = np.linspace(0, len(estimate) - 1, n).astype(int)
    fig, axes = plt.subplots(1, n, figsize=(1.6 * n, 3.2))
    for ax, f in zip(np.atleast_1d(axes), frames):
        for joints, colour in ((truth[f], "tab:red"), (estimate[f], "tab:green")):
            for j, p in enumerate(CANONICAL_PARENT_INDEX):
                if p >= 0:
                    ax.plot(joints[[p, j], 2], joints[[p, j], 1], "-", color=colour, lw=1.5)
        ax.set_title(f"frame {f}", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlim(-0.7, 0.7)
        ax.set_ylim(-1.05, 0.9)
        ax.axis("off")
    return _save(fig, out)


def write_track_plots(result: TrackResult, out_dir: str | os.PathLike, trace=None) -> list[Path]:
    """``latents.png`` and, for SJD-MCMC, ``sjd.png`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_latents(result, out / "latents.png")]
    if trace is not None and np.isfinite(trace.modes).any():
        paths.append(plot_sjd(trace.proposed, trace.accepted, trace.modes, out / "sjd.png"))
    return paths
