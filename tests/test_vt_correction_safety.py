"""The tracking correction's safety paths (fleet.mission.tracking_correction, fleet.stream.
setpoint_correction), in virtual time on the simulated fleet (tests/vt_helpers.py) with the
steady wind of tests/test_vt_tracking_correction.py (a constant tracking bias the correction
works against) and seeded faults: a stale sample / a lost link (it decays, never grows, then
zero), a Hold and an operator's mode switch (zero whenever offboard is entered again), take-off,
the plan's end and landing (zero before the plan starts, fading at its end, zero on landing), a
pause (fading, never growing), and a vehicle carried off its path by a drift fault in gusts (an
error far larger than the bound: every setpoint sent within ``tracking_correction_max_m`` of
the plan). The re-plan splice: tests/test_vt_replan.py (the correction kept across it)."""

from __future__ import annotations

import itertools
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.sim import Px4Mode
from fleet.stream import ClockState, Setpoint, TrackingCorrection

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, synthetic_plan, tolerances
from vt_helpers import VT_SIM, VtFlight

#: the wind of tests/test_vt_tracking_correction.py: a bias the correction integrates
BIASED = VT_SIM.model_copy(update={"wind_mean_ned_mps2": (0.6, -0.4, 0.0), "vel_i_xy": 0.0,
                                   "gust_std_mps2": 0.0})
#: the deployed gains (deploy/px4-sitl.yaml); the bound raised where a test needs the integral
#: below it (a growth the bound would hide)
DEPLOYED = {"tracking_correction": True, "tracking_correction_gain_per_s": 0.6,
            "tracking_correction_p": 0.4, "tracking_correction_max_m": 0.8}
#: float slack of a norm compared with an earlier one / with the bound (m)
EPS_M = 1e-9
VID = "uav1"


@dataclass
class Sent:
    """Every plan setpoint sent to ``VID``: virtual time, its tau, the correction in it, the
    setpoint's and the plan's position there (plan ENU, m)."""

    t_s: list[float] = field(default_factory=list)
    tau_s: list[float] = field(default_factory=list)
    offset: list[np.ndarray] = field(default_factory=list)
    gap_m: list[float] = field(default_factory=list)  # |setpoint - plan| (m)

    def norms(self, since_s: float = -np.inf, until_s: float = np.inf) -> list[float]:
        return [float(np.linalg.norm(o)) for t, o in zip(self.t_s, self.offset, strict=True)
                if since_s <= t <= until_s]


def _flight(sim: object = BIASED, n_captures: int = 3, **tol: object) -> VtFlight:
    return VtFlight(synthetic_plan(1, n_captures=n_captures, side_m=20.0),
                    tol=tolerances(**{**DEPLOYED, **tol}), sim_params=sim,  # type: ignore[arg-type]
                    fleet=fleet_for(1, 0, has_camera=False))


def _spy(f: VtFlight) -> Sent:
    """Records every setpoint of the plan's generator (``SetpointGenerator.at``) as sent."""
    sent = Sent()
    gen = f.m.runs[VID].gen
    real = gen.at

    def spy(state: ClockState) -> Setpoint:
        sp = real(state)
        corr = gen.correction
        off = np.zeros(3) if corr is None else corr.offset_enu
        traj = gen.trajectory
        plan = traj.position(min(max(sp.tau_s, 0.0), traj.duration_s))
        sent.t_s.append(f.vt.now())
        sent.tau_s.append(sp.tau_s)
        sent.offset.append(off)
        sent.gap_m.append(float(np.linalg.norm(sp.pos_enu - plan)))
        return sp
    gen.at = spy  # type: ignore[method-assign]
    return sent


def _norm_now(f: VtFlight) -> float:
    gen = f.m.runs[VID].generator
    corr = None if gen is None else gen.correction
    return 0.0 if corr is None else float(np.linalg.norm(corr.offset_enu))


def _watch_norms(f: VtFlight, out: list[float], since_s: float = -np.inf) -> None:
    """The correction's length after every physics step from virtual time ``since_s`` on (the
    monitor updates it at 20 Hz)."""
    f.sim.on_step.append(lambda: out.append(_norm_now(f)) if f.vt.now() >= since_s else None)


def _non_increasing(xs: list[float]) -> bool:
    return all(b <= a + EPS_M for a, b in itertools.pairwise(xs))


def test_without_a_fresh_error_the_correction_never_grows() -> None:
    """The integral one way, the proportional part the other: a stale sample (None), a
    non-finite error and a release keep the length and decay it; never longer than before."""
    for stale in ("none", "nan", "release"):
        c = TrackingCorrection(1.0, 1.0, leak_s=20.0, release_s=1.0, p_gain=0.5)
        t = 0.0
        for _ in range(20):  # the integral: +x
            t += 0.05
            c.update(t, np.array([1.0, 0.0, 0.0]))
        t += 0.05
        before = float(np.linalg.norm(c.update(t, np.array([-1.2, 0.0, 0.0]))))  # P: -x
        first = before
        for _ in range(40):
            t += 0.05
            out = (c.release(t) if stale == "release" else
                   c.update(t, None if stale == "none" else np.array([np.nan, 0.0, 0.0])))
            now = float(np.linalg.norm(out))
            assert now <= before + EPS_M, (stale, now, before)
            before = now
        assert 0.0 < before < first, (stale, before, first)  # it did decay


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)), min_size=1,
                max_size=30),
       st.lists(st.sampled_from(("none", "nan", "release")), min_size=1, max_size=30),
       st.floats(0.0, 2.0), st.floats(0.1, 2.0), st.floats(0.0, 1.0))
def test_no_fresh_error_never_lengthens_the_correction(
        errors: list[tuple[float, float, float]], stale: list[str], gain: float, max_m: float,
        p: float) -> None:
    """Any history of errors, then any run of stale samples, non-finite errors and releases:
    the length never grows (and stays within the bound)."""
    c = TrackingCorrection(gain, max_m, leak_s=20.0, release_s=1.0, p_gain=p)
    t = 0.0
    for e in errors:
        t += 0.05
        c.update(t, np.array(e))
    before = float(np.linalg.norm(c.offset_enu))
    for kind in stale:
        t += 0.05
        out = (c.release(t) if kind == "release" else
               c.update(t, None if kind == "none" else np.array([np.nan, 0.0, 0.0])))
        now = float(np.linalg.norm(out))
        assert now <= before + EPS_M and now <= max_m + EPS_M, (kind, now, before)
        before = now


def test_a_stale_sample_and_a_lost_link_decay_the_correction_then_zero_it() -> None:
    """uav1's link dropped at mission time 8 s: its samples age past
    ``tracking_correction_max_age_s`` (not integrated: the correction only leaks, never grows)
    until the link is declared lost (``link_timeout_s``): zero from then on, and when the link
    is back and the mission resumes, it starts from zero."""
    f = _flight(tracking_correction_max_m=2.0)  # the integral well below its bound
    m = f.m
    norms: list[float] = []
    seen: dict[str, float] = {}

    async def scenario(fl: VtFlight, task: object) -> None:
        sent = _spy(fl)
        await fl.executing(8.0)
        seen["before"] = _norm_now(fl)
        t_drop = fl.vt.now()
        # the last sample (just before the drop) is fresh for max_age_s: stale from the next
        # monitor update after that on
        _watch_norms(fl, norms, t_drop + m.tol.tracking_correction_max_age_s
                     + 1.0 / m.tol.monitor_rate_hz)
        fl.vehicle(VID).link_drop(4.0)
        await fl.event("link_lost", VID)
        seen["stale_steps"] = len(norms)
        seen["at_lost"] = _norm_now(fl)
        await fl.event("link_regained", VID)
        seen["while_lost"] = max(norms[int(seen["stale_steps"]):])
        await fl.until(lambda: m.phase == "paused" and m.clock.stopped, "paused, stopped")
        t_resume = fl.vt.now()
        m.resume()
        await fl.until(lambda: m.phase == "executing" and m.clock.rate == 1.0, "resumed")
        seen["resumed_max"] = max(sent.norms(t_resume, fl.vt.now()) or [0.0])
        seen["sent_during_drop"] = len(sent.norms(t_drop, t_resume))
    res = f.fly(scenario)
    assert res.success, res
    stale = norms[:int(seen["stale_steps"])]
    assert seen["before"] > 0.1, seen  # there was a correction to decay
    assert len(stale) > 10 and _non_increasing(stale), stale  # leaked only: never grew
    assert seen["at_lost"] == 0.0 and seen["while_lost"] == 0.0, seen  # link lost: zero
    assert seen["resumed_max"] == 0.0, seen  # re-entered offboard from zero


def test_a_hold_and_an_operator_mode_switch_zero_the_correction() -> None:
    """The mission's Hold at full rate (Hold at once, no fade): zero in Hold, and every plan
    setpoint of the resume (offboard entered again, the clock ramping back) carries none; then
    an RC operator's switch to Position: zero from the moment it left offboard."""
    f = _flight()
    m = f.m
    seen: dict[str, float] = {}

    async def scenario(fl: VtFlight, task: object) -> None:
        sent = _spy(fl)
        await fl.executing(8.0)
        seen["flying"] = _norm_now(fl)
        await m.hold("operator")
        await fl.until(lambda: fl.vehicle(VID).true_state().mode is Px4Mode.LOITER, "in Hold")
        t = fl.vt.now()  # the next monitor update resets it (nothing is streamed meanwhile)
        await fl.until(lambda: fl.vt.now() > t + 2.0 / m.tol.monitor_rate_hz, "an update")
        seen["hold"] = _norm_now(fl)
        t_resume = fl.vt.now()
        m.resume()  # offboard entered again (streaming first), then the clock ramps back
        await fl.until(lambda: m.phase == "executing" and m.clock.rate == 1.0, "resumed")
        seen["reentry_max"] = max(sent.norms(t_resume, fl.vt.now()) or [np.inf])
        await fl.executing(m.mission_time_s + 3.0)
        seen["again"] = _norm_now(fl)
        fl.vehicle(VID).operator_mode("POSCTL")
        await fl.event("left_offboard", VID)  # its stream stopped; reset at the next update
        t = fl.vt.now()
        await fl.until(lambda: fl.vt.now() > t + 2.0 / m.tol.monitor_rate_hz, "an update")
        seen["switched"] = _norm_now(fl)
        await fl.until(lambda: fl.vt.now() > t + 2.0, "2 s in Position")
        seen["switched_later"] = _norm_now(fl)
        fl.vehicle(VID).operator_mode("LAND")  # the pilot lands it
        await m.land()
    res = f.fly(scenario)
    assert res.phase == "landed" and all(f.on_ground().values()), res
    assert seen["flying"] > 0.1 and seen["again"] > 0.0, seen  # it was working, both times
    assert seen["hold"] == 0.0 and seen["reentry_max"] == 0.0, seen
    assert seen["switched"] == 0.0, seen
    assert seen["switched_later"] == 0.0, seen


def test_zero_in_the_take_off_and_landing_fading_in_a_pause() -> None:
    """Take-off: no correction; the plan's first setpoint carries none; a pause (clock ramping
    down, stopped): the length never grows and fades; landing (from one monitor period after
    it began, the reset's update) and landed: zero."""
    f = _flight()
    m = f.m
    steps: list[tuple[float, str, float]] = []  # (virtual time, phase, length) per physics step
    norms: list[float] = []
    seen: dict[str, float] = {}
    sent_box: list[Sent] = []
    f.sim.on_step.append(lambda: steps.append((f.vt.now(), str(m.phase), _norm_now(f))))

    async def scenario(fl: VtFlight, task: object) -> None:
        sent_box.append(_spy(fl))
        await fl.executing(8.0)
        seen["flying"] = _norm_now(fl)
        _watch_norms(fl, norms)
        m.pause("test")
        await fl.until(lambda: m.clock.stopped, "the clock stopped")
        t = fl.vt.now()
        await fl.until(lambda: fl.vt.now() > t + 3.0, "3 s stopped")
        seen["pause_steps"] = len(norms)
        m.resume()
    res = f.fly(scenario)
    assert res.success, res
    sent = sent_box[0]
    assert not np.any(sent.offset[0])  # the plan's first setpoint: none
    takeoff = [n for _, ph, n in steps if ph == "takeoff"]
    assert len(takeoff) > 10 and max(takeoff) == 0.0, max(takeoff)
    t_land = next(t for t, ph, _ in steps if ph == "landing")
    settle_s = 2.0 / m.tol.monitor_rate_hz  # the next monitor update after the phase changed
    landing = [n for t, ph, n in steps if ph in ("landing", "landed") and t >= t_land + settle_s]
    assert len(landing) > 10 and max(landing) == 0.0, max(landing)
    paused = norms[:int(seen["pause_steps"])]
    assert seen["flying"] > 0.1 and _non_increasing(paused), paused
    assert paused[-1] < 0.05 * seen["flying"], (paused[-1], seen)


def test_an_error_far_beyond_the_bound_never_moves_a_setpoint_farther_than_it() -> None:
    """Seeded gusts and a drift fault that carries the vehicle off its path (its controller
    does not bring it back: the tracking error grows to metres): every plan setpoint sent stays
    within ``tracking_correction_max_m`` of the plan, the bound reached."""
    gusty = BIASED.model_copy(update={"gust_std_mps2": 2.0, "gust_tau_s": 0.5})
    max_m = 0.8
    f = _flight(gusty, tracking_correction_max_m=max_m)
    sent_box: list[Sent] = []
    seen: dict[str, float] = {}

    async def scenario(fl: VtFlight, task: object) -> None:
        sent_box.append(_spy(fl))
        await fl.executing(6.0)
        fl.vehicle(VID).drift((1.5, -1.0, 0.0))
        t = fl.vt.now()
        await fl.until(lambda: fl.vt.now() > t + 3.0, "3 s drifting")
        pv = fl.m.vehicles[VID].pos_vel_enu()
        assert pv is not None
        traj = fl.m.runs[VID].gen.trajectory
        seen["error_m"] = float(np.linalg.norm(
            traj.position(fl.m.mission_time_s) - pv[0]))
        fl.vehicle(VID).drift((0.0, 0.0, 0.0))
        await fl.m.land()
    res = f.fly(scenario)
    assert res.phase == "landed" and all(f.on_ground().values()), res
    sent = sent_box[0]
    assert seen["error_m"] > 3.0 * max_m, seen  # an error far beyond the bound
    assert max(sent.gap_m) <= max_m + EPS_M, max(sent.gap_m)
    assert max(sent.norms()) >= 0.99 * max_m  # the bound was reached (and held)
