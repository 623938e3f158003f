"""Maps of a sweep: one statistic over two parameters (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..metrics import STATISTIC_KEYS
from ..plotting import _pyplot

__all__ = ["plot_heatmap", "STATISTIC_LABELS"]

STATISTIC_LABELS = {
    "fm": "mean contact force Fm (N)",
    "sigma": "contact force sigma (N)",
    "stat_max": "Fm + 3 sigma (N)",
    "stat_min": "Fm - 3 sigma (N)",
    "max": "actual maximum (N)",
    "min": "actual minimum (N)",
    "uplift_support_mm": "uplift at the supports (mm)",
    "loss_pct": "loss of contact (%)",
}


def _key(value: Any) -> Any:
    return json.dumps(value) if isinstance(value, (list, tuple)) else value


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def plot_heatmap(
    rows: Sequence[dict[str, Any]],
    x: str,
    y: str,
    path: str | os.PathLike[str],
    *,
    statistic: str = "sigma",
    pantograph_index: int = 0,
) -> str:
    """``statistic`` of pantograph ``pantograph_index`` (0 leads) over the parameters ``x`` and ``y``
    of a sweep's rows (:attr:`SweepResult.rows <pantogym.sweep.driver.SweepResult>`). On a grid, one
    cell per (x, y): the mean where other parameters vary too (the title says over how many runs),
    "failed" where every run of the cell failed. Points off a grid (a random sample) are drawn as
    dots coloured by the statistic. Returns the path written."""
    if statistic not in STATISTIC_KEYS:
        raise ValueError(f"statistic must be one of {list(STATISTIC_KEYS)}, got {statistic!r}")
    if not rows:
        raise ValueError("no rows to plot")
    for name in (x, y):
        if name not in rows[0]:
            raise ValueError(f"{name!r} is not a column of the sweep's table; its columns: {list(rows[0])}")
    if x == y:
        raise ValueError(f"x and y are both {x!r}; give two parameters")
    ok = [r for r in rows if r["status"] == "ok" and r["pantograph_index"] == pantograph_index]
    failed = [r for r in rows if r["status"] != "ok"]
    if not ok:
        raise ValueError(f"no finished run has a pantograph {pantograph_index} (0 leads) to plot {statistic} of")
    xs = sorted({_key(r[x]) for r in rows}, key=lambda v: (isinstance(v, str), v))
    ys = sorted({_key(r[y]) for r in rows}, key=lambda v: (isinstance(v, str), v))
    cells: dict[tuple, list[float]] = {}
    for r in ok:
        cells.setdefault((_key(r[x]), _key(r[y])), []).append(r[statistic])
    failed_cells = {(_key(r[x]), _key(r[y])) for r in failed}
    covered = set(cells) | failed_cells
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * max(len(xs), 4), 1.5 + 0.6 * max(len(ys), 4)))
    runs_per_cell = max(len(v) for v in cells.values())
    if len(covered) == len(xs) * len(ys):
        image = np.ma.masked_all((len(ys), len(xs)))
        for (xv, yv), values in cells.items():
            image[ys.index(yv), xs.index(xv)] = float(np.mean(values))
        mesh = ax.imshow(image, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45 if len(xs) > 8 else 0)
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
        annotate = len(xs) * len(ys) <= 200
        middle = 0.5 * (image.min() + image.max())
        for xv, yv in covered:
            i, j = ys.index(yv), xs.index(xv)
            if (xv, yv) not in cells:
                ax.text(j, i, "failed", ha="center", va="center", fontsize=7, color="C3")
            elif annotate:
                ax.text(j, i, f"{image[i, j]:.1f}", ha="center", va="center", fontsize=7, color="w" if image[i, j] < middle else "k")
    else:
        if any(isinstance(v, str) for v in xs + ys):
            raise ValueError(f"the points do not form a grid over {x} and {y}, and a scatter needs numbers on both axes")
        points = [(xv, yv, float(np.mean(v))) for (xv, yv), v in cells.items()]
        px, py, value = (np.array(c) for c in zip(*points))
        mesh = ax.scatter(px, py, c=value, cmap="viridis", s=40)
        for xv, yv in failed_cells - set(cells):
            ax.plot(xv, yv, "x", color="C3")
    fig.colorbar(mesh, ax=ax, label=STATISTIC_LABELS[statistic])
    notes = [f"mean of up to {runs_per_cell} runs per cell"] if runs_per_cell > 1 else []
    if failed:
        notes.append(f"{len({r['run_id'] for r in failed})} runs failed")
    title = f"{STATISTIC_LABELS[statistic]}, pantograph {pantograph_index + 1}" + (f" ({'; '.join(notes)})" if notes else "")
    ax.set(xlabel=x, ylabel=y, title=title)
    ax.title.set_fontsize(9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
