"""Plots of a simulation result (matplotlib, an optional dependency: ``pip install pantogym[plot]``)."""

from __future__ import annotations

import os

import numpy as np

from .metrics import lowpass
from .simulator import SimulationResult


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("plotting needs matplotlib: pip install 'pantogym[plot]'") from exc
    return plt


def plot_result(result: SimulationResult, path: str | os.PathLike[str]) -> None:
    """Contact force along the track (raw and 20 Hz) per pantograph, supports marked, and support uplift."""
    plt = _pyplot()
    n_p = result.n_pantographs
    fig, axes = plt.subplots(n_p + 1, 1, figsize=(11, 3.2 * (n_p + 1)), sharex=True)
    start, end = result.evaluation_range_m
    stats = result.statistics()
    for p in range(n_p):
        ax = axes[p]
        x = result.position_m[p]
        ax.plot(x, result.contact_force_n[p], color="0.75", lw=0.6, label="raw")
        ax.plot(x, lowpass(result.contact_force_n[p], result.dt_s), color="C0", lw=1.0, label="0-20 Hz")
        ax.axvspan(start, end, color="C2", alpha=0.08, label="evaluation section")
        for xs in result.support_x_m:
            ax.axvline(xs, color="0.5", lw=0.5, ls=":")
        s = stats[p]
        ax.set_title(
            f"pantograph {p + 1}: Fm {s['fm']:.1f} N, sigma {s['sigma']:.1f} N, max {s['max']:.1f} N, "
            f"min {s['min']:.1f} N, loss {s['loss_pct']:.2f} %",
            fontsize=9,
        )
        ax.set_ylabel("contact force (N)")
        ax.legend(loc="upper right", fontsize=8)
    ax = axes[-1]
    for i, xs in enumerate(result.support_x_m):
        if start - 1e-6 <= xs <= end + 1e-6:
            ax.plot(result.position_m[0], 1e3 * result.support_uplift_m[i], lw=0.9, label=f"support at {xs:g} m")
    ax.set_xlabel(f"position of pantograph 1 along the track (m); {result.catenary}, {result.speed_kmh:g} km/h")
    ax.set_ylabel("uplift at support (mm)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_elasticity(
    x_m: np.ndarray, elasticity_mm_per_n: np.ndarray, supports_m: np.ndarray, title: str, path: str | os.PathLike[str]
) -> None:
    """Static elasticity along the track."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(x_m, elasticity_mm_per_n)
    for xs in supports_m:
        ax.axvline(xs, color="0.5", lw=0.5, ls=":")
    ax.set_xlabel("position (m)")
    ax.set_ylabel("elasticity (mm/N)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
