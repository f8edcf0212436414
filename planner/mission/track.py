"""One vehicle's growing plan inside planner.mission.outer_loop: segments, heading row, captures.

Heading (yaw row). Every portion of the trajectory brings its own yaw polynomials, so that the
heading is C2 and within the yaw-rate limit by construction:

- a minimum-jerk refit (planner.traj.trajectory.min_jerk_through with the captures' headings as yaw
  knots) keeps the yaw row that its time allocation checked against the yaw-rate limit; it starts
  from the track's current heading at zero yaw rate and ends at zero yaw rate and acceleration;
- a search step ending at a capture turns rest-to-rest (``y0 + d (10 s^3 - 15 s^4 + 6 s^5)``,
  peak rate 1.875 d / T; the search only offers headings with d <= yaw_rate_fraction (0.5) *
  rate * T, so the peak stays below the limit);
- any other segment (transit, braking, return legs) holds the heading.

Before the first capture the heading is that of the first capture (fixed when it is added), so
the vehicle never has to turn before its first photo. The row is unwrapped (continuous);
captures store the heading wrapped to [-pi, pi).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from planner.arrays import FloatArray
from planner.frames import wrap_angle_rad
from planner.params import PlannerParams, VehicleLimits
from planner.search.kernels import Timeline, stop_segments
from planner.search.search_types import StartState
from planner.traj.trajectory import PiecewiseQuintic, normalised_energy
from planner.traj.trajectory import hold as hold_at


def turn_coeffs(y0: float, dyaw: float, T_s: float) -> FloatArray:
    """Rest-to-rest heading change dyaw over T_s: (6,) coefficients."""
    c = np.zeros(6)
    c[0] = y0
    c[3], c[4], c[5] = 10 * dyaw / T_s**3, -15 * dyaw / T_s**4, 6 * dyaw / T_s**5
    return c


@dataclass
class Track:
    """One vehicle's plan while it grows (see the module docstring)."""

    vid: str
    launch: FloatArray
    start: FloatArray
    t0: list[float] = field(default_factory=list)
    T: list[float] = field(default_factory=list)
    coeffs: list[FloatArray] = field(default_factory=list)
    yaw_rows: list[FloatArray | None] = field(default_factory=list)  # None: hold the heading
    captures: list[tuple[float, FloatArray, float, float]] = field(default_factory=list)
    pos: FloatArray = field(default_factory=lambda: np.zeros(3))
    vel: FloatArray = field(default_factory=lambda: np.zeros(3))
    t_end: float = 0.0
    yaw: float | None = None  # heading of the last capture (wrapped), None before the first
    yaw_cont: float | None = None  # the yaw row's value at the end (unwrapped)
    # the last photo before the track's first segment (a re-plan's flown or kept part, which
    # is not in ``captures``): the camera's interval counts from it too (None: no such photo)
    t_prior_capture_s: float | None = None
    # ``energy``'s last value and what it was computed from (the segments' version, which
    # ``add`` and ``truncate`` advance, and the limits): the outer loop asks after every search
    # for every vehicle, of which one has changed
    _version: int = field(default=0, init=False, repr=False, compare=False)
    _energy_memo: tuple[int, object, float] | None = field(default=None, init=False, repr=False,
                                                           compare=False)
    # ``timeline``'s last value and its key (version, limits, t_end, pos and vel bytes)
    _timeline_memo: tuple[tuple[object, ...], Timeline] | None = field(
        default=None, init=False, repr=False, compare=False)

    def timeline(self, limits: VehicleLimits | None = None) -> Timeline:
        """``reference_timeline``'s Timeline, the same object again while nothing it is made of
        changed (the segments' version, which ``add`` and ``truncate`` advance, the end state,
        which ``_routes`` also sets directly, and the limits): each search asks for every other
        vehicle's, of which one has changed since the last, and a Timeline keeps its segment
        boxes (``Timeline.segment_boxes``). Readers must not modify it (none does)."""
        key = (self._version, limits, self.t_end, self.pos.tobytes(), self.vel.tobytes())
        memo = self._timeline_memo
        if memo is not None and memo[0][0] == key[0] and memo[0][1] is limits \
                and memo[0][2:] == key[2:]:
            return memo[1]
        value = self.reference_timeline(limits)
        self._timeline_memo = (key, value)
        return value

    def reference_timeline(self, limits: VehicleLimits | None = None) -> Timeline:
        """The xyz trajectory for other vehicles' separation checks; with ``limits``, a moving
        end is followed by its braking leg (search_support.stop_segments), so the others keep
        clear of where this vehicle would stop and hover if its next search fails (computed
        afresh)."""
        if not self.T:
            return Timeline(np.zeros(0), np.zeros(0), np.zeros((0, 3, 6)))
        t0, T, co = list(self.t0), list(self.T), list(self.coeffs)
        if limits is not None and float(np.linalg.norm(self.vel)) > 1e-6:
            sc, sT = stop_segments(self.pos[None, :], self.vel[None, :], limits)
            t0.append(self.t_end)
            T.append(float(sT[0]))
            co.append(sc[0])
        return Timeline(np.asarray(t0), np.asarray(T), np.asarray(co))

    def photo_times_s(self) -> list[float]:
        """Every photo time the camera's interval is counted from, in time order: the photo
        before the track (``t_prior_capture_s``) and the track's captures."""
        prior = [] if self.t_prior_capture_s is None else [float(self.t_prior_capture_s)]
        return prior + [float(c[0]) for c in self.captures]

    def state(self) -> StartState:
        return StartState(self.pos.copy(), self.vel.copy(), np.zeros(3), self.t_end, self.yaw)

    def n_segments(self) -> int:
        return len(self.T)

    def truncate(self, n: int, pos: FloatArray, vel: FloatArray, t_end: float) -> None:
        """Drop segments after the first n (undo of rejected legs; never across captures)."""
        del self.t0[n:], self.T[n:], self.coeffs[n:], self.yaw_rows[n:]
        self._version += 1
        self.pos, self.vel, self.t_end = pos, vel, t_end

    def add(self, coeffs: FloatArray, T_s: float, end_pos: FloatArray, end_vel: FloatArray,
            capture: tuple[float, float] | None = None, yaw_row: FloatArray | None = None,
            turn: bool = False, photo: bool = True) -> None:
        """Append one xyz segment (3, 6). capture: (yaw, pitch) of a viewpoint at its end, a
        photo unless ``photo`` is False (planner.recon.capture_gain: the heading still turns to it,
        so
        the next viewpoint's turn stays within the yaw-rate limit). yaw_row: the segment's own
        heading polynomial (6,) (a refit's); else ``turn`` makes a rest-to-rest turn to the
        capture's heading, and otherwise the heading is held."""
        if capture is not None and self.yaw_cont is None:
            self.yaw_cont = float(capture[0])
        if yaw_row is None and turn and capture is not None and self.yaw_cont is not None:
            d = float(wrap_angle_rad(capture[0] - self.yaw_cont))
            yaw_row = turn_coeffs(self.yaw_cont, d, float(T_s))
        self._version += 1
        self.t0.append(self.t_end)
        self.T.append(float(T_s))
        self.coeffs.append(np.asarray(coeffs, dtype=np.float64))
        self.yaw_rows.append(None if yaw_row is None else np.asarray(yaw_row, dtype=np.float64))
        self.t_end += float(T_s)
        self.pos, self.vel = np.asarray(end_pos, float), np.asarray(end_vel, float)
        if yaw_row is not None:
            self.yaw_cont = float(np.polynomial.polynomial.polyval(float(T_s), yaw_row))
        if capture is not None:
            y = float(wrap_angle_rad(self.yaw_cont if self.yaw_cont is not None else capture[0]))
            if photo:
                self.captures.append((self.t_end, self.pos.copy(), y, float(capture[1])))
            self.yaw = float(capture[0])

    def insert_capture(self, t_s: float, pos: FloatArray, yaw_rad: float,
                       pitch_rad: float) -> None:
        """A capture inside an existing segment (planner.traj.refit.mid_captures), in time order."""
        cap = (float(t_s), np.asarray(pos, dtype=np.float64).copy(),
               float(wrap_angle_rad(yaw_rad)), float(pitch_rad))
        bisect.insort_right(self.captures, cap, key=lambda c: c[0])

    def trajectory(self) -> PiecewiseQuintic:
        """The xyz segments with the heading row (see the module docstring). A vehicle that got
        nothing to do hovers at its start point for 1 s."""
        if not self.T:
            return hold_at(self.start, 0.0, 1.0)
        c = np.zeros((len(self.T), 4, 6))
        c[:, :3, :] = np.asarray(self.coeffs)
        hold = next((float(r[0]) for r in self.yaw_rows if r is not None), None)
        if hold is None:
            hold = self.captures[0][2] if self.captures else 0.0
        for k, row in enumerate(self.yaw_rows):
            if row is None:
                c[k, 3, 0] = hold
            else:
                c[k, 3, :] = row
                hold = float(np.polynomial.polynomial.polyval(self.T[k], row))
        return PiecewiseQuintic(self.t0, self.T, c)

    def energy(self, params: PlannerParams) -> float:
        """J / J_ref of the xyz segments (``reference_energy``'s value, remembered until the
        segments change through ``add`` or ``truncate``)."""
        memo = self._energy_memo
        if memo is not None and memo[0] == self._version and memo[1] is params.limits:
            return memo[2]
        value = self.reference_energy(params)
        self._energy_memo = (self._version, params.limits, value)
        return value

    def reference_energy(self, params: PlannerParams) -> float:
        """``energy`` computed afresh."""
        if not self.T:
            return 0.0
        c = np.zeros((len(self.T), 4, 6))
        c[:, :3, :] = np.asarray(self.coeffs)
        return normalised_energy(PiecewiseQuintic(self.t0, self.T, c), params.limits)


__all__ = ["Track", "turn_coeffs"]
