"""The picture of ``reconfleet show``: top and 3D views of a plan over its scene (matplotlib).

Axis limits hold the scene's bounds and every trajectory sampled every ``LIMIT_DT_S`` (quintic
segments swing between their knots, so the knots or a coarse sampling would clip them), padded by
``PAD_FRACTION`` of the span (at least ``PAD_MIN_M``). The 3D view is drawn with a true horizontal
scale; its vertical axis is given at least ``MIN_Z_ASPECT`` of the larger horizontal span, so on a
flat scene its ticks and label stay readable (few ticks, label set off from them)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner import atomic

if TYPE_CHECKING:
    from planner.io import Plan
    from planner.scene import Scene

MAX_FACES_3D = 15000
LIMIT_DT_S = 0.02  # sampling of the trajectories for the axis limits
MAX_LIMIT_SAMPLES = 200_000  # per vehicle (a longer mission is sampled more coarsely)
PAD_FRACTION = 0.03
PAD_MIN_M = 1.0
MIN_Z_ASPECT = 0.3
Z_TICKS = 4
ZOOM_3D = 0.88  # leaves room for the axis labels inside the figure


def plan_limits(plan: Plan, scene_bounds_m: Any) -> np.ndarray:
    """(2, 3) min and max corner enclosing the scene bounds (2, 3) and every vehicle's
    trajectory sampled every LIMIT_DT_S, padded (see the module docstring)."""
    b = np.array(scene_bounds_m, dtype=np.float64)
    for v in plan.vehicles:
        tr = v.trajectory
        dt = max(LIMIT_DT_S, (tr.duration_s - tr.start_s) / MAX_LIMIT_SAMPLES)
        _, pos = tr.sample(dt)
        b[0] = np.minimum(b[0], pos.min(axis=0))
        b[1] = np.maximum(b[1], pos.max(axis=0))
    pad = np.maximum(PAD_FRACTION * (b[1] - b[0]), PAD_MIN_M)
    return np.array([b[0] - pad, b[1] + pad])


def render_plan(plan: Plan, scene: Scene, out_path: str | Path, dt_s: float = 0.1) -> Path:
    """Draw the trajectories (one colour per vehicle, sampled every dt_s), captures, launch
    points and the scene's buildings in a top view and a 3D view; write a PNG to out_path."""
    import matplotlib.pyplot as plt

    fig = plan_figure(plan, scene, dt_s)
    try:
        fig.tight_layout()
        out = Path(out_path)
        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic.atomic_path(out, suffix=out.suffix) as tmp:
            fig.savefig(tmp, dpi=110)  # the format from the suffix, as for out
    finally:
        plt.close(fig)
    return out


def plan_figure(plan: Plan, scene: Scene, dt_s: float = 0.1) -> Any:
    """The matplotlib Figure of ``render_plan`` (axes: the top view, then the 3D view)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    mesh = scene.buildings_mesh
    tris = np.asarray(mesh.vertices)[np.asarray(mesh.faces)] if len(mesh.faces) else np.zeros(
        (0, 3, 3))
    fig = plt.figure(figsize=(15, 7))
    ax = fig.add_subplot(1, 2, 1)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    if len(tris):
        up = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])[:, 2] > 1e-9
        ax.add_collection(PolyCollection(list(tris[up][:, :, :2]), facecolor="0.75",
                                         edgecolor="none", zorder=1))
        sel = tris
        if len(sel) > MAX_FACES_3D:
            sel = sel[np.linspace(0, len(sel) - 1, MAX_FACES_3D).astype(int)]
        ax3.add_collection3d(Poly3DCollection(sel, facecolor="0.8", edgecolor="none",
                                              alpha=0.35))
    cmap = plt.get_cmap("tab10")
    for i, v in enumerate(plan.vehicles):
        col = cmap(i % 10)
        _, pos = v.trajectory.sample(dt_s)
        ax.plot(pos[:, 0], pos[:, 1], color=col, lw=1.2, zorder=3, label=f"{v.id}")
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=col, lw=1.0)
        if v.captures:
            cp = np.array([c.pos_enu for c in v.captures])
            ax.scatter(cp[:, 0], cp[:, 1], s=8, color=col, zorder=4)
            ax3.scatter(cp[:, 0], cp[:, 1], cp[:, 2], s=5, color=col)
        lp = np.asarray(v.launch_enu)
        ax.scatter([lp[0]], [lp[1]], marker="^", s=60, color=col, edgecolor="k", zorder=5)
    b = plan_limits(plan, scene.bounds_m)
    ax.set_xlim(b[0, 0], b[1, 0])
    ax.set_ylim(b[0, 1], b[1, 1])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    m = plan.metrics or {}
    title = f"{plan.scene_name or 'scene'}: {len(plan.vehicles)} vehicles"
    if "n_views" in m:
        title += (f", {m['n_views']} views, coverage {m.get('coverage', 0.0):.0%}, "
                  f"max time {m.get('max_time_s', 0.0):.0f} s")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax3.set_xlim(b[0, 0], b[1, 0])
    ax3.set_ylim(b[0, 1], b[1, 1])
    ax3.set_zlim(b[0, 2], b[1, 2])
    span = b[1] - b[0]
    ax3.set_box_aspect((span[0], span[1], max(span[2], MIN_Z_ASPECT * max(span[0], span[1]))),
                       zoom=ZOOM_3D)
    ax3.zaxis.set_major_locator(MaxNLocator(Z_TICKS))
    ax3.set_xlabel("east (m)", labelpad=8)
    ax3.set_ylabel("north (m)", labelpad=8)
    ax3.set_zlabel("up (m)", labelpad=10)
    return fig
