"""The setpoints' slow outer loop (fleet.stream.setpoint_correction, fleet.mission.
tracking_correction) and the closest-approach virtual capture (fleet.mission.capture_closest):
the integrator on its own (bounded, leaks, fades, resets), and flights in virtual time on the
simulated fleet with an injected steady wind its velocity loop does not integrate away (a
constant tracking bias), with and without them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.mission import capture_window_tau
from fleet.stream import ClockState, Setpoint, TrackingCorrection

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, synthetic_plan, tolerances
from vt_helpers import VT_SIM, VtFlight

#: a steady wind (acceleration, NED) and no velocity integrator: PX4's loop without its I term
#: leaves a constant position error behind the wind, which the correction must remove
BIASED = VT_SIM.model_copy(update={"wind_mean_ned_mps2": (0.6, -0.4, 0.0), "vel_i_xy": 0.0,
                                   "gust_std_mps2": 0.0})


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50),
                          st.floats(0.0, 1.0)), min_size=1, max_size=40),
       st.floats(0.0, 2.0), st.floats(0.0, 2.0), st.floats(0.0, 1.0))
def test_the_correction_never_exceeds_its_bound(steps: list[tuple[float, float, float, float]],
                                                gain: float, max_m: float, p: float) -> None:
    c = TrackingCorrection(gain, max_m, leak_s=20.0, release_s=1.0, p_gain=p)
    t = 0.0
    for x, y, z, dt in steps:
        t += dt
        out = c.update(t, np.array([x, y, z]))
        assert float(np.linalg.norm(out)) <= max_m + 1e-12


def test_the_correction_integrates_leaks_fades_and_resets() -> None:
    c = TrackingCorrection(0.5, 0.5, leak_s=10.0, release_s=1.0)
    c.update(0.0, np.array([0.2, 0.0, 0.0]))  # the first update only starts the integration
    assert not np.any(c.offset_enu)
    c.update(0.1, np.array([0.2, 0.0, 0.0]))
    assert c.offset_enu == pytest.approx([0.5 * 0.1 * 0.2, 0.0, 0.0])
    for k in range(2, 200):  # a constant error: up to the bound, along the error
        c.update(0.1 * k, np.array([0.2, 0.0, 0.0]))
    assert c.offset_enu == pytest.approx([0.5, 0.0, 0.0])
    before = c.offset_enu.copy()
    c.update(20.0, None)  # no fresh sample: leak only (dt / leak_s = 1 %)
    assert c.offset_enu == pytest.approx(before * 0.99)
    c.update(30.0, np.zeros(3))  # a gap longer than MAX_STEP_S counts as MAX_STEP_S
    assert np.linalg.norm(c.offset_enu) > 0.4
    c.release(30.5)  # faded with release_s (over MAX_STEP_S again)
    assert c.offset_enu == pytest.approx(before * 0.99 * (1 - 0.25 / 10.0) * np.exp(-0.25))
    c.reset()
    assert not np.any(c.offset_enu) and c.resets == 1
    with pytest.raises(ValueError):
        TrackingCorrection(0.3, 0.5, leak_s=0.0, release_s=1.0)


def _fly_biased(**tol: object) -> tuple[VtFlight, list[float]]:
    f = VtFlight(synthetic_plan(1, n_captures=6, side_m=20.0), tol=tolerances(**tol),
                 sim_params=BIASED, fleet=fleet_for(1, 0, has_camera=False))
    norms: list[float] = []

    async def spy_on_setpoints(fl: VtFlight, task: object) -> None:
        gen = fl.m.runs["uav1"].gen
        real = gen.at

        def spy(state: ClockState) -> Setpoint:  # every plan setpoint's correction, as sent
            if gen.correction is not None:
                norms.append(float(np.linalg.norm(gen.correction.offset_enu)))
            return real(state)
        gen.at = spy  # type: ignore[method-assign]
    res = f.fly(spy_on_setpoints)
    assert res.success and res.captures_taken == 6
    return f, norms


def test_the_correction_removes_a_constant_bias_bounded_and_is_reset_after_landing() -> None:
    """One flight without, one with the correction and the closest-approach captures (the
    captures do not change the flight; their own check: ``_check_closest``)."""
    off, none = _fly_biased()
    on, norms = _fly_biased(tracking_correction=True, tracking_correction_max_m=0.5,
                            tracking_correction_gain_per_s=0.6, tracking_correction_p=0.4,
                            virtual_capture_window_s=0.5)
    rms_off = off.m.runs["uav1"].tracking.rms_m
    rms_on = on.m.runs["uav1"].tracking.rms_m
    assert not none  # off: no correction ever made
    assert rms_on < 0.6 * rms_off, (rms_on, rms_off)
    at_plan = [r["planned_time_error_m"] for r in on.m.captures.manifest]
    assert float(np.percentile(at_plan, 95)) < off.m.captures.error_p95_m()
    assert max(norms) <= 0.5 + 1e-12 and max(norms) > 0.2  # it worked, within its bound
    corr = on.m.runs["uav1"].gen.correction
    assert corr is not None and not np.any(corr.offset_enu)  # landed: reset
    _check_closest(on)


def _check_closest(f: VtFlight) -> None:
    """Closest-approach captures: within their window, the camera interval kept, never
    farther from the viewpoint than the pose at the planned time, nearer on the whole."""
    rows = f.m.captures.manifest
    moved = 0
    prev: float | None = None
    for r in rows:
        dt = r["mission_time_s"] - r["planned_time_s"]
        assert -0.5 - 1e-6 <= dt <= 0.5 + 1e-6
        if prev is not None:
            assert r["mission_time_s"] - prev >= f.m.tol.camera_min_interval_s - 1e-6
        prev = r["mission_time_s"]
        assert r["position_error_m"] <= r["planned_time_error_m"] + 1e-9
        moved += abs(dt) > 0.02
    assert moved >= 1  # it did choose other times, and nearer ones
    assert sum(r["position_error_m"] for r in rows) < sum(r["planned_time_error_m"] for r in rows)


def test_a_pause_fades_the_correction() -> None:
    f = VtFlight(synthetic_plan(1, n_captures=3, side_m=20.0),
                 tol=tolerances(tracking_correction=True), sim_params=BIASED,
                 fleet=fleet_for(1, 0, has_camera=False))
    seen: dict[str, float] = {}

    async def scenario(fl: VtFlight, task: object) -> None:
        await fl.until(lambda: fl.m.mission_time_s > 12.0, "12 s of mission time")
        corr = fl.m.runs["uav1"].gen.correction
        assert corr is not None
        seen["flying"] = float(np.linalg.norm(corr.offset_enu))
        fl.m.pause("test")
        await fl.until(lambda: fl.m.clock.stopped, "the clock stopped")
        # release_s 1 s: under 5 % within 5 virtual seconds of the stop, still stopped
        await fl.until(lambda: float(np.linalg.norm(corr.offset_enu)) < 0.05 * seen["flying"],
                       "the correction faded", 5.0)
        seen["paused"] = float(np.linalg.norm(corr.offset_enu))
        assert fl.m.clock.stopped
        fl.m.resume()
    res = f.fly(scenario)
    assert res.success
    assert seen["flying"] > 0.1 and seen["paused"] < 0.05 * seen["flying"], seen


def test_the_capture_window_keeps_the_camera_interval() -> None:
    assert capture_window_tau(10.0, 0.5, None, None, 2.0) == (9.5, 10.5)
    assert capture_window_tau(10.0, 0.5, 8.2, 11.9, 2.0) is None  # empty: the planned time
    assert capture_window_tau(10.0, 0.5, 8.2, 12.4, 2.0) == (10.2, pytest.approx(10.4))
    assert capture_window_tau(10.0, 0.0, None, None, 2.0) is None
