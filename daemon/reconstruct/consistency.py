"""Multi-view depth consistency of the stereo pairs' points, before they are fused.

Each stereo pair gives a depth map in its reference photo (its points projected into that photo,
the nearest per pixel). A point of pair q is checked against every other pair p whose reference
photo it projects into (in front, inside the image, p's depth map has a value there), as
COLMAP's fusion and Merrell et al.'s stability-based fusion do:

- p *agrees* when its depth there is within ``tol = rel_tol * z + abs_tol`` of the point's;
- p *sees through* it (a free-space violation) when its depth there is beyond ``z + tol``: p saw a
  surface behind the place where q put a point, so that point floats in front of p's surface;
- a nearer depth in p is an occlusion and says nothing.

A point is kept when at least ``min_agree`` other pairs agree and no more pairs see through it
than agree (``keep_mask``). Same rule for every plan scored: no truth involved.

Array contracts: points (n, 3) float64 metres ENU; ``cam_from_world`` (3, 4); ``intr`` the
photos' pinhole intrinsics; depth maps (h, w) float64 metres, NaN where the pair has no point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daemon.reconstruct.views import Intrinsics
from planner.arrays import FloatArray


@dataclass
class PairCloud:
    """One stereo pair's points (n, 3) ENU, its reference photo (index, ``cam_from_world``),
    each point's depth error per pixel of disparity (n,) metres, and the pair's index in the
    dense stage's pair table (``dense.DenseResult.pairs``; -1 when not from one)."""

    ref: int
    cam_from_world: FloatArray
    points: FloatArray
    err_per_px_m: FloatArray
    pair: int = -1


def _project(points: FloatArray, cam_from_world: FloatArray,
             intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray, FloatArray]:
    """Pixel column, row (int, rounded), ``inside`` mask and depth z (n,) of each point."""
    pc = points @ cam_from_world[:, :3].T + cam_from_world[:, 3]
    z = pc[:, 2]
    k = intr.matrix()
    with np.errstate(invalid="ignore", divide="ignore"):
        u = k[0, 0] * pc[:, 0] / z + k[0, 2]  # the convention the stereo pairs use (dense)
        v = k[1, 1] * pc[:, 1] / z + k[1, 2]
    ok = (z > 0) & np.isfinite(u) & np.isfinite(v)
    col = np.zeros(len(z), dtype=np.int64)
    row = np.zeros(len(z), dtype=np.int64)
    col[ok] = np.round(u[ok]).astype(np.int64)
    row[ok] = np.round(v[ok]).astype(np.int64)
    ok &= (col >= 0) & (col < intr.width_px) & (row >= 0) & (row < intr.height_px)
    return col, row, ok, z


def depth_map(cloud: PairCloud, intr: Intrinsics) -> FloatArray:
    """(h, w) nearest depth of ``cloud``'s points in its reference photo, NaN where none."""
    col, row, ok, z = _project(cloud.points, cloud.cam_from_world, intr)
    flat = np.full(intr.width_px * intr.height_px, np.inf)
    np.minimum.at(flat, row[ok] * intr.width_px + col[ok], z[ok])
    flat[~np.isfinite(flat)] = np.nan
    return flat.reshape(intr.height_px, intr.width_px)


def vote_counts(clouds: list[PairCloud], intr: Intrinsics, rel_tol: float, abs_tol_m: float,
                neighbours: list[list[int]] | None = None
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per cloud q: (agree, see_through) counts (n_q,) over the other clouds (see the module
    docstring); ``neighbours[q]`` the clouds to check q against (default: all others)."""
    maps = [depth_map(c, intr) for c in clouds]
    out = []
    for q, cq in enumerate(clouds):
        agree = np.zeros(len(cq.points), dtype=np.int64)
        through = np.zeros(len(cq.points), dtype=np.int64)
        others = neighbours[q] if neighbours is not None else range(len(clouds))
        for p in others:
            if p == q or len(cq.points) == 0:
                continue
            col, row, ok, z = _project(cq.points, clouds[p].cam_from_world, intr)
            zp = np.full(len(z), np.nan)
            zp[ok] = maps[p][row[ok], col[ok]]
            tol = rel_tol * z + abs_tol_m
            with np.errstate(invalid="ignore"):
                agree += np.abs(zp - z) <= tol
                through += zp > z + tol
        out.append((agree, through))
    return out


def keep_mask(agree: np.ndarray, through: np.ndarray, min_agree: int) -> np.ndarray:
    """(n,) bool: at least ``min_agree`` agreeing pairs and no more seeing through than agree."""
    return np.asarray((agree >= min_agree) & (through <= agree))
