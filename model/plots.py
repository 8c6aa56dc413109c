"""PNG plots of the manifolds (matplotlib, imported only here)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from dualgait.model.dual import DualGaitModel
from dualgait.render.io import atomic_savefig


def _plane(points: np.ndarray) -> np.ndarray:
    """The first two principal directions (dim, 2) of a point set."""
    centred = points - points.mean(axis=0)
    return np.linalg.svd(centred, full_matrices=False)[2][:2].T


def _plot_curve(ax, curve_pts: np.ndarray, marks: np.ndarray, labels: list[str], title: str) -> None:
    basis = _plane(np.vstack([curve_pts, marks]))
    mean = curve_pts.mean(axis=0)
    c, m = (curve_pts - mean) @ basis, (marks - mean) @ basis
    ax.plot(c[:, 0], c[:, 1], "-", color="0.4", lw=1)
    ax.plot(m[:, 0], m[:, 1], "o", color="tab:red", ms=5)
    for (x, y), label in zip(m, labels):
        ax.annotate(label, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def write_manifold_plots(model: DualGaitModel, out_dir: str | os.PathLike) -> list[Path]:
    """``view_manifold.png`` and ``gait_manifolds.png`` (kinematic and visual) in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    angles = np.linspace(0, 360, 361)
    _plot_curve(ax, model.view_manifold(angles), model.vggm.view_coefs_,
                [f"{a:g}" for a in model.view_angles], "view manifold (training views in deg)")
    fig.tight_layout()
    paths = [out / "view_manifold.png"]
    atomic_savefig(fig, paths[0], dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5))
    nu = np.linspace(0, 2 * np.pi, 721)
    _plot_curve(axes[0], model.kinematic_manifold(nu), model.kggm.gait_coefs_,
                [str(i) for i in range(model.n_gaits)], "kinematic gait manifold M_kappa")
    _plot_curve(axes[1], model.visual_manifold(nu), model.vggm.gait_coefs_,
                [str(i) for i in range(model.n_gaits)], "visual gait manifold M_nu* (kinematic order)")
    fig.tight_layout()
    paths.append(out / "gait_manifolds.png")
    atomic_savefig(fig, paths[1], dpi=120)
    plt.close(fig)
    return paths
