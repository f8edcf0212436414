"""The single-autopilot guard's rule (fleet.safety.single_autopilot) on synthetic telemetry: the
vectorised step count against its one-step-at-a-time reference (hypothesis); one autopilot's
reports (GPS noise, an estimator reset, a reboot, a GPS gap, a reordered datagram, jittered
heartbeats) never flag it; two autopilots interleaved on one link (another place, or another
boot clock) always do; the exception's fields and message."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.errors import DuplicateAutopilot, PreflightFailed
from fleet.link import Report, ReportWatch
from fleet.params import FlightTolerances
from fleet.safety import (
    WatchMargin,
    evidence_of,
    impossible_steps,
    last_clean_report,
    read_watch,
    reference_impossible_steps,
)
from planner.frames import enu_to_geodetic
from planner.params import GeoOrigin

TOL = FlightTolerances()
HOME = GeoOrigin(lat=47.397742, lon=8.545594, alt=489.4)
WINDOW_S = TOL.single_autopilot_window_s


def _autopilot(rng: np.random.Generator, boot0_s: float, home_enu: np.ndarray, rate_hz: float,
               t0_s: float, span_s: float, noise_m: float) -> list[tuple[float, float, np.ndarray]]:
    """One autopilot's reports on the ground: (arrival s, boot s, ENU m), GPS noise as a random
    walk of ``noise_m`` steps, sent every 1/rate_hz from t0_s (its boot clock boot0_s then)."""
    n = int(span_s * rate_hz)
    t = t0_s + np.arange(n) / rate_hz
    walk = np.cumsum(rng.normal(0.0, noise_m, (n, 3)), axis=0) * 0.1
    return [(float(t[i]), float(boot0_s + t[i] - t0_s), home_enu + walk[i]) for i in range(n)]


def _watch(stamped: list[tuple[float, float, np.ndarray]], heartbeats: list[float],
           attitude: list[tuple[float, float]] | None = None) -> ReportWatch:
    """A watch fed with what one link heard, in arrival order."""
    w = ReportWatch()
    w.start(0.0)
    for t, boot, enu in sorted(stamped, key=lambda r: r[0]):
        g = enu_to_geodetic(enu, HOME)
        w.add_report("GLOBAL_POSITION_INT", Report(t, boot, (float(g[0]), float(g[1]),
                                                                float(g[2]))))
    for t, boot in sorted(attitude or [], key=lambda r: r[0]):
        w.add_report("ATTITUDE", Report(t, boot))
    for t in sorted(heartbeats):
        w.add_heartbeat(t)
    return w


def _heartbeats(rng: np.random.Generator, t0_s: float, span_s: float,
                jitter_s: float = 0.05) -> list[float]:
    """PX4's 1 Hz heartbeat (~1.01 s apart), arrivals jittered by ``jitter_s``."""
    n = int(span_s / 1.01) + 1
    return [t0_s + 1.01 * k + float(rng.uniform(0, jitter_s)) for k in range(n)
            if t0_s + 1.01 * k < span_s]


def _attitude(boot0_s: float, t0_s: float, span_s: float, rate_hz: float = 100.0
              ) -> list[tuple[float, float]]:
    n = int((span_s - t0_s) * rate_hz)
    return [(t0_s + k / rate_hz, boot0_s + k / rate_hz) for k in range(n)]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-30, 30), st.floats(-30, 30),
                          st.floats(-3, 3)), min_size=0, max_size=40),
       st.booleans())
def test_vectorised_count_matches_the_reference(rows: list[tuple[float, ...]],
                                                with_pos: bool) -> None:
    boot = list(np.cumsum([r[0] for r in rows])) if rows else []
    pos = [(r[1], r[2], r[3]) for r in rows] if with_pos else None
    fast = impossible_steps(np.array(boot, dtype=float), None if pos is None else
                            np.array(pos, dtype=float).reshape(-1, 3), TOL)
    ref = reference_impossible_steps([float(b) for b in boot], pos, TOL)
    assert fast[:2] == ref[:2]
    assert fast[2] == pytest.approx(ref[2])


def test_the_contract_is_checked_at_the_boundary() -> None:
    with pytest.raises(ValueError, match=r"\(n,\)"):
        impossible_steps(np.zeros((3, 2)), None, TOL)
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        impossible_steps(np.zeros(3), np.zeros((3, 2)), TOL)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rate_hz=st.sampled_from([10.0, 30.0, 50.0]),
       noise_m=st.floats(0.0, 0.3), boot0_s=st.floats(5.0, 3600.0))
def test_one_autopilot_is_never_flagged(seed: int, rate_hz: float, noise_m: float,
                                        boot0_s: float) -> None:
    """GPS noise, an estimator reset (a 3 m step), a reboot (boot clock back to 0 once), a GPS
    gap of 1 s, one reordered datagram and a late heartbeat: nothing flags one autopilot."""
    rng = np.random.default_rng(seed)
    span_s = WINDOW_S + 1.0
    reps = _autopilot(rng, boot0_s, np.zeros(3), rate_hz, 0.0, span_s, noise_m)
    n = len(reps)
    reps = [(t, b, p + (np.array([3.0, 0, 0]) if i > n // 3 else 0)) for i, (t, b, p)
            in enumerate(reps)]  # estimator reset
    k = 2 * n // 3
    reps = reps[:k] + [(t, b - reps[k][1], p) for t, b, p in reps[k:]]  # reboot
    reps = [r for r in reps if not 1.0 <= r[0] < 2.0]  # GPS gap
    if len(reps) > 6:  # one reordered datagram (arrival times swapped)
        (t1, b1, p1), (t2, b2, p2) = reps[4], reps[5]
        reps[4], reps[5] = (t1, b2, p2), (t2, b1, p1)
    hbs = _heartbeats(rng, 0.0, span_s, jitter_s=0.9)
    att = _attitude(boot0_s, 0.0, span_s)
    w = _watch(reps, hbs, att)
    assert evidence_of(w, 1, span_s, TOL) is None


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rate_hz=st.sampled_from([10.0, 50.0]),
       east_m=st.floats(3.0, 500.0), phase_s=st.floats(0.0, 0.1),
       boot_offset_s=st.floats(-0.004, 0.004))
def test_two_autopilots_at_two_places_are_flagged(seed: int, rate_hz: float, east_m: float,
                                                  phase_s: float, boot_offset_s: float) -> None:
    """Boot clocks alike (within 4 ms: the simulator's twin at AT = 0), homes 3-500 m apart:
    the positions jump at every interleaved step."""
    rng = np.random.default_rng(seed)
    a = _autopilot(rng, 100.0, np.zeros(3), rate_hz, 0.0, WINDOW_S, 0.1)
    b = _autopilot(rng, 100.0 + phase_s + boot_offset_s, np.array([east_m, 0, 0]), rate_hz,
                   phase_s, WINDOW_S, 0.1)
    ev = evidence_of(_watch(a + b, _heartbeats(rng, 0.0, WINDOW_S)), 7, WINDOW_S, TOL)
    assert ev is not None and ev.system_id == 7
    pos = next(s for s in ev.streams if s.stream == "GLOBAL_POSITION_INT")
    assert pos.jumps + pos.clock_back >= TOL.single_autopilot_min_steps
    assert pos.max_jump_m == pytest.approx(east_m, abs=2.0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), boot_offset_s=st.floats(0.02, 3000.0),
       sign=st.sampled_from([-1.0, 1.0]), phase_s=st.floats(0.0, 0.01))
def test_two_autopilots_at_one_place_on_two_clocks_are_flagged(
        seed: int, boot_offset_s: float, sign: float, phase_s: float) -> None:
    """The same place (a second autopilot beside the first, or a bench one without GPS: only
    ATTITUDE), boot clocks 20 ms to 50 min apart: ATTITUDE's clock goes back at every other
    interleaved step."""
    rng = np.random.default_rng(seed)
    att = _attitude(1000.0, 0.0, WINDOW_S) + _attitude(1000.0 + sign * boot_offset_s, phase_s,
                                                       WINDOW_S)
    ev = evidence_of(_watch([], _heartbeats(rng, 0.0, WINDOW_S), att), 1, WINDOW_S, TOL)
    assert ev is not None
    att_steps = next(s for s in ev.streams if s.stream == "ATTITUDE")
    assert att_steps.clock_back >= TOL.single_autopilot_min_fraction * att_steps.reports


def test_twice_the_heartbeat_rate_over_a_long_recording_is_flagged() -> None:
    """Two autopilots at one place, boot clocks alike, no stamped stream told them apart: the
    heartbeat count over a 12 s recording (the health wait) does."""
    rng = np.random.default_rng(1)
    span_s = 12.0
    hbs = _heartbeats(rng, 0.0, span_s) + _heartbeats(rng, 0.5, span_s)
    ev = evidence_of(_watch([], hbs), 1, span_s, TOL)
    assert ev is not None and ev.heartbeats > ev.heartbeats_max
    assert evidence_of(_watch([], _heartbeats(rng, 0.0, span_s, 0.9)), 1, span_s, TOL) is None


def test_the_error_names_the_vehicle_and_the_evidence() -> None:
    rng = np.random.default_rng(2)
    a = _autopilot(rng, 100.0, np.zeros(3), 10.0, 0.0, WINDOW_S, 0.1)
    b = _autopilot(rng, 40.0, np.array([30.0, 0, 0]), 10.0, 0.05, WINDOW_S, 0.1)
    ev = evidence_of(_watch(a + b, []), 2, WINDOW_S, TOL)
    assert ev is not None
    err = DuplicateAutopilot({"uav2": ev}, {"uav3": ["battery 20 % below 30 %"]})
    assert isinstance(err, PreflightFailed)
    assert err.vehicle_id == "uav2" and err.vehicle_ids == ["uav2"]
    assert err.evidence["uav2"] is ev
    assert err.failures["uav3"] == ["battery 20 % below 30 %"]
    assert "system id 2" in str(err) and "GLOBAL_POSITION_INT" in str(err)
    assert err.failures["uav2"][0] == ev.describe()


def test_in_flight_reading_sees_only_its_window() -> None:
    """The in-flight watch reads the last ``single_autopilot_flight_window_s``: a twin's burst
    that ended longer ago than that no longer flags the link (it flagged it while in the window;
    the watch acts then), while the whole recording still does; a twin now does."""
    rng = np.random.default_rng(3)
    win_s = TOL.single_autopilot_flight_window_s
    ours = _autopilot(rng, 100.0, np.zeros(3), 10.0, 0.0, 40.0, 0.05)
    twin = _autopilot(rng, 5.0, np.array([25.0, 0.0, 0.0]), 10.0, 2.0, 4.0, 0.05)  # t 2..6 s
    w = _watch(ours + twin, _heartbeats(rng, 0.0, 40.0))
    assert evidence_of(w, 2, 6.0, TOL, win_s) is not None
    assert evidence_of(w, 2, 40.0, TOL, win_s) is None
    assert evidence_of(w, 2, 40.0, TOL) is not None
    late = _autopilot(rng, 5.0, np.array([25.0, 0.0, 0.0]), 10.0, 38.0, 2.0, 0.05)
    assert evidence_of(_watch(ours + late, _heartbeats(rng, 0.0, 40.0)), 2, 40.0, TOL,
                       win_s) is not None


def test_last_clean_report_is_the_last_one_before_the_first_impossible_step() -> None:
    """What the in-flight watch takes as the vehicle's own position when its stream had already
    stopped: the last report before the twin's first one."""
    rng = np.random.default_rng(4)
    ours = _autopilot(rng, 100.0, np.zeros(3), 10.0, 0.0, 6.0, 0.05)
    twin = _autopilot(rng, 5.0, np.array([25.0, 0.0, 0.0]), 10.0, 3.05, 3.0, 0.05)
    reps = _watch(ours + twin, []).reports("GLOBAL_POSITION_INT")
    clean = last_clean_report(reps, TOL)
    assert clean is not None and clean.t_s == pytest.approx(3.0)  # ours, just before 3.05 s
    assert last_clean_report(_watch(ours, []).reports("GLOBAL_POSITION_INT"), TOL) is None


def test_watch_margin_keeps_the_closest_reading() -> None:
    """``WatchMargin``: the most impossible steps of one reading with that reading's threshold,
    and the heartbeats of the reading with the most for its bound."""
    rng = np.random.default_rng(5)
    ours = _autopilot(rng, 100.0, np.zeros(3), 10.0, 0.0, 20.0, 0.05)
    hb = _heartbeats(rng, 0.0, 20.0)
    margin = WatchMargin()
    for now_s in (1.0, 10.0, 20.0):  # what had arrived by then
        w = _watch([r for r in ours if r[0] <= now_s], [t for t in hb if t <= now_s])
        ev, flagged = read_watch(w, 1, now_s, TOL, TOL.single_autopilot_flight_window_s)
        assert not flagged
        margin.add(ev, TOL)
    assert margin.reads == 3 and margin.most_steps == 0
    assert margin.threshold_then == pytest.approx(TOL.single_autopilot_min_steps)
    assert 9 <= margin.most_heartbeats <= 11 and margin.heartbeats_max_then == pytest.approx(17.0)
