"""The daemon over zenoh without flying: bad and out-of-state commands change nothing, late
clients get the status at once, planning failures, systemd readiness, SIGTERM when idle."""

from __future__ import annotations

import json
import signal
import socket
from pathlib import Path

import pytest
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base
from daemon_waits import DAEMON_UP_GUARD_S, Arrivals, wait_daemon_up
from process_helpers import running_daemon

from daemon.ground import NO_REPLY, DaemonClient, StatusTracker

pytestmark = pytest.mark.timeout(600)  # a hang guard (busy machines)


def test_bad_and_out_of_state_commands_change_nothing(tmp_path: Path) -> None:
    zport = free_tcp_port()
    sock_path = tmp_path / "notify.sock"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(sock_path))
    notify.settimeout(DAEMON_UP_GUARD_S)  # a hang guard: READY=1 ends the wait
    cfg = daemon_config(tmp_path, zport, free_udp_base(3))
    with running_daemon(cfg, tmp_path / "daemon.log", env={"NOTIFY_SOCKET": str(sock_path)}) \
            as d, DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
        # systemd readiness: READY=1 once the zenoh side is up
        assert notify.recv(256) == b"READY=1"
        tr = StatusTracker(c).start()
        wait_daemon_up(tr, d)  # the token is there already: READY=1 comes after it
        st = c.status()  # a query of the status, answered by the daemon (no periodic wait)
        assert st is not None and st["state"] == "IDLE"
        assert st["schema"] == "reconfleet.status/1" and st["unfinished"] == []
        assert set(st["vehicles"]) == {"uav1", "uav2", "uav3"}
        assert c.plan() is None  # no plan yet

        bad: list[tuple[str, bytes | dict | None, str]] = [
            ("plan", b"{oops", "malformed JSON"),
            ("plan", b"[]", "JSON object"),
            ("plan", {"scene": "demo", "bogus": 1}, "bogus"),
            ("plan", {"n_uavs": 42}, "n_uavs"),
            ("plan", {"n_uavs": 3, "params": {"search": {"max_rounds": -1}}}, "max_rounds"),
            ("plan", {"scene": "/etc/passwd"}, "unknown scene"),
            ("selfdestruct", {}, "unknown command"),
            ("start", {}, "needs a finished plan"),
            ("pause", {}, "can only pause"),
            ("resume", {}, "can only resume"),
            ("abort", {}, "nothing to abort"),
            ("return", {}, "can only return"),
            ("land", {}, "can only land"),
            ("drop", {"vehicle": "uav2"}, "can only drop a vehicle"),
            ("drop", {}, "vehicle"),
            ("drop", {"vehicle": "uav 2"}, "vehicle"),
            ("start", {"force": True}, "force"),
        ]
        for verb, payload, needle in bad:
            r = c.command(verb, payload)
            assert r.replied and not r.ok, (verb, r)
            assert needle in (r.error or ""), (verb, r.error)
            assert r.state == "IDLE" and r.state_before == "IDLE"
        # a wildcard query reaches the cmd/** queryable but executes nothing
        replies = list(c.session.get(c.keys.root + "/cmd/*", payload=b"{}", timeout=2.0))
        assert replies and all(x.err is not None for x in replies)
        st = c.status()
        assert st["state"] == "IDLE" and st["planning"] is None and st["plan"] is None
        assert not (tmp_path / "missions" / "plans").exists() or \
            not list((tmp_path / "missions" / "plans").iterdir())

        # abort while planning cancels it (the worker process is stopped): back to IDLE
        during = Arrivals()
        c.subscribe_status(during.append)
        c.subscribe_progress(during.append)
        r = c.command("plan", {"params": {"search": {"max_rounds": 30}}})
        assert r.ok and r.state == "PLANNING"

        def rounds() -> list[int]:
            return [x["planning"]["round"] for x in during.snapshot()
                    if x["schema"] == "reconfleet.progress/1" and x.get("planning")]

        # planning runs in the worker process: status (4 Hz) and progress keep coming (waited
        # for as events: on a loaded machine the worker's rounds come later, not never)
        def statuses() -> list[dict]:
            return [x for x in during.snapshot() if x["schema"] == "reconfleet.status/1"
                    and x["state"] == "PLANNING"]

        assert during.wait(lambda: max(rounds(), default=0) >= 2 and len(statuses()) >= 4, 90), \
            (rounds(), len(statuses()))
        assert c.command("pause").state == "PLANNING"  # and commands are answered
        r = c.command("abort")
        assert r.ok and r.state == "IDLE", r
        assert tr.wait_for(lambda t: (t.latest or {}).get("state") == "IDLE" and not (
            (t.latest or {}).get("planning") or {}).get("running"), DAEMON_UP_GUARD_S), tr.latest
        st = c.status()
        assert st["state"] == "IDLE" and st["plan"] is None and not st["planning"]["running"]

        # a planning failure: FAILED with the reason, and a new plan is allowed afterwards
        r = c.command("plan", {"seed": 666, "params": {"search": {"max_rounds": 1}}})
        assert r.ok and r.state == "PLANNING"
        r2 = c.command("plan", {})
        assert not r2.ok and r2.state == "PLANNING"  # already planning
        assert c.command("start").ok is False
        assert tr.wait_state("FAILED", 60), tr.states
        st = c.status()
        assert "seed 666" in (st["last_error"] or "") and "seed 666" in st["reason"]
        r = c.command("plan", {"params": {"search": {"max_rounds": 1}}, "n_uavs": 2})
        assert r.ok
        assert tr.wait_state("PLANNED", 60), tr.states
        plan = c.plan()
        assert plan is not None and len(plan["vehicles"]) == 2
        st = c.status()
        assert st["plan"]["n_vehicles"] == 2 and st["plan"]["captures_planned"] == {
            "uav1": 3, "uav2": 3}
        errs = [e for e in tr.events if e["kind"] == "command" and not e["data"]["ok"]]
        assert len(errs) >= 2
        # SIGTERM while idle: clean exit, STOPPING=1, liveliness gone
        d.signal(signal.SIGTERM)
        assert d.wait(30) == 0
        assert notify.recv(256) in (b"STOPPING=1", b"WATCHDOG=1")
        assert tr.wait_for(lambda t: any(k.endswith("/alive/daemon") and not live  # token gone
                                         for _, k, live in t.liveliness), 5), tr.liveliness
        r = c.command("start", timeout_s=1.0)
        assert not r.replied and r.error == NO_REPLY
    notify.close()
    log = (tmp_path / "daemon.log").read_text()
    assert "Traceback" not in log


def test_status_rates(tmp_path: Path) -> None:
    zport = free_tcp_port()
    cfg = daemon_config(tmp_path, zport, free_udp_base(1), n=1,
                        daemon={"status_rate_hz": 5.0, "planning_worker":
                                "daemon_helpers:quick_plan_worker"})
    with running_daemon(cfg, tmp_path / "daemon.log") as d, \
            DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
        wait_daemon_up(StatusTracker(c).start(), d)
        got = Arrivals()
        c.subscribe_status(got.append)
        # the periodic status keeps coming, every tick published (consecutive seq numbers);
        # its rate against the wall clock is a figure of bench/bench_daemon.py, not asserted here
        assert got.wait(lambda: len(got.items) >= 10, 60), len(got.items)
        seqs = [x["seq"] for x in got.snapshot()[:10]]
        assert seqs == sorted(set(seqs)), seqs
        st = c.status()
        assert json.loads(json.dumps(st)) == st
