"""Vectorised quintic-segment kernels and safety checks for the path search (helper C).

The search (planner.search.hybrid_astar) grows a trajectory one quintic segment at a time and
scores many
candidate extensions at once, so it needs batch versions of what ``planner.traj.trajectory`` does
for
one trajectory: boundary-value quintics, sampling, closed-form jerk energy, limit checks, and the
separation / clearance tests. Everything here works on arrays of segments:

- ``coeffs``: (k, 3, 6) float, metres; row d of segment i is axis d (x, y, z ENU), and the
  coordinate at local time tau in [0, T_i] is ``sum_j coeffs[i, d, j] * tau**j``;
- ``T_s``: (k,) float, seconds.

The search's batch safety test of candidate segments (clearance, planned separation, keep-out
columns) is ``planner.search.safety.SafetyChecker``; ``hover_safe`` here checks that a vehicle
can stop and then wait where it stops while the others fly on.

Energies. ``jerk_energy`` is eq. 13 in SI units (m^2 s^-5). The search's score uses the
*time-normalised* ("geometric") energy ``T**5 * J`` of each segment, which is the jerk energy of
the same curve re-parametrised over unit time. It does not depend on how fast the segment is flown
(the SI energy of a rest-to-rest leg, 720 D^2 / T^5, falls with T and would rank a far target as
cheap); for a rest-to-rest leg of length D it is 720 D^2, and a straight pass at constant velocity
costs 0, so it grows with distance still to go and with every turn. See planner.search.hybrid_astar.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from planner.arrays import BoolArray, FloatArray, row_norms
from planner.params import VehicleLimits
from planner.search.boxes import segment_boxes

# 6x6 boundary-value solve of a quintic: unknowns c3, c4, c5 from end position, velocity and
# acceleration given c0 = p0, c1 = v0, c2 = a0 / 2. Closed form (standard).


def quintic_coeffs(
    p0: FloatArray, v0: FloatArray, a0: FloatArray,
    p1: FloatArray, v1: FloatArray, a1: FloatArray, T_s: FloatArray,
) -> FloatArray:
    """Quintic segments with the given boundary states. Inputs (k, 3) and T_s (k,); -> (k, 3, 6)."""
    T = np.asarray(T_s, dtype=np.float64)[:, None]
    T2, T3, T4, T5 = T * T, T**3, T**4, T**5
    c0, c1, c2 = p0, v0, a0 / 2.0
    dp = p1 - p0 - v0 * T - c2 * T2
    dv = v1 - v0 - a0 * T
    da = a1 - a0
    c3 = (10 * dp - 4 * dv * T + 0.5 * da * T2) / T3
    c4 = (-15 * dp + 7 * dv * T - da * T2) / T4
    c5 = (6 * dp - 3 * dv * T + 0.5 * da * T2) / T5
    return np.stack([c0, c1, c2, c3, c4, c5], axis=-1)


_DERIV = [np.array([np.prod(range(j - o + 1, j + 1)) if j >= o else 0.0 for j in range(6)])
          for o in range(6)]


def evaluate(coeffs: FloatArray, tau_s: FloatArray, order: int = 0) -> FloatArray:
    """Derivative ``order`` of segments at local times.

    coeffs (k, 3, 6), tau (k, m) -> (k, m, 3)."""
    tau = np.asarray(tau_s, dtype=np.float64)
    fac = _DERIV[order]
    out = np.zeros((*tau.shape, 3))
    t = tau[..., None]
    for j in range(5, order - 1, -1):  # Horner on the differentiated polynomial
        c = coeffs[:, None, :, j]
        out = out * t + (c if order == 0 else c * fac[j])  # fac 1 at order 0: c * 1.0 == c
    return out


def jerk_energy(coeffs: FloatArray, T_s: FloatArray) -> FloatArray:
    """Closed-form eq. 13 per segment (sum over x, y, z of the integral of jerk^2): (k,)."""
    T = np.asarray(T_s, dtype=np.float64)[:, None]
    a = 6.0 * coeffs[..., 3]
    b = 24.0 * coeffs[..., 4]
    c = 60.0 * coeffs[..., 5]
    e = (a * a * T + a * b * T**2 + (b * b + 2 * a * c) * T**3 / 3 + b * c * T**4 / 2
         + c * c * T**5 / 5)
    return np.asarray(e.sum(axis=-1))


def geometric_energy(coeffs: FloatArray, T_s: FloatArray) -> FloatArray:
    """Time-normalised jerk energy ``T**5 * J`` per segment (m^2): (k,). See the module doc."""
    T = np.asarray(T_s, dtype=np.float64)
    return np.asarray(jerk_energy(coeffs, T) * T**5)


def cruise_velocity(direction: FloatArray, limits: VehicleLimits, fraction: float) -> FloatArray:
    """Pass-through velocity along each direction (k, 3): ``fraction`` of the horizontal speed
    limit, scaled down so the vertical part stays within ``fraction`` of climb/descent limits."""
    d = np.asarray(direction, dtype=np.float64)
    n = row_norms(d)[..., None]
    u = d / np.maximum(n, 1e-9)
    v = u * (fraction * limits.v_xy_mps)
    vz = v[..., 2]
    zmax = np.where(vz >= 0, fraction * limits.v_up_mps, fraction * limits.v_down_mps)
    scale = np.minimum(1.0, zmax / np.maximum(np.abs(vz), 1e-9))
    out: FloatArray = v * scale[..., None]
    return out


#: the shortest nominal time of a leg (``nominal_time``)
NOMINAL_MIN_S = 0.5


def nominal_time(p0: FloatArray, p1: FloatArray, limits: VehicleLimits, fraction: float,
                 min_s: float = NOMINAL_MIN_S) -> FloatArray:
    """Time allocation of legs p0 -> p1 ((k, 3) each): the slowest of horizontal, climb and
    descent at ``fraction`` of the limits, at least ``min_s``. -> (k,) seconds."""
    d = p1 - p0
    t_xy = row_norms(d[:, :2]) / (fraction * limits.v_xy_mps)
    t_z = np.where(d[:, 2] >= 0, d[:, 2] / (fraction * limits.v_up_mps),
                   -d[:, 2] / (fraction * limits.v_down_mps))
    return np.maximum(np.maximum(t_xy, t_z), min_s)


_LIMIT_BASES: dict[int, tuple[FloatArray, FloatArray]] = {}
#: ``within_limits``' samples per segment and the fraction of the limits it allows
LIMIT_SAMPLES = 24
LIMIT_MARGIN = 0.97
#: the exponents -2 .. 4 of T that ``within_limits`` scales the coefficients by
_POWERS = np.arange(-2, 5)[None, :]


def _limit_bases(n_samples: int) -> tuple[FloatArray, FloatArray]:
    """(6, n) bases of the first and second derivative at n evenly spaced normalised times
    u in [0, 1]: d/dtau of tau^j at tau = u T is j u^(j-1) T^(j-1) (and likewise twice)."""
    hit = _LIMIT_BASES.get(n_samples)
    if hit is None:
        u = np.linspace(0.0, 1.0, n_samples)
        j = np.arange(6)[:, None]
        b1 = np.where(j >= 1, j * u[None, :] ** np.maximum(j - 1, 0), 0.0)
        b2 = np.where(j >= 2, j * (j - 1) * u[None, :] ** np.maximum(j - 2, 0), 0.0)
        hit = _LIMIT_BASES[n_samples] = (b1, b2)
    return hit


def within_limits(coeffs: FloatArray, T_s: FloatArray, limits: VehicleLimits,
                  n_samples: int = LIMIT_SAMPLES, margin: float = LIMIT_MARGIN) -> BoolArray:
    """(k,) bool: sampled speed (horizontal, up, down) and acceleration norm stay below
    ``margin`` times the limits. The planner re-checks the final plan with
    planner.traj.trajectory. Fast form: each derivative at the n normalised sample times is
    one contraction with a fixed basis (``_limit_bases``; einsum, no BLAS); the same samples
    as ``reference_within_limits`` (Horner), equal up to rounding (tested). The coefficients
    are scaled by their powers of T first and contracted with the basis by a two-operand
    einsum: the products (c T^p) b_s summed over j in order, as the former three-operand
    einsum formed them, the same bits (``reference_scaled_limits`` keeps that form; tested),
    at about half its cost."""
    T = np.asarray(T_s, dtype=np.float64)
    k = len(T)
    if k == 0:
        return np.zeros(0, dtype=np.bool_)
    v, a = scaled_limits(coeffs, T, n_samples)
    vmax = margin * limits.v_xy_mps
    ok = (v[:, 0] ** 2 + v[:, 1] ** 2).max(axis=1) <= vmax * vmax
    ok &= v[:, 2].max(axis=1) <= margin * limits.v_up_mps
    ok &= (-v[:, 2]).max(axis=1) <= margin * limits.v_down_mps
    amax = margin * limits.a_max_mps2
    ok &= (a[:, 0] ** 2 + a[:, 1] ** 2 + a[:, 2] ** 2).max(axis=1) <= amax * amax
    return np.asarray(ok)


def reference_scaled_limits(coeffs: FloatArray, T_s: FloatArray, n_samples: int = 24
                            ) -> tuple[FloatArray, FloatArray]:
    """The velocity and acceleration (k, 3, n) at ``within_limits``' samples by the former
    three-operand einsum (the tests compare ``within_limits``' two-operand form with it)."""
    T = np.asarray(T_s, dtype=np.float64)
    b1, b2 = _limit_bases(n_samples)
    powers = T[:, None] ** np.arange(-2, 5)[None, :]
    return (np.einsum("kdj,kj,js->kds", coeffs, powers[:, 1:], b1),
            np.einsum("kdj,kj,js->kds", coeffs, powers[:, :6], b2))


def scaled_limits(coeffs: FloatArray, T_s: FloatArray, n_samples: int = 24
                  ) -> tuple[FloatArray, FloatArray]:
    """The velocity and acceleration (k, 3, n) ``within_limits`` tests, as it computes them:
    d/dtau of tau^j is j u^(j-1) T^(j-1) at tau = u T (twice: j (j - 1) u^(j-2) T^(j-2))."""
    T = np.asarray(T_s, dtype=np.float64)
    b1, b2 = _limit_bases(n_samples)
    powers = T[:, None] ** _POWERS  # T^-2 .. T^4
    return (np.einsum("kdj,js->kds", coeffs * powers[:, None, 1:], b1),  # T^(j-1)
            np.einsum("kdj,js->kds", coeffs * powers[:, None, :6], b2))  # T^(j-2)


def reference_within_limits(coeffs: FloatArray, T_s: FloatArray, limits: VehicleLimits,
                            n_samples: int = 24, margin: float = 0.97) -> BoolArray:
    """``within_limits`` the obvious way: Horner evaluation (``evaluate``) and norms."""
    tau = np.linspace(0.0, 1.0, n_samples)[None, :] * np.asarray(T_s)[:, None]
    v = evaluate(coeffs, tau, 1)
    a = evaluate(coeffs, tau, 2)
    ok = np.linalg.norm(v[..., :2], axis=-1).max(axis=1) <= margin * limits.v_xy_mps
    ok &= v[..., 2].max(axis=1) <= margin * limits.v_up_mps
    ok &= (-v[..., 2]).max(axis=1) <= margin * limits.v_down_mps
    ok &= np.linalg.norm(a, axis=-1).max(axis=1) <= margin * limits.a_max_mps2
    return np.asarray(ok)


def fit_segments(
    p0: FloatArray, v0: FloatArray, a0: FloatArray, p1: FloatArray, v1: FloatArray,
    limits: VehicleLimits, fraction: float, grow: float = 1.25, tries: int = 10,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Quintic legs from (p0, v0, a0) to (p1, v1, 0) with the shortest nominal time (stretched
    by ``grow`` until within limits). All (k, 3). -> coeffs (k, 3, 6), T_s (k,), ok (k,).

    Each row's times are T0, T0 grow, (T0 grow) grow, ... (up to ``tries`` stretches), the first
    one within limits is kept (else the last, ok False): ``reference_fit_segments`` stretches
    the failing rows one try at a time; here the rows that fail at T0 get all their stretches
    in one batch (the same products, so the same bits: tested). Row by row the arithmetic does
    not depend on the other rows, so the result is identical."""
    T = nominal_time(p0, p1, limits, fraction)
    zero = np.zeros_like(p1)
    coeffs = quintic_coeffs(p0, v0, a0, p1, v1, zero, T)
    ok = within_limits(coeffs, T, limits)
    bad = np.flatnonzero(~ok)
    if bad.size == 0 or tries < 1:
        return coeffs, T, ok
    steps = [T[bad] * grow]
    for _ in range(tries - 1):
        steps.append(steps[-1] * grow)
    Tb = np.stack(steps)  # (tries, b): row r's j-th stretch
    m = bad.size
    rep = np.tile(bad, tries)  # try-major, as Tb.ravel()
    cb = quintic_coeffs(p0[rep], v0[rep], a0[rep], p1[rep], v1[rep], zero[rep], Tb.ravel())
    okb = within_limits(cb, Tb.ravel(), limits).reshape(tries, m)
    first = np.where(okb.any(axis=0), okb.argmax(axis=0), tries - 1)
    pick = first * m + np.arange(m)
    coeffs[bad] = cb[pick]
    T[bad] = Tb.ravel()[pick]
    ok[bad] = okb.ravel()[pick]
    return coeffs, T, ok


def reference_fit_segments(
    p0: FloatArray, v0: FloatArray, a0: FloatArray, p1: FloatArray, v1: FloatArray,
    limits: VehicleLimits, fraction: float, grow: float = 1.25, tries: int = 10,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """``fit_segments`` one stretch at a time (the former form; the tests compare)."""
    T = nominal_time(p0, p1, limits, fraction)
    zero = np.zeros_like(p1)
    coeffs = quintic_coeffs(p0, v0, a0, p1, v1, zero, T)
    ok = within_limits(coeffs, T, limits)
    for _ in range(tries):
        bad = ~ok
        if not bad.any():
            break
        T[bad] *= grow
        coeffs[bad] = quintic_coeffs(p0[bad], v0[bad], a0[bad], p1[bad], v1[bad], zero[bad],
                                     T[bad])
        ok[bad] = within_limits(coeffs[bad], T[bad], limits)
    return coeffs, T, ok


def stop_segments(pos: FloatArray, vel: FloatArray, limits: VehicleLimits
                  ) -> tuple[FloatArray, FloatArray]:
    """Braking legs from (pos, vel, a = 0) to rest straight ahead: T = max(2.5 |v| / a_max,
    0.5 s), end point pos + vel T / 2 (peak deceleration 0.75 a_max). (k, 3) -> coeffs, T."""
    speed = row_norms(vel)
    T = np.maximum(2.5 * speed / limits.a_max_mps2, 0.5)
    end = pos + vel * (T / 2)[:, None]
    z = np.zeros_like(pos)
    return quintic_coeffs(pos, vel, z, end, z, z, T), T


@dataclass
class Timeline:
    """One vehicle's planned xyz trajectory as flat arrays (for fast batch evaluation).

    t0_s: (n,) segment start times (contiguous from 0); T_s: (n,); coeffs: (n, 3, 6).
    After the end the vehicle holds its last point: the planner ends every timeline it hands to
    the search with the vehicle's braking leg (planner.mission.track), so the others keep clear
    of where it would stop and wait. Before t = 0 it is in its launch column (``Keepout``).
    """

    t0_s: FloatArray
    T_s: FloatArray
    coeffs: FloatArray
    _boxes: tuple[FloatArray, FloatArray] | None = field(default=None, init=False, repr=False,
                                                           compare=False)

    def segment_boxes(self) -> tuple[FloatArray, FloatArray]:
        """(lo (N, 3), hi (N, 3)) metres ENU: each segment's Bernstein box
        (planner.search.boxes.segment_boxes), computed once per timeline."""
        if self._boxes is None:
            self._boxes = segment_boxes(self.coeffs, self.T_s)
        return self._boxes

    def box_between(self, t_lo_s: float, t_hi_s: float) -> tuple[FloatArray, FloatArray] | None:
        """(lo (3,), hi (3,)) metres ENU: a box holding every position the vehicle has at a
        mission time in [max(t_lo, 0), t_hi] (after its end it holds its last point); None when
        t_hi < 0 or the timeline is empty. From each segment's Bernstein control points (the
        curve lies in their convex hull), so it is a guaranteed bound, not a sampled one."""
        if len(self.T_s) == 0 or t_hi_s < 0.0:
            return None
        n = len(self.t0_s)
        i0 = min(max(int(np.searchsorted(self.t0_s, max(t_lo_s, 0.0), side="right")) - 1, 0),
                 n - 1)
        i1 = min(max(int(np.searchsorted(self.t0_s, t_hi_s, side="right")) - 1, i0), n - 1)
        lo, hi = self.segment_boxes()
        return lo[i0:i1 + 1].min(axis=0), hi[i0:i1 + 1].max(axis=0)

    @property
    def end_s(self) -> float:
        return float(self.t0_s[-1] + self.T_s[-1]) if len(self.T_s) else 0.0

    def positions(self, t_s: FloatArray) -> FloatArray:
        """Positions at mission times t (any shape) -> (..., 3)."""
        t = np.asarray(t_s, dtype=np.float64)
        flat = t.ravel()
        i = np.clip(np.searchsorted(self.t0_s, flat, side="right") - 1, 0, len(self.t0_s) - 1)
        tau = np.clip(flat - self.t0_s[i], 0.0, self.T_s[i])
        c = self.coeffs[i]  # (m, 3, 6)
        out = np.zeros((flat.size, 3))
        for j in range(5, -1, -1):
            out = out * tau[:, None] + c[:, :, j]
        return out.reshape((*t.shape, 3))


@dataclass(frozen=True)
class Keepout:
    """A vertical cylinder other vehicles must keep ``radius_m`` away from (a launch column:
    take-off before t = 0, the hover and landing after the vehicle's trajectory ends)."""

    xy: FloatArray
    z_low_m: float
    z_high_m: float

    @classmethod
    def launch_column(cls, launch_enu: FloatArray, start_enu: FloatArray) -> Keepout:
        """A vehicle's launch column: above its launch point (3,), from 1 m below it to its
        start point's height (3,); the planner's rule and the baselines' (planner.baselines)."""
        p = np.asarray(launch_enu, dtype=np.float64)
        return cls(p[:2].copy(), float(p[2]) - 1.0, float(np.asarray(start_enu)[2]))

    def distance(self, points: FloatArray) -> FloatArray:
        """Distance from points (..., 3) to the column's axis segment -> (...)."""
        dxy = row_norms(points[..., :2] - self.xy)
        z = points[..., 2]
        dz = np.maximum(0.0, np.maximum(self.z_low_m - z, z - self.z_high_m))
        return np.asarray(np.hypot(dxy, dz))


def column_distance(points: FloatArray, keepouts: Sequence[Keepout]) -> FloatArray:
    """Distance (metres) of points (..., 3) to the nearest keep-out column -> (...) (inf: no
    column)."""
    out = np.full(np.shape(points)[:-1], np.inf)
    for ko in keepouts:
        out = np.minimum(out, ko.distance(points))
    return out


def min_distance_to_others(
    points: FloatArray, t_s: FloatArray, others: list[Timeline], keepouts: list[Keepout],
    per_sample: bool = False,
) -> FloatArray:
    """Per-row minimum distance to the other vehicles at the same times and to their launch
    columns. points (k, m, 3), t_s (k, m) -> (k,). After its end another vehicle holds its last
    point; before t = 0 it is covered by its keep-out column. per_sample: (k, m) instead."""
    best = np.full(points.shape[:2], np.inf)
    for tl in others:
        if len(tl.T_s) == 0:
            continue
        inside = t_s >= 0.0
        if not inside.any():
            continue
        q = tl.positions(t_s)
        d = row_norms(points - q)
        best = np.minimum(best, np.where(inside, d, np.inf))
    best = np.minimum(best, column_distance(points, keepouts))
    return best if per_sample else np.asarray(best.min(axis=1))


def hover_safe(pos: FloatArray, vel: FloatArray, t_s: float, others: list[Timeline],
               limits: VehicleLimits, separation_m: float, dt_s: float = 0.25) -> bool:
    """Can a vehicle at (pos, vel) (3,) at mission time t_s brake straight ahead
    (``stop_segments``) and then hover at its stop point while the others fly what they have
    planned (until the last of them ends, then they hover too) at least ``separation_m`` from
    them? Samples every dt_s, less the distance another vehicle can cover in half a step (at
    the limits). Braking legs themselves are checked by the caller (SafetyChecker)."""
    p = np.asarray(pos, dtype=np.float64)
    v = np.asarray(vel, dtype=np.float64)
    if float(np.linalg.norm(v)) > 1e-9:
        _, T = stop_segments(p[None, :], v[None, :], limits)
        p = p + v * float(T[0]) / 2
        t_s += float(T[0])
    v_max = limits.v_max_mps
    for tl in others:
        if len(tl.T_s) == 0:
            continue
        ts = np.append(np.arange(t_s, max(tl.end_s, t_s), dt_s), max(tl.end_s, t_s))
        d = np.linalg.norm(tl.positions(ts) - p, axis=-1)
        if float(d.min()) < separation_m + v_max * dt_s / 2:
            return False
    return True


ClearanceFn = Callable[[FloatArray], FloatArray]
