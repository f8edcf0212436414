"""``reconfleet watch``: the view (daemon.ground.watch.render) and the command in a pseudo-terminal
against a real daemon flying simulated vehicles; the daemon killed and restarted."""

from __future__ import annotations

import io
import math
import signal
from pathlib import Path

import pytest
from ops_helpers import (
    PY,
    REPO,
    PtyProcess,
    child_env,
    sim_fleet,
    write_config,
)
from process_helpers import wait_child
from rich.console import Console
from rich.text import Text

from daemon.config import ReconfleetConfig
from daemon.ground import SeparationLimits, WatchModel, render
from daemon.service import safety_in_force
from daemon.wire import status_payload


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


#: hang guards of the terminal test (events end its waits): a daemon's start-up, one step
GUARD_S = 180.0
STEP_GUARD_S = 30.0


def _status(state: str, seq: int = 1, **kw: object) -> dict[str, object]:
    st: dict[str, object] = {
        "schema": "reconfleet.status/1", "daemon_zid": "z1", "seq": seq, "state": state,
        "reason": "", "mission_time_s": 12.5, "clock_rate": 1.0, "d_safe_m": 5.0,
        "vehicles": {"uav1": {"state": "flying", "captures_done": 2, "captures_planned": 5},
                     "uav2": {"state": "flying", "captures_done": 0, "captures_planned": 4}}}
    st.update(kw)
    return st


def _tm(x: float, in_air: bool = True) -> dict[str, object]:
    return {"schema": "reconfleet.telemetry/1", "pos_enu_m": [x, 0.0, 10.0],
            "vel_enu_mps": [3.0, 4.0, 0.0], "battery_pct": 87.0, "flight_mode": "OFFBOARD",
            "in_air": in_air, "armed": True, "link_ok": True, "tracking_error_m": 0.31,
            "state": "flying"}


def _screen(model: WatchModel) -> str:
    con = Console(file=io.StringIO(), width=160, record=True, color_system=None)
    con.print(render(model.copy()))
    return con.export_text()


def test_view_shows_vehicles_separation_and_events() -> None:
    clock = FakeClock()
    m = WatchModel("f1", endpoint="tcp/127.0.0.1:1", clock=clock)
    m.on_liveliness("reconfleet/f1/alive/daemon", True)
    m.on_status(_status("EXECUTING"))
    m.on_telemetry("uav1", _tm(0.0))
    m.on_telemetry("uav2", _tm(4.0))
    m.on_event({"kind": "separation_warning", "level": "warning", "message": "uav1-uav2 close",
                "t_unix": 0.0, "seq": 1})
    text = _screen(m)
    for s in ("daemon alive", "EXECUTING", "uav1", "uav2", "OFFBOARD", "87", "5.0",
              "0.31", "2/5", "0/4", "4.0 m (uav1-uav2)", "d_safe 5 m", "uav1-uav2 close",
              "00:12.5"):
        assert s in text, (s, text)
    sep, pair = m.separation_now()
    assert sep == pytest.approx(4.0) and pair == ("uav1", "uav2")
    # a vehicle on the ground or with stale telemetry does not count for separation
    m.on_telemetry("uav2", _tm(4.0, in_air=False))
    assert m.separation_now() == (None, None)
    m.on_telemetry("uav2", _tm(30.0))
    clock.t += 5.0  # both stale now
    assert m.separation_now() == (None, None)
    assert "s old" in _screen(m)


def test_view_says_when_the_daemon_is_gone_and_back() -> None:
    clock = FakeClock()
    m = WatchModel("f1", clock=clock)
    assert "waiting for the daemon" in _screen(m)
    m.on_liveliness("reconfleet/f1/alive/daemon", True)
    m.on_status(_status("PAUSED", seq=5))
    m.on_status(_status("EXECUTING", seq=4))  # an older status overtaken: ignored
    assert m.state == "PAUSED"
    m.on_liveliness("reconfleet/f1/alive/daemon", False)
    clock.t += 7.0
    text = _screen(m)
    assert "DAEMON GONE 7 s ago" in text and "PAUSED" in text
    m.on_liveliness("reconfleet/f1/alive/daemon", True)
    assert m.take_need_status() and not m.take_need_status()
    m.on_status(_status("PAUSED", seq=1, daemon_zid="z2"))  # a new daemon restarts its seq
    text = _screen(m)
    assert "daemon alive" in text and "back after a loss, 1x" in text
    assert math.isinf(m.min_sep_seen_m)


def _sep_style(m: WatchModel, needle: str) -> str:
    """The style the view gives ``needle`` in its separation line."""
    line = render(m.copy()).renderables[2]
    assert isinstance(line, Text), line
    start = line.plain.index(needle)
    styles = [str(sp.style) for sp in line.spans if sp.start <= start < sp.end]
    return styles[-1] if styles else ""


def test_the_view_reads_d_safe_and_the_pause_margin_from_the_status() -> None:
    cfg = ReconfleetConfig.model_validate(
        {"planner": {"safety": {"d_safe_m": 8.0, "separation_margin_m": 3.0}}})
    st = status_payload(fleet_id="f1", zid="z1", seq=1, state="EXECUTING", since_unix=0.0,
                        reason="", aborting=False, snapshot=None, vehicle_ids=["uav1", "uav2"],
                        mission_id=None, plan={"planned_safety": {"d_safe_m": 9.0}},
                        planning=None, unfinished=[], last_error=None,
                        d_safe_m=cfg.planner.safety.d_safe_m, safety=safety_in_force(cfg))
    m = WatchModel("f1", clock=FakeClock())
    m.on_status(st)
    m.on_telemetry("uav1", _tm(0.0))
    m.on_telemetry("uav2", _tm(10.5))  # above d_safe + 2 (the old fixed band), below 8 + 3
    text = _screen(m)
    assert "d_safe 8 m, pause below 11 m (plan: d_safe 9 m)" in text, text
    assert _sep_style(m, "10.5 m") == "yellow"
    m.on_telemetry("uav2", _tm(7.5))
    assert _sep_style(m, "7.5 m") == "bold red"
    m.on_telemetry("uav2", _tm(11.5))
    assert _sep_style(m, "11.5 m") == "green"
    lim = SeparationLimits.from_status(st)
    assert (lim.d_safe_m, lim.pause_below_m, lim.source) == (8.0, 11.0, "config planner.safety")
    # a status that says nothing about d_safe: no invented 5 m, the view says it does not know
    bare = {k: v for k, v in st.items() if k not in ("safety", "d_safe_m")}
    m.on_status({**bare, "seq": 2})
    assert "d_safe unknown" in _screen(m) and _sep_style(m, "11.5 m") == ""
    assert SeparationLimits.from_status({"d_safe_m": 6.0}).pause_below_m is None


@pytest.mark.slow
def test_watch_in_a_terminal_against_a_daemon_killed_and_restarted(tmp_path: Path) -> None:
    from daemon.cli.processes import DaemonProcess, free_tcp_port, free_udp_base
    from daemon.ground import DaemonClient, StatusTracker

    n = 3
    zport, udp = free_tcp_port(), free_udp_base(n)
    cfg = write_config(tmp_path, zport, udp, n)
    env = child_env()
    sim = sim_fleet(n, udp)
    sim.start()
    daemons: list[DaemonProcess] = []
    watch: PtyProcess | None = None
    client = None
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("PYTHONPATH", env["PYTHONPATH"])
            daemons.append(DaemonProcess(cfg, tmp_path / "daemon.log").start())
        watch = PtyProcess([PY, "-m", "daemon.cli", "watch", "--connect",
                            f"tcp/127.0.0.1:{zport}", "--fleet-id", "ops"], env=env,
                           cwd=str(REPO))
        assert watch.wait_text(r"daemon alive", GUARD_S), watch.text()[-3000:]
        assert watch.wait_text(r"IDLE", STEP_GUARD_S)
        for vid in ("uav1", "uav2", "uav3"):  # the vehicle rows come with the first telemetry
            assert watch.wait_text(vid, STEP_GUARD_S), watch.text()[-3000:]
        client = DaemonClient("ops", connect=[f"tcp/127.0.0.1:{zport}"]).open()
        tr = StatusTracker(client).start()  # the states as published (events and status)
        assert client.command("plan", {}).ok
        assert tr.wait_state("PLANNED", GUARD_S), tr.states
        r = client.command("start", {})
        assert r.ok, r.error
        assert tr.wait_state("EXECUTING", GUARD_S), (tr.latest or {}).get("reason")
        mark = watch.raw_len
        # the view shows live telemetry: flight mode, a capture bar, the separation line
        assert watch.wait_text(r"EXECUTING", STEP_GUARD_S, mark)
        assert watch.wait_text(r"OFFBOARD", STEP_GUARD_S, mark)
        # paused before the kill: a paused mission waits for an operator, so it is unfinished
        # when the daemon dies however long the view's steps take on a busy machine (the tiny
        # plan flies ~15 s; it could have landed before the kill)
        r = client.command("pause", {})
        assert r.ok, r.error
        assert tr.wait_state("PAUSED", GUARD_S), tr.states
        assert watch.wait_text(r"\d/2", STEP_GUARD_S, mark)
        assert watch.wait_text(r"min separation now: \d+\.\d m \(uav\d-uav\d\)", STEP_GUARD_S, mark)
        # SIGKILL: the liveliness token goes, the view says so
        daemons[0].proc.send_signal(signal.SIGKILL)  # type: ignore[union-attr]
        assert daemons[0].wait_exit(10)  # woken by its exit (a pidfd)
        mark = watch.raw_len
        assert watch.wait_text(r"DAEMON GONE", STEP_GUARD_S, mark), watch.text(mark)[-3000:]
        # a restarted daemon: the view shows it alive again, with its (recovered) status
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("PYTHONPATH", env["PYTHONPATH"])
            daemons.append(DaemonProcess(cfg, tmp_path / "daemon2.log").start())
        mark = watch.raw_len
        assert watch.wait_text(r"daemon alive\s+\(back after a loss, 1x\)", GUARD_S, mark), \
            [ln for ln in watch.text(mark).splitlines() if "fleet ops" in ln][-3:]
        # it recovers the interrupted mission (daemon.service.recovery): RECOVERING until told
        assert watch.wait_text(r"RECOVERING", STEP_GUARD_S, mark)
        assert watch.wait_text(r"did not finish", STEP_GUARD_S, mark)  # the daemon's recovery event
        watch.signal(signal.SIGINT)
        # (over 30 s beside two busy loops at load ~20: the guard is the start-up one)
        assert wait_child(watch.proc, GUARD_S) == 0  # (None past the hang guard)
    finally:
        if client is not None:
            client.close()
        if watch is not None:
            watch.close()
        for d in daemons:
            if d.running:
                d.terminate()
                d.wait_exit(60)
            d.reap_group()
        sim.stop()
