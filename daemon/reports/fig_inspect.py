"""The picture of ``reconfleet inspect --png``: the RLM heat map with the task locations over
the scene's top view (like Figure 4 of the paper). matplotlib with the Agg backend (no display)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import trimesh
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.patches import Circle

from daemon.errors import DaemonError
from planner import atomic
from planner.arrays import FloatArray
from planner.recon import LossMap


def _outlines(buildings: trimesh.Trimesh) -> tuple[list[FloatArray], FloatArray]:
    """Roof triangles (xy) and wall footprints (xy segments) of the buildings' top view."""
    if len(buildings.faces) == 0:
        return [], np.zeros((0, 2, 2))
    tris = np.asarray(buildings.triangles)
    nz = np.asarray(buildings.face_normals)[:, 2]
    roofs = [t[:, :2] for t in tris[nz > 0.2]]
    walls = tris[np.abs(nz) <= 0.2][:, :, :2]
    if len(walls):
        # the longest xy edge of a wall triangle is its footprint on the ground
        e = np.stack([walls[:, [0, 1]], walls[:, [1, 2]], walls[:, [2, 0]]], axis=1)
        length = np.linalg.norm(e[:, :, 0] - e[:, :, 1], axis=2)
        segs = e[np.arange(len(e)), np.argmax(length, axis=1)]
    else:
        segs = np.zeros((0, 2, 2))
    return roofs, segs


def write_inspect_png(
    path: str | Path,
    lmap: LossMap,
    buildings: trimesh.Trimesh,
    tasks_xy: FloatArray,
    task_losses: FloatArray,
    title: str,
    d_max_m: float,
) -> None:
    """Write the RLM picture atomically (temp file + rename). Raises DaemonError if it cannot."""
    out = Path(path)
    fig, ax = plt.subplots(figsize=(8.0, 7.0), dpi=110)
    try:
        x0, x1, y0, y1 = lmap.extent_xy()
        im = ax.imshow(lmap.values.T, origin="lower", extent=(x0, x1, y0, y1),
                       cmap="viridis", interpolation="nearest")
        fig.colorbar(im, ax=ax, shrink=0.8, label="reconstructability loss (eq. 9)")
        roofs, segs = _outlines(buildings)
        if roofs:
            ax.add_collection(PolyCollection(roofs, facecolors=(1, 1, 1, 0.18), edgecolors="none"))
        if len(segs):
            ax.add_collection(LineCollection(list(segs), colors="white", linewidths=0.8))
        for k, (xy, loss) in enumerate(zip(tasks_xy, task_losses, strict=True)):
            ax.add_patch(Circle((float(xy[0]), float(xy[1])), d_max_m / 2, fill=False,
                                edgecolor="red", linewidth=1.2, linestyle="--"))
            ax.plot(xy[0], xy[1], "o", color="red", markersize=6)
            ax.annotate(f"T{k + 1}\n{loss:.0f}", (float(xy[0]), float(xy[1])),
                        textcoords="offset points", xytext=(6, 6), color="white", fontsize=8)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(title)
        if len(tasks_xy):
            ax.text(0.01, 0.01, f"tasks: red dots (loss), dashed circles: d_max / 2 = "
                    f"{d_max_m / 2:.1f} m", transform=ax.transAxes, color="white", fontsize=7)
        if not out.parent.is_dir():
            raise DaemonError(f"{out}: cannot write the picture (no directory {out.parent})")
        with atomic.atomic_path(out, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
    except OSError as err:
        raise DaemonError(f"{out}: cannot write the picture ({err.strerror or err})") from err
    finally:
        plt.close(fig)
