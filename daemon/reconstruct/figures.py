"""The two pictures of a scored reconstruction (matplotlib, Agg backend):

- ``error.png``: the reconstructed points coloured by their distance to the true surface (colour
  scale 0 to the largest completeness threshold; farther points at the top colour), a top view
  and an oblique 3D view;
- ``completeness.png``: the true-surface samples coloured by the band of their distance to the
  reconstruction (within the first threshold, the second, the third, beyond: missing), same
  two views, with the completeness per threshold in the title.

At most ``_MAX_DRAWN`` points are drawn (a seeded subsample), so the pictures stay light.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import BoundaryNorm, Colormap, ListedColormap, Normalize

from daemon.reconstruct.score import Evaluation
from planner.arrays import FloatArray

_MAX_DRAWN = 60_000
_BAND_COLOURS = ("#1a9850", "#a6d96a", "#fdae61", "#d73027")


def _subsample(n: int, seed: int = 0) -> np.ndarray:
    if n <= _MAX_DRAWN:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, _MAX_DRAWN, replace=False))


def _two_views(pts: FloatArray, values: FloatArray, cmap: str | Colormap, norm: Normalize,
               title: str,
               path: Path, label: str) -> Path:
    fig = plt.figure(figsize=(13, 5.5))
    ax1 = fig.add_subplot(1, 2, 1)
    order = np.argsort(pts[:, 2])  # draw low points first so roofs stay on top
    sc = ax1.scatter(pts[order, 0], pts[order, 1], c=values[order], s=0.6, cmap=cmap,
                     norm=norm, linewidths=0)
    ax1.set_aspect("equal")
    ax1.set_xlabel("east (m)")
    ax1.set_ylabel("north (m)")
    ax1.set_title("top view")
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    ax2.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=values, s=0.4, cmap=cmap, norm=norm,
                linewidths=0)
    ax2.view_init(elev=35, azim=-60)
    span = np.ptp(pts, axis=0) if len(pts) else np.ones(3)
    ax2.set_box_aspect(tuple(float(max(s, 1.0)) for s in span))
    ax2.set_title("oblique view")
    fig.colorbar(sc, ax=[ax1, ax2], shrink=0.8, label=label)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def error_figure(ev: Evaluation, path: Path, title: str = "") -> Path:
    """Reconstructed points coloured by their error (see the module docstring)."""
    idx = _subsample(len(ev.scored_points))
    vmax = max(ev.scores.thresholds_m)
    o = ev.scores.overall
    head = (f"{title}  error 90 / 95: {o['error_90_m'] * 100:.1f} / "
            f"{o['error_95_m'] * 100:.1f} cm ({int(o['n_points'])} points scored)")
    return _two_views(ev.scored_points[idx], np.minimum(ev.point_error_m[idx], vmax), "viridis",
                      plt.Normalize(0.0, vmax), head.strip(), path,
                      "distance to the true surface (m)")


def completeness_figure(ev: Evaluation, path: Path, title: str = "") -> Path:
    """True-surface samples coloured by the distance band to the reconstruction."""
    thr = ev.scores.thresholds_m
    idx = _subsample(len(ev.truth.points), 1)
    top = 2.0 * max(thr)  # the last band (missing) drawn up to here
    d = np.minimum(np.nan_to_num(ev.truth_dist_m[idx], posinf=top), top)
    bounds = [0.0, *thr, top]
    cmap = ListedColormap(list(_BAND_COLOURS[: len(bounds) - 1]))
    norm = BoundaryNorm(bounds, cmap.N)
    o = ev.scores.overall
    comp = ", ".join(f"{o[f'completeness_{t:.3f}'] * 100:.1f}% within {t * 100:.1f} cm"
                     for t in thr)
    return _two_views(ev.truth.points[idx], d, cmap, norm, f"{title}  completeness: {comp}".strip(),
                      path, "distance to the reconstruction (m; last band: missing)")
