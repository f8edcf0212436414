"""Reconstructability loss map (RLM) and task localisation (paper 3.1.2, eq. 9).

Grid: square cells of side r0 (5 m) covering the scene footprint (the xy bounds given, or those of
the samples), ``N_x = ceil(X / r0)``, ``N_y = ceil(Y / r0)``; cell (i, j) has its centre at
``origin + (i + 0.5, j + 0.5) r0``.

Loss (eq. 9, whose sum runs over the surface points): ``G(g) = sum_k (h_max - h'(s_k))`` over the
samples whose *horizontal* distance to the cell centre is at most r1 = 3 d_max / 4 (the map is a
horizontal one: a facade's points at every height count for the cell in front of it).

Computation: the weights are binned on a fine grid (r0 / 11 = 0.45 m; every cell centre is a
fine-bin centre) and convolved (FFT) with the disc of radius r1 sampled on the same fine grid;
the map is read at the cell centres. A point is at most half a bin diagonal (0.32 m by default)
from its bin centre, so only points within that distance of a cell's r1 circle can be counted on
the wrong side (a few per cent of a cell's value at most); the tests compare with the exact
brute-force ``reference_loss_map``. About 20 ms for the school scene.

Task localisation: cells sorted by loss, highest first; a cell is taken when its centre is more
than ``min_spacing_m`` (d_max) from every task already taken, until N_t tasks are found (cells
with zero loss are never tasks). N_t: 12 when the scene footprint area exceeds
``RlmParams.large_scene_area_m2`` (30,000 m^2: school and castle are large, demo and town small),
else 7 (``n_tasks_for``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.params import ReconParams, RlmParams
from planner.recon.fft_same import fft_convolve_same

_FINE = 11  # fine bins per RLM cell side (odd: cell centres are fine-bin centres)
_SELECT_BLOCK = 4  # task selection: candidate cells tested at a time, at first


@dataclass(frozen=True)
class LossMap:
    """origin_xy: (2,) metres ENU of the grid's lower-left corner; r0_m: cell side;
    values: (nx, ny) loss per cell (eq. 9), index [i, j] = cell i along x (east), j along y."""

    origin_xy: FloatArray
    r0_m: float
    r1_m: float
    values: FloatArray

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.values.shape[0]), int(self.values.shape[1]))

    def cell_centres(self) -> FloatArray:
        """(nx, ny, 2) cell centres, metres ENU."""
        nx, ny = self.shape
        xs = self.origin_xy[0] + (np.arange(nx) + 0.5) * self.r0_m
        ys = self.origin_xy[1] + (np.arange(ny) + 0.5) * self.r0_m
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.stack([gx, gy], axis=-1)

    def extent_xy(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max), for plotting."""
        nx, ny = self.shape
        x0, y0 = float(self.origin_xy[0]), float(self.origin_xy[1])
        return (x0, x0 + nx * self.r0_m, y0, y0 + ny * self.r0_m)

    def value_at(self, xy: ArrayLike) -> FloatArray:
        """Loss of the cells containing the points xy (n, 2); 0 outside the grid."""
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        ij = np.floor((p - self.origin_xy) / self.r0_m).astype(np.int64)
        nx, ny = self.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        out = np.zeros(len(p))
        out[ok] = self.values[ij[ok, 0], ij[ok, 1]]
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "origin_xy": [float(v) for v in self.origin_xy],
            "r0_m": self.r0_m,
            "r1_m": self.r1_m,
            "shape": list(self.shape),
            "max": float(self.values.max()) if self.values.size else 0.0,
            "total": float(self.values.sum()),
        }


def _grid(points_xy: FloatArray, r0_m: float, extent_xy: ArrayLike | None) -> tuple[
    FloatArray, int, int
]:
    if extent_xy is not None:
        ext = np.asarray(extent_xy, dtype=np.float64)
        if ext.shape != (2, 2):
            raise ValueError(f"extent_xy: expected (2, 2) [[x0, y0], [x1, y1]], got {ext.shape}")
        lo, hi = ext[0], ext[1]
    elif len(points_xy):
        lo, hi = points_xy.min(axis=0), points_xy.max(axis=0)
    else:
        lo, hi = np.zeros(2), np.full(2, r0_m)
    nx = max(1, math.ceil((hi[0] - lo[0]) / r0_m))
    ny = max(1, math.ceil((hi[1] - lo[1]) / r0_m))
    return lo.astype(np.float64), nx, ny


def _inputs(points: ArrayLike, h_prime: ArrayLike, recon: ReconParams) -> tuple[
    FloatArray, FloatArray
]:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points: expected (n, 3), got {pts.shape}")
    hp = np.asarray(h_prime, dtype=np.float64)
    if hp.shape != (len(pts),):
        raise ValueError(f"h_prime: expected ({len(pts)},), got {hp.shape}")
    return pts[:, :2], np.clip(recon.h_max - hp, 0.0, None)


def loss_map(
    samples: Any,
    h_prime: ArrayLike,
    params: RlmParams,
    recon: ReconParams,
    d_max_m: float,
    extent_xy: ArrayLike | None = None,
) -> LossMap:
    """Eq. 9 on the r0 grid. samples: has ``points`` (n, 3); h_prime: (n,);
    extent_xy: optional [[x0, y0], [x1, y1]] footprint (default: the samples' xy bounds)."""
    xy, wts = _inputs(samples.points, h_prime, recon)
    r0, r1 = params.r0_m, params.r1_factor * d_max_m
    origin, nx, ny = _grid(xy, r0, extent_xy)
    fine = r0 / _FINE
    # fine grid with a margin of r1 around the cells so that outside points are counted too
    pad = math.ceil(r1 / fine) + 1
    fx, fy = nx * _FINE + 2 * pad, ny * _FINE + 2 * pad
    fidx = np.floor((xy - origin) / fine).astype(np.int64) + pad
    inside = (fidx[:, 0] >= 0) & (fidx[:, 0] < fx) & (fidx[:, 1] >= 0) & (fidx[:, 1] < fy)
    hist = np.zeros((fx, fy))
    np.add.at(hist, (fidx[inside, 0], fidx[inside, 1]), wts[inside])
    rk = math.ceil(r1 / fine)
    off = np.arange(-rk, rk + 1) * fine
    kernel = ((off[:, None] ** 2 + off[None, :] ** 2) <= r1 * r1).astype(np.float64)
    conv = fft_convolve_same(hist, kernel)  # scipy.signal.fftconvolve "same", exactly
    # _FINE is odd: the centre of cell i, (i + 0.5) r0, is the centre of fine bin
    # _FINE i + _FINE // 2, so the map is read exactly at the cell centres
    ci = pad + np.arange(nx) * _FINE + _FINE // 2
    cj = pad + np.arange(ny) * _FINE + _FINE // 2
    vals = conv[np.ix_(ci, cj)]
    vals = np.clip(vals, 0.0, None)  # FFT round-off
    vals[vals < 1e-9 * max(1.0, float(wts.sum()))] = 0.0
    return LossMap(origin, r0, r1, vals)


def reference_loss_map(
    samples: Any,
    h_prime: ArrayLike,
    params: RlmParams,
    recon: ReconParams,
    d_max_m: float,
    extent_xy: ArrayLike | None = None,
) -> LossMap:
    """Exact eq. 9, cell by cell (slow; for tests)."""
    xy, wts = _inputs(samples.points, h_prime, recon)
    r0, r1 = params.r0_m, params.r1_factor * d_max_m
    origin, nx, ny = _grid(xy, r0, extent_xy)
    vals = np.zeros((nx, ny))
    for i in range(nx):
        for j in range(ny):
            c = origin + (np.array([i, j]) + 0.5) * r0
            vals[i, j] = wts[np.linalg.norm(xy - c, axis=1) <= r1].sum()
    return LossMap(origin, r0, r1, vals)


def select_tasks(
    loss_map: LossMap, n_tasks: int, min_spacing_m: float
) -> tuple[FloatArray, FloatArray]:
    """Greedy: highest cells first, centres more than min_spacing_m apart (zero-loss cells never).

    Returns (positions_xy (k, 2) metres ENU, losses (k,)), k <= n_tasks, highest loss first.
    """
    centres = loss_map.cell_centres().reshape(-1, 2)
    vals = loss_map.values.ravel()
    order = np.argsort(-vals, kind="stable")
    chosen: list[int] = []
    stop = np.flatnonzero(vals[order] <= 0)  # the first cell without loss ends the list
    live = order[:stop[0]] if len(stop) else order
    # the candidates tested against the tasks taken a block at a time: the distances of
    # ``reference_select_tasks`` (task centre minus candidate centre, the norm of each pair)
    # (a block doubles while none of its cells is free, from _SELECT_BLOCK after each task)
    pos, size = 0, _SELECT_BLOCK
    while len(chosen) < n_tasks and pos < len(live):
        if not chosen:
            chosen.append(int(live[0]))
            pos = 1
            continue
        block = live[pos:pos + size]
        dist = np.linalg.norm(centres[chosen][None, :, :] - centres[block][:, None, :], axis=2)
        free = np.flatnonzero(~np.any(dist <= min_spacing_m, axis=1))
        if len(free) == 0:
            pos += len(block)
            size *= 2
            continue
        chosen.append(int(block[free[0]]))
        pos += int(free[0]) + 1
        size = _SELECT_BLOCK
    return centres[chosen].copy(), vals[chosen].copy()


def reference_select_tasks(
    loss_map: LossMap, n_tasks: int, min_spacing_m: float
) -> tuple[FloatArray, FloatArray]:
    """``select_tasks`` one candidate at a time (its twin, for the tests)."""
    centres = loss_map.cell_centres().reshape(-1, 2)
    vals = loss_map.values.ravel()
    order = np.argsort(-vals, kind="stable")
    chosen: list[int] = []
    for c in order:
        if len(chosen) >= n_tasks or vals[c] <= 0:
            break
        if chosen:
            dist = np.linalg.norm(centres[chosen] - centres[c], axis=1)
            if np.any(dist <= min_spacing_m):
                continue
        chosen.append(int(c))
    return centres[chosen].copy(), vals[chosen].copy()


def n_tasks_for(scene: Any, params: RlmParams | Any) -> int:
    """N_t: n_tasks_large when the scene's footprint area (``scene.footprint_area_m2``, the
    horizontal bounding rectangle) exceeds large_scene_area_m2, else n_tasks_small.
    params: RlmParams or PlannerParams."""
    rlm: RlmParams = params if isinstance(params, RlmParams) else params.rlm
    area = float(scene.footprint_area_m2)
    return rlm.n_tasks_large if area > rlm.large_scene_area_m2 else rlm.n_tasks_small
