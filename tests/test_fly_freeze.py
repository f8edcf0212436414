"""A frozen ground process holds the fleet; ``fly`` is controlled from its socket and signals.

Issue 10.4 and 11: ``reconfleet fly`` (a real process) flies two simulated vehicles over MAVSDK
UDP on 127.0.0.1. SIGSTOP freezes it mid-plan: no setpoint reaches the vehicles any more, and
PX4's offboard-loss failsafe (COM_OF_LOSS_T, set by the preflight; COM_OBL_RC_ACT 5) puts each
in Hold within 1.5 s of its last setpoint (simulated time). After SIGCONT the vehicles stay in
Hold and the mission is paused (the dead-man saw the gap) until an operator resumes it through
its stdin (the ``r`` key; status on the control socket); SIGTERM then acts as SIGINT does:
Hold, and a second one lands.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from fleet.sim import Px4Mode, SimFleet
from planner.io import write_plan

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, sim_for, synthetic_plan
from sim_helpers import GUARD_SCALE, free_base_port

from daemon.cli.file_events import FileEvents

ROOT = Path(__file__).resolve().parents[1]
HOLD_WITHIN_S = 1.5  # issue 10.4: a frozen ground process leaves every vehicle holding by then


def _events(root: Path) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    for f in root.glob("*/events.jsonl"):
        out += [json.loads(x) for x in f.read_text().splitlines() if x.strip()]
    return out


def _ask(path: Path, line: str) -> str:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(20.0)
        s.connect(str(path))
        s.sendall((line + "\n").encode())
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(4096)
            if not chunk:
                break
            buf += chunk
    return buf.decode().strip()


def _sp_last_t(sim: SimFleet, vid: str) -> float:
    v = sim.vehicle(vid)
    with v.lock:
        return float(v.ap._sp_last_t)


@pytest.mark.slow
def test_frozen_fly_holds_then_resumes_from_socket_and_sigterm_lands(tmp_path: Path) -> None:
    plan = synthetic_plan(2, spacing_m=40.0, base_alt_m=2.0, stagger_m=1.0, side_m=24.0,
                          n_captures=2)
    plan_path = tmp_path / "p.json"
    write_plan(plan, plan_path)
    base = free_base_port(2)
    cfg = {"fleet": {"vehicles": [{"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{base + i}",
                                   "system_id": i + 1} for i in range(2)]},
           "flight": {"connect_timeout_s": 15.0, "pause_decel_s": 1.0, "resume_accel_s": 1.0},
           "missions_dir": str(tmp_path / "missions")}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    ctl = tmp_path / "c.sock"
    missions = tmp_path / "missions"
    vids = ("uav1", "uav2")
    err_log = tmp_path / "fly.err"
    # fly's writes (its events, telemetry and stderr) end the waits on what it does
    with sim_for(plan, base, params=QUICK_SIM) as sim, FileEvents(tmp_path) as fly_wrote:
        proc = subprocess.Popen(
            [sys.executable, "-m", "daemon.cli", "fly", str(plan_path), "-c", "c.yaml",
             "--control", str(ctl), "--no-report"], cwd=tmp_path, stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL, stderr=err_log.open("w"), text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)})

        def why() -> str:  # what fly said and did, for a failing assertion
            kinds = [f"{e['kind']}: {e['message']}" for e in _events(missions)
                     if e["kind"] not in ("flight_mode", "status_text")]
            return "\n".join(kinds[-15:]) + "\n" + err_log.read_text()[-1500:]

        try:
            assert fly_wrote.wait(lambda: proc.poll() is not None or any(
                e["kind"] == "clock_started" for e in _events(missions)), GUARD_SCALE * 60.0)
            assert proc.poll() is None, why()
            assert fly_wrote.wait(lambda: json.loads(_ask(ctl, "status")[3:])[
                "mission_time_s"] > 0.5, GUARD_SCALE * 10.0)
            proc.send_signal(signal.SIGSTOP)
            held: dict[str, float] = {}
            try:
                def all_held() -> bool:
                    for vid in vids:
                        st = sim.vehicle(vid).true_state()
                        if vid not in held and st.mode is Px4Mode.LOITER:
                            held[vid] = st.t_s - _sp_last_t(sim, vid)
                            assert st.failsafe == "offboard loss", st.failsafe
                    return len(held) == len(vids)

                assert sim.wait_until(all_held, GUARD_SCALE * 10.0), held
                # frozen for 3 s of simulated time past the last setpoint
                assert sim.wait_until(lambda: sim.vehicle("uav1").true_state().t_s -
                                      _sp_last_t(sim, "uav1") > 3.0, GUARD_SCALE * 10.0)
            finally:
                proc.send_signal(signal.SIGCONT)
            print(f"frozen ground: Hold {held} s after the last setpoint (simulated time)")
            assert all(0.0 < dt <= HOLD_WITHIN_S for dt in held.values()), held
            # after SIGCONT: the mission is paused, the vehicles stay in Hold until resumed
            assert fly_wrote.wait(lambda: any(e["kind"] == "deadman_stall"
                                              for e in _events(missions)), GUARD_SCALE * 10.0)
            st = json.loads(_ask(ctl, "status")[3:])
            assert st["phase"] == "paused", st
            assert all(sim.vehicle(v).true_state().mode is Px4Mode.LOITER for v in vids)
            # links back (heartbeats were not read while frozen), nothing in the way
            assert fly_wrote.wait(lambda: not json.loads(_ask(ctl, "status")[3:])["blocking"],
                                  GUARD_SCALE * 10.0), why()
            assert proc.stdin is not None
            proc.stdin.write("r\n")  # the resume key, from a pipe: one per line
            proc.stdin.flush()
            assert fly_wrote.wait(lambda: json.loads(_ask(ctl, "status")[3:])["phase"] ==
                                  "executing" and all(sim.vehicle(v).true_state().mode is
                                                      Px4Mode.OFFBOARD for v in vids),
                                  GUARD_SCALE * 15.0), why()
            assert _ask(ctl, "jump").startswith("error unknown command")
            proc.send_signal(signal.SIGTERM)  # like Ctrl-C: pause and Hold
            assert fly_wrote.wait(lambda: any(e["kind"] == "hold" for e in _events(missions)),
                                  GUARD_SCALE * 10.0)
            assert sim.wait_until(lambda: all(sim.vehicle(v).true_state().mode is
                                              Px4Mode.LOITER for v in vids), GUARD_SCALE * 5.0)
            proc.send_signal(signal.SIGTERM)  # again: land
            proc.communicate(timeout=GUARD_SCALE * 90)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert not any(sim.vehicle(v).true_state().armed for v in vids)
    assert proc.returncode == 1, why()
    (mdir,) = list(missions.iterdir())
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["phase"] == "landed" and summary["vehicle_state"] == dict.fromkeys(
        vids, "landed")
    assert not ctl.exists()  # the control socket is removed on exit


class _Vehicle:
    def __init__(self, vid: str) -> None:
        self.id = vid
        self.holds = 0

    def emergency_hold_blocking(self) -> str:
        self.holds += 1
        return "hold ok"


def test_deadman_trips_on_the_loops_own_gap_before_anything_is_sent() -> None:
    """A loop that wakes after a freeze (SIGSTOP, GIL held: the dead-man thread was frozen too)
    must not send a setpoint from the time it missed: its first beat trips, the Hold commands
    go out from the dead-man thread, mission time freezes at the stall's start."""
    import threading

    from fleet.safety import DeadMan
    from fleet.stream import Clock, FakeTime

    ft = FakeTime()
    vs = [_Vehicle("uav1"), _Vehicle("uav2")]
    tripped = threading.Event()
    seen: list[float] = []

    def on_trip(stall_start_s: float, results: dict[str, str]) -> None:
        seen.append(stall_start_s)
        tripped.set()

    dm = DeadMan(vs, stall_s=0.5, poll_s=3600.0, on_trip=on_trip, time_fn=ft.now)
    clock = Clock(ft, 1.0, 1.0)
    with dm:
        clock.start()
        dm.arm()
        ft.advance(0.05)
        assert dm.beat() and not dm.tripped
        t_last = ft.now()
        ft.advance(0.4)
        assert dm.beat()  # 0.4 s late: not a stall
        t_last = ft.now()
        ft.advance(3.0)  # frozen; the thread polls only once an hour here
        assert not dm.beat() and dm.tripped and dm.trip_stall_start_s == t_last
        assert tripped.wait(10.0)
        assert [v.holds for v in vs] == [1, 1] and seen == [t_last]
        clock.freeze(dm.trip_stall_start_s)
        assert clock.mission_time_s == pytest.approx(0.45)  # not 3.45: the stall's start
        assert not dm.beat()  # stays tripped until reset
        dm.reset()
        assert dm.beat()
