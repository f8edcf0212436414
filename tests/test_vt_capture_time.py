"""Virtual captures fire at their planned time with the pose interpolated there
(fleet.mission.captures, fleet.link.pose_history), checked against the telemetry samples
themselves, in virtual time; and the two pieces on their own."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from fleet.link import PoseHistory
from fleet.mission import wall_time_of
from fleet.stream import Clock, FakeTime

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, synthetic_plan
from vt_helpers import VtFlight


def _sample(p: list[float], v: list[float]) -> Any:
    return SimpleNamespace(position=SimpleNamespace(north_m=p[0], east_m=p[1], down_m=p[2]),
                           velocity=SimpleNamespace(north_m_s=v[0], east_m_s=v[1],
                                                    down_m_s=v[2]))


def test_pose_history_interpolates_between_samples_and_extrapolates_only_a_little() -> None:
    h = PoseHistory(keep=3, max_extrapolation_s=0.1)
    assert h.at(1.0) is None
    for t, p in ((1.0, [0.0, 0.0, -5.0]), (1.1, [0.4, 0.0, -5.0]), (1.2, [0.8, 0.2, -5.0])):
        h.add(t, _sample(p, [4.0, 1.0, 0.0]))
    pv = h.at(1.15)
    assert pv is not None and np.allclose(pv[0], [0.6, 0.1, -5.0])
    pv = h.at(1.25)  # past the newest: moved on by its velocity
    assert pv is not None and np.allclose(pv[0], [1.0, 0.25, -5.0])
    assert h.at(1.31) is None and h.at(0.99) is None
    h.add(1.3, _sample([1.2, 0.4, -5.0], [4.0, 1.0, 0.0]))  # keep=3: 1.0 is gone
    assert h.at(1.05) is None and h.at(1.1) is not None


def test_wall_time_of_inverts_the_clock_through_a_pause_ramp() -> None:
    ft = FakeTime(100.0)
    c = Clock(ft, pause_decel_s=2.0)
    c.start()
    ft.advance(3.0)
    c.pause()
    ft.advance(1.0)
    now = ft.now()
    for tau in (1.0, 2.999, 3.4):
        t = wall_time_of(c.state_at, tau, now)
        assert c.state_at(t).tau_s == pytest.approx(tau, abs=1e-6) and t <= now
    assert wall_time_of(c.state_at, 50.0, now) == now  # not reached yet


def test_virtual_captures_fire_at_the_planned_time_with_the_pose_interpolated_there() -> None:
    plan = synthetic_plan(1, n_captures=4)
    f = VtFlight(plan, fleet=fleet_for(1, 0, has_camera=False))
    samples: dict[str, list[tuple[float, Any]]] = {vid: [] for vid in f.m.ids}
    for vid, v in f.m.vehicles.items():  # a spy on the real history's input
        history = v.telemetry.pose_history
        real = history.add
        history.add = (lambda t, val, vid=vid, real=real:  # type: ignore[method-assign]
                       (samples[vid].append((t, val)), real(t, val))[1])
    res = f.fly()
    assert res.success and res.captures_taken == 4
    start = f.m.clock.start_s
    assert start is not None
    for r in f.m.captures.manifest:
        assert r["virtual"]
        assert r["mission_time_s"] == pytest.approx(r["planned_time_s"], abs=1e-3)
        t = start + r["planned_time_s"]  # no pause: mission time = time since the start
        ts = [s[0] for s in samples[r["vehicle"]]]
        k = int(np.searchsorted(ts, t))
        assert 0 < k < len(ts)  # samples on both sides: interpolated, not extrapolated
        (t0, a), (t1, b) = samples[r["vehicle"]][k - 1], samples[r["vehicle"]][k]
        u = (t - t0) / (t1 - t0)
        ned = np.array([a.position.north_m + u * (b.position.north_m - a.position.north_m),
                        a.position.east_m + u * (b.position.east_m - a.position.east_m),
                        a.position.down_m + u * (b.position.down_m - a.position.down_m)])
        frame = f.m.vehicles[r["vehicle"]].frame
        assert frame is not None
        enu = frame.ned_to_plan_enu(ned)
        assert np.allclose([r["actual_e_m"], r["actual_n_m"], r["actual_u_m"]], enu, atol=1e-9)
        planned = np.array([r["planned_e_m"], r["planned_n_m"], r["planned_u_m"]])
        assert r["position_error_m"] == pytest.approx(float(np.linalg.norm(enu - planned)))
