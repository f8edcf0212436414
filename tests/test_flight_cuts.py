"""Flights cut after the pruning (``search.cut_flights``; planner.mission.flight_cuts; issue 13
part 2, h-short13).

- ``shift_poly`` is the same polynomial from a later origin;
- in a planned mission (split pass on), the cut plan flies no vehicle longer and at least one
  shorter, keeps every photo (same pose, position on the trajectory at its new time, in the
  same order, the camera's interval), passes the validity check and the search's safety test
  against the other vehicles, and reports the seconds it saved;
- a cut does not go through a building: around a box, the pass with the real clearance keeps
  d_clear, the same pass with a blind clearance field cuts through the box (so it is the
  safety test that keeps it out).
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
import pytest
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.io import Capture
from planner.mission import cut_flights, min_clearance, plan_mission, shift_poly
from planner.params import PlannerParams
from planner.search import Keepout, SafetyChecker, Timeline
from planner.traj import PiecewiseQuintic, min_jerk_through, reference_jerk_energy
from planner.yardstick import check_plan

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _params(**search: object) -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={"allocation": p.allocation.model_copy(update={"iterations": 30}),
                                "search": p.search.model_copy(update=search)})


def test_shift_poly_is_the_same_polynomial_from_a_later_origin() -> None:
    rng = np.random.default_rng(3)
    c = rng.normal(size=(4, 6))
    tau0, u = 0.7, np.linspace(0.0, 2.0, 9)
    shifted = shift_poly(c, tau0)
    for r in range(4):
        want = np.polynomial.polynomial.polyval(tau0 + u, c[r])
        np.testing.assert_allclose(np.polynomial.polynomial.polyval(u, shifted[r]), want,
                                   rtol=1e-12, atol=1e-12)


def test_a_cut_mission_is_shorter_keeps_its_photos_and_is_valid() -> None:
    split = {"prune_split_pass": True, "prune_split_target": 0.6}
    base, cut = _params(**split), _params(**split, cut_flights=True)
    plan_b, plan_c = (plan_mission(_scene(), q, 2, LAUNCH, 4) for q in (base, cut))
    assert "flight_cuts" not in plan_b.metrics
    rep = plan_c.metrics["flight_cuts"]
    saved = []
    for a, b in zip(plan_b.vehicles, plan_c.vehicles, strict=True):
        da, db = a.trajectory.duration_s, b.trajectory.duration_s
        assert db <= da + 1e-9
        saved.append(da - db)
        assert len(a.captures) == len(b.captures) > 0
        ca, cb = (sorted(v.captures, key=lambda c: c.t_s) for v in (a, b))
        for x, y in zip(ca, cb, strict=True):  # the same photos, in the same order
            np.testing.assert_array_equal(np.asarray(x.pos_enu), np.asarray(y.pos_enu))
            assert (x.yaw_rad, x.gimbal_pitch_rad) == (y.yaw_rad, y.gimbal_pitch_rad)
            assert y.t_s <= x.t_s + 1e-9
            assert np.linalg.norm(b.trajectory.position(y.t_s) - y.pos_enu) < 1e-6
            dyaw = (float(b.trajectory.yaw(y.t_s)) - y.yaw_rad + math.pi) % (2 * math.pi)
            assert abs(dyaw - math.pi) < 1e-6
        t = np.array([c.t_s for c in cb])
        assert np.all(np.diff(t) >= cut.search.min_capture_interval_s - 1e-6)
    assert max(saved) > 1.0  # it cut something
    assert rep["saved_s"] == pytest.approx([round(s, 3) for s in saved], abs=2e-3)
    assert sum(rep["cuts"]) > 0 and not rep["kept_uncut"]
    assert plan_c.metrics["coverage"] == pytest.approx(plan_b.metrics["coverage"], abs=1e-12)
    prep = mission_prep.prepare(_scene(), cut)
    assert check_plan(plan_c, cut, prep.space.clearance_m, prep.space.error_bound_m) == []
    safety = SafetyChecker(prep.space.clearance_m, float(prep.space.error_bound_m), cut)
    vs = plan_c.vehicles
    kos = [Keepout.launch_column(v.launch_enu, v.trajectory.position(0.0)) for v in vs]
    for i, v in enumerate(vs):  # the search's own test, against the others' final flights
        tr = v.trajectory
        others = [Timeline(np.asarray(o.trajectory.t0_s), np.asarray(o.trajectory.T_s),
                           np.asarray(o.trajectory.coeffs)[:, :3, :])
                  for j, o in enumerate(vs) if j != i]
        ok = safety.check(np.asarray(tr.coeffs)[:, :3, :], np.asarray(tr.T_s),
                          np.asarray(tr.t0_s), others, [k for j, k in enumerate(kos) if j != i])
        assert ok[0].all()


def _around_the_box() -> tuple[PiecewiseQuintic, list[Capture]]:
    """A flight from west of the box to east of it round its south side, photos at both
    sides: the straight line between the photos goes through the box."""
    pts = np.array([[-20.0, 0.0, 6.0], [-14.0, 0.0, 6.0], [-11.0, -11.0, 6.0],
                    [0.0, -12.0, 6.0], [11.0, -11.0, 6.0], [14.0, 0.0, 6.0], [20.0, 0.0, 6.0]])
    yaw = np.array([math.pi / 2] * 7)
    tr = min_jerk_through(pts, None, limits=PlannerParams().limits, yaw_rad=yaw)
    kt = tr.knot_times_s()
    caps = [Capture(float(kt[k]), tr.position(kt[k]), float(tr.yaw(kt[k])), -0.3)
            for k in (1, 5)]
    return tr, caps


def test_a_cut_keeps_out_of_the_building() -> None:
    p = _params()
    space = mission_prep.safe_space(_scene(), p)
    tr, caps = _around_the_box()
    err = float(space.error_bound_m)
    assert min_clearance(tr, space.clearance_m, err)[0] >= p.safety.d_clear_m
    real = SafetyChecker(space.clearance_m, err, p)
    blind = SafetyChecker(lambda q: np.full(len(q), 100.0), 0.0, p)
    ko = [Keepout.launch_column(np.array([-20.0, 0.0, 0.0]), tr.position(0.0))]
    (safe,), (caps_s,), _ = cut_flights([tr], [caps], ko, p, real)
    (thru,), _, _ = cut_flights([tr], [caps], ko, p, blind)
    assert safe.duration_s <= tr.duration_s
    assert min_clearance(safe, space.clearance_m, err)[0] >= p.safety.d_clear_m
    for c in caps_s:
        assert np.linalg.norm(safe.position(c.t_s) - c.pos_enu) < 1e-6
    assert thru.duration_s < safe.duration_s  # the blind cut is shorter ...
    assert min_clearance(thru, space.clearance_m, err)[0] < p.safety.d_clear_m  # ... inside


def test_priced_cuts_trade_time_for_jerk_energy() -> None:
    """``cut_price_time``: the cuts flown slower where J + rho T falls: lower J, a longer
    flight, still no longer than the uncut one, the photos at their poses."""
    p = _params(time_price_jref_per_s=0.1)
    q = _params(time_price_jref_per_s=0.1, cut_price_time=True)
    space = mission_prep.safe_space(_scene(), p)
    tr, caps = _around_the_box()
    safety = SafetyChecker(space.clearance_m, float(space.error_bound_m), p)
    ko = [Keepout.launch_column(np.array([-20.0, 0.0, 0.0]), tr.position(0.0))]
    (fast,), _, _ = cut_flights([tr], [caps], ko, p, safety)
    (slow,), (caps_s,), _ = cut_flights([tr], [caps], ko, q, safety)
    assert fast.duration_s < slow.duration_s <= tr.duration_s
    assert slow.jerk_energy() < fast.jerk_energy()
    rho = 0.1 * reference_jerk_energy(p.limits)
    assert (slow.jerk_energy() + rho * slow.duration_s
            < fast.jerk_energy() + rho * fast.duration_s)
    assert not slow.check_limits(p.limits)
    for c in caps_s:
        assert np.linalg.norm(slow.position(c.t_s) - c.pos_enu) < 1e-6


class _LineCutter:
    """A stand-in for cut_pieces.Cutter: breakpoints every 10 s, cut k replaces piece k
    (k -> k+1) by a shorter one saving ``saving_s[k]``; coeffs[:, 0, 0] names the piece."""

    def __init__(self, saving_s: list[float]) -> None:
        self.bp = np.arange(len(saving_s) + 1) * 10.0
        self.cands = [(k, k + 1, np.zeros((4, 6)), 10.0 - s) for k, s in enumerate(saving_s)]

    def assemble(self, cuts: list[Any]) -> tuple[PiecewiseQuintic, np.ndarray]:
        by = {c[0]: c[3] for c in cuts}
        T = np.array([by.get(k, 10.0) for k in range(len(self.bp) - 1)])
        t = np.concatenate([[0.0], np.cumsum(T)])
        c = np.zeros((len(T), 4, 6))
        c[:, 0, 0] = np.arange(len(T))
        return PiecewiseQuintic(t[:-1], T, c), t


class _ConflictAt:
    """A stand-in for SafetyChecker: piece ``piece`` is refused when it starts in
    [t_lo, t_hi) (another vehicle passes there then), every other piece passes."""

    def __init__(self, piece: int, t_lo: float, t_hi: float) -> None:
        self.piece, self.t_lo, self.t_hi = piece, t_lo, t_hi

    def check(self, coeffs: np.ndarray, T_s: np.ndarray, t0_s: np.ndarray, *_: object
              ) -> tuple[np.ndarray]:
        hit = (coeffs[:, 0, 0] == self.piece) & (t0_s >= self.t_lo) & (t0_s < self.t_hi)
        return (~hit,)


def test_one_conflict_costs_one_cut_where_one_suffices() -> None:
    """Cuts 0-4 save 8, 1, 1, 1, 1 s, so piece 5 starts at 38 s, in another vehicle's way
    until 45 s. Undoing the last cuts one after another (the old rule) needs all five (to 50
    s); undoing cut 0 alone (to 46 s) clears it: cuts 1-9 are kept, cut 0 refused."""
    from planner.mission.flight_cuts import _in_time_order

    cutter = _LineCutter([8.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0])
    safety = _ConflictAt(5, 36.0, 45.0)
    kept, refused = _in_time_order(cast(Any, cutter), cutter.cands, cast(Any, safety), [], [])
    assert [c[0] for c in kept] == list(range(1, 10))
    _, new_t = cutter.assemble(kept)
    assert not (36.0 <= new_t[5] < 45.0)
    assert refused >= 1
