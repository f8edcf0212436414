"""Views and scenes for the reconstruction-loop tests (daemon.reconstruct)."""

from __future__ import annotations

import math

import numpy as np

from daemon.reconstruct import View


def look_at(name: str, pos: tuple[float, float, float], target: tuple[float, float, float]) -> View:
    p = np.asarray(pos, dtype=np.float64)
    d = np.asarray(target, dtype=np.float64) - p
    return View(name, p, math.atan2(d[0], d[1]), math.atan2(d[2], math.hypot(d[0], d[1])))


def arc_views(n: int, radius_m: float, height_m: float, start_deg: float, step_deg: float,
              target: tuple[float, float, float] = (0.0, 0.0, 5.0)) -> list[View]:
    """``n`` views on a horizontal arc around ``target``, looking at it."""
    out = []
    for k in range(n):
        a = math.radians(start_deg + k * step_deg)
        out.append(look_at(f"v{k:02d}", (radius_m * math.sin(a), radius_m * math.cos(a),
                                         height_m), target))
    return out
