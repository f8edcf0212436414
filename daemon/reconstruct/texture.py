"""A deterministic procedural surface texture: band-limited 3D value noise at the hit point.

No UVs are needed: the albedo of a surface point is a function of its world position only
(solid texture), so every photo of a point sees the same albedo, whatever the mesh's
triangulation. The noise is a sum of octaves of trilinearly interpolated (smoothstep-weighted)
lattice values; the lattice value at an integer cell comes from a seeded permutation table of
the cell's coordinates (Perlin's hash; numpy's PCG64 with a fixed seed, so the texture is
identical on every machine and run).

Band limit (the renderer's mip-mapping): an octave of wavelength ``w`` is faded out where the
pixel footprint ``fp`` (metres per pixel at that hit, from the distance) makes it alias: full
weight for ``w >= 4 fp``, none for ``w <= 2 fp``, linear between. Without this, the finest octaves
would alias into different patterns in near and far photos, and features would not match.

Array contracts: ``points`` (n, 3) metres ENU; ``footprint_m`` (n,) metres per pixel; albedo
(n,) float64 in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.arrays import FloatArray


@dataclass(frozen=True)
class NoiseTexture:
    """Solid value noise: ``n_octaves`` octaves from ``base_wavelength_m`` down, each half the
    previous wavelength, amplitude ``gain`` times the previous one; ``seed`` picks the pattern;
    ``contrast`` scales the albedo around 0.5."""

    base_wavelength_m: float = 4.0
    n_octaves: int = 7
    gain: float = 0.7
    seed: int = 15
    contrast: float = 0.9

    def octave_wavelengths_m(self) -> FloatArray:
        return self.base_wavelength_m * 0.5 ** np.arange(self.n_octaves, dtype=np.float64)

    def albedo(self, points: FloatArray, footprint_m: FloatArray | None = None) -> FloatArray:
        """Albedo in [0, 1] of each point (see the module docstring for the band limit)."""
        pts = np.asarray(points, dtype=np.float64)
        n = pts.shape[0]
        total = np.zeros(n)
        norm = np.zeros(n)
        amp = 1.0
        for k, wl in enumerate(self.octave_wavelengths_m()):
            if footprint_m is None:
                weight = np.ones(n)
            else:
                weight = np.clip(wl / (2.0 * np.asarray(footprint_m)) - 1.0, 0.0, 1.0)
            live = weight > 0
            if live.any():
                val = _value_noise(pts[live] / wl, self.seed * 131 + k)
                total[live] += amp * weight[live] * (val - 0.5)
            norm += amp * weight
            amp *= self.gain
        # normalise by the weights in use so far and near views keep the same contrast
        out = 0.5 + self.contrast * total / np.maximum(norm, 1e-9) * 1.8
        return np.asarray(np.clip(out, 0.0, 1.0))


_PERIOD = 256  # lattice period per octave (wavelength x 256: 1 km for the coarsest)


@lru_cache(maxsize=64)
def _tables(salt: int) -> tuple[np.ndarray, np.ndarray]:
    """Ken Perlin's permutation table (doubled) and lattice values of one octave."""
    rng = np.random.default_rng([15, salt])
    perm = rng.permutation(_PERIOD).astype(np.int32)
    return np.concatenate([perm, perm]), rng.random(_PERIOD).astype(np.float32)


def _value_noise(p: FloatArray, salt: int) -> FloatArray:
    """Trilinear value noise in [0, 1] with smoothstep weights; p (n, 3) lattice units. The
    lattice value of a cell is ``values[perm[perm[perm[x] + y] + z]]`` (indices mod 256)."""
    perm, values = _tables(salt)
    base = np.floor(p)
    f = (p - base).astype(np.float32)
    w = f * f * (np.float32(3.0) - np.float32(2.0) * f)
    i = (base.astype(np.int64) % _PERIOD).astype(np.int32)
    x0 = i[:, 0]
    y0 = i[:, 1]
    z0 = i[:, 2]
    px = (perm[x0], perm[x0 + 1])
    out = np.zeros(p.shape[0], dtype=np.float32)
    for dx in (0, 1):
        wx = w[:, 0] if dx else np.float32(1.0) - w[:, 0]
        for dy in (0, 1):
            wy = w[:, 1] if dy else np.float32(1.0) - w[:, 1]
            pxy = perm[px[dx] + y0 + dy]
            wxy = wx * wy
            for dz in (0, 1):
                wz = w[:, 2] if dz else np.float32(1.0) - w[:, 2]
                out += wxy * wz * values[perm[pxy + z0 + dz]]
    return out.astype(np.float64)
