"""No session but the daemon's speaks for the fleet, with real sessions: with the ACL
(tests/security_helpers.py) the daemon drops what viewers and operators put, delete or declare
on the fleet's keys; without it a client admits only the daemon's samples and replies (its
session, learned from its status answer) and follows a restarted daemon.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
import zenoh
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base
from daemon_waits import DAEMON_UP_GUARD_S
from process_helpers import DaemonProcess, running_daemon
from rich.console import Console
from security_helpers import (
    OP_PW,
    VIEW_PW,
    client,
    make_certs,
    needs_openssl,
    secure_config,
    wait_matched,
    wait_secure_daemon,
)

from daemon.ground import NO_REPLY, DaemonClient, WatchModel, attach, render

pytestmark = [pytest.mark.timeout(600), needs_openssl]


@pytest.fixture
def certs(tmp_path: Path) -> Path:
    return make_certs(tmp_path)


ROOT = "reconfleet/test"
FAKE_SEQ = 10**9


#: what the watch may have seen of the real daemon: its status queryable answers "STARTING"
#: (named with its zid) until its first status, so a client attached as soon as it matches may
#: see that first; the attacker's "EXECUTING" must never appear
DAEMON_STATES = (["IDLE"], ["STARTING", "IDLE"])


def _fake_status(zid: str) -> bytes:
    """What an attacker publishes: a status that copies the daemon's zid, with a higher seq."""
    return json.dumps({"schema": "reconfleet.status/1", "fleet_id": "test", "daemon_zid": zid,
                       "seq": FAKE_SEQ, "state": "EXECUTING", "fake": True,
                       "vehicles": {"uav1": {"state": "flying", "battery_pct": 3.0}}}).encode()


def _attack(s: zenoh.Session, zid: str) -> list[object]:
    """Every way a session could try to speak for the fleet; returns the declarations."""
    fake_tm = {"schema": "reconfleet.telemetry/1", "vehicle_id": "uav1", "fake": True, "seq": 1,
               "pos_enu_m": [0.0, 0.0, 10.0], "in_air": True, "battery_pct": 3.0}
    s.put(f"{ROOT}/status", _fake_status(zid))
    s.put(f"{ROOT}/vehicles/uav1/telemetry", json.dumps(fake_tm).encode())
    s.put(f"{ROOT}/vehicles/uav9/telemetry",
          json.dumps({**fake_tm, "vehicle_id": "uav9", "pos_enu_m": [0.4, 0.0, 10.0]}).encode())
    s.put(f"{ROOT}/events", json.dumps({
        "schema": "reconfleet.event/1", "seq": FAKE_SEQ, "kind": "separation", "fake": True,
        "message": "separation 0.4 m", "data": {"separation_m": 0.4}}).encode())
    s.put(f"{ROOT}/mission/progress", json.dumps({"schema": "reconfleet.progress/1",
                                                    "fake": True}).encode())
    s.delete(f"{ROOT}/status")
    decls: list[object] = [
        s.liveliness().declare_token(f"{ROOT}/alive/vehicles/uav9"),
        s.liveliness().declare_token(f"{ROOT}/alive/daemon"),
        s.declare_queryable(f"{ROOT}/status", lambda q: (q.reply(
            f"{ROOT}/status", _fake_status(zid)), q.drop())),
        s.declare_queryable(f"{ROOT}/cmd/**", lambda q: (q.reply(q.key_expr, json.dumps(
            {"schema": "reconfleet.reply/1", "ok": True, "fake": True}).encode()), q.drop())),
    ]
    s.put(f"{ROOT}/status", _fake_status(zid))  # after the fake queryable is declared, too
    return decls


def _replies(s: zenoh.Session, key: str) -> list[tuple[str | None, bytes]]:
    """Every reply (no consolidation) with the id of the session that sent it."""
    out = []
    for r in s.get(key, timeout=5.0, consolidation=zenoh.ConsolidationMode.NONE):
        if r.ok is not None:
            rid = r.replier_id
            out.append((str(rid.zid) if rid is not None else None, r.ok.payload.to_bytes()))
    return out


def test_viewers_and_operators_cannot_speak_for_the_fleet(tmp_path: Path, certs: Path) -> None:
    """A viewer and a second operator put a fake status (EXECUTING, battery 3 %, higher seq),
    telemetry, events and progress, delete status, declare vehicle and daemon liveliness tokens
    and status/cmd queryables: the daemon's ACL drops all of it; an operator's WatchModel and
    raw subscribers see only the daemon, whose status keeps flowing."""
    zport = free_tcp_port()
    cfg = secure_config(tmp_path, certs, zport)
    with running_daemon(cfg, tmp_path / "daemon.log") as d:
        wait_secure_daemon(zport, certs, d)
        op = client(zport, certs, "operator", OP_PW).open()
        viewer = client(zport, certs, "viewer", VIEW_PW).open()
        mallory = client(zport, certs, "operator", OP_PW).open()  # an operator, too
        decls: list[object] = []
        try:
            raw: list[tuple[str, str, bytes]] = []
            op.session.declare_subscriber(f"{ROOT}/**", lambda s: raw.append(
                (str(s.key_expr), str(s.kind), s.payload.to_bytes())))
            live: list[tuple[str, str]] = []
            op.session.liveliness().declare_subscriber(f"{ROOT}/alive/**", lambda s: live.append(
                (str(s.key_expr), str(s.kind))), history=True)
            model = WatchModel("test")
            attach(op, model)
            assert model.wait_for(lambda m: m.status is not None and m.daemon_alive,
                                   DAEMON_UP_GUARD_S)
            zid = op.daemon_zid
            assert zid is not None and model.status is not None
            assert model.status["daemon_zid"] == zid
            for attacker in (viewer, mallory):
                decls += _attack(attacker.session, zid)
                # each link is in order: once the attacker's own query is answered, its puts
                # and declarations have reached the daemon (and been dropped by it)
                own = str(attacker.session.zid())  # its own queryable answers it locally
                remote = [r for r, _ in _replies(attacker.session, f"{ROOT}/status") if r != own]
                assert remote == [zid], remote
            seq_after = model.status["seq"]
            # the real status keeps flowing past the attack
            assert model.wait_for(lambda m: (m.status or {}).get("seq", 0) >= seq_after + 2, 10)
            assert (op.command("nosuchverb", timeout_s=2.0).raw or {}).get("fake") is None
            st = op.status()
            assert st is not None and st["state"] == "IDLE" and st["seq"] < FAKE_SEQ
            replies = _replies(op.session, f"{ROOT}/status")
            assert replies and all(r == zid and b'"fake"' not in p for r, p in replies), replies
            assert not op.vehicles_alive()
            v = model.copy()
            assert model.states_seen in DAEMON_STATES, model.states_seen
            assert v["status"]["daemon_zid"] == zid and v["status"]["seq"] < FAKE_SEQ
            assert v["telemetry"] == {}, v["telemetry"]
            assert "fake" not in (v["progress"] or {})
            assert not any(ev.get("fake") for ev in v["events"])
            assert v["vehicles_alive"] == set() and v["daemon_losses"] == 0
            assert not any(b'"fake"' in p for _, _, p in raw), raw
            assert not any("DELETE" in kind for _, kind, _ in raw), raw
            assert any(k == f"{ROOT}/status" for k, _, _ in raw)  # the daemon's did arrive
            assert live == [(f"{ROOT}/alive/daemon", "SampleKind.PUT")], live
            assert op.foreign_samples == 0  # nothing foreign even reached the client
        finally:
            for d in decls:
                d.undeclare()  # type: ignore[attr-defined]
            for c in (mallory, viewer, op):
                c.close()


def test_client_admits_only_the_daemon_and_follows_its_restart(tmp_path: Path) -> None:
    """Without the ACL (the loopback dev config) a second session can publish on the fleet's
    keys; a client that learned the daemon from its status reply drops status, telemetry,
    events and progress naming another session (a second daemon, a careless fake), keeps the
    daemon's, and after a daemon restart (a new session) follows the new daemon."""
    zport = free_tcp_port()
    cfg = daemon_config(tmp_path, zport, free_udp_base(3))
    d = DaemonProcess(cfg, tmp_path / "daemon.log").start()
    op = DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]).open()
    other = DaemonClient("test", [f"tcp/127.0.0.1:{zport}"], mode="client")
    try:
        wait_matched(op, d)
        other.open()  # client mode: opens only once the daemon listens
        model = WatchModel("test")
        attach(op, model)
        assert model.wait_for(lambda m: m.status is not None, 20)
        zid = _replies(op.session, f"{ROOT}/status")[0][0]  # the daemon's session
        assert zid is not None and model.status["daemon_zid"] == zid  # type: ignore[index]
        got: list[dict] = []
        op.subscribe_status(got.append)
        other_zid = str(other.session.zid())
        fake_tm = {"schema": "reconfleet.telemetry/1", "vehicle_id": "uav9", "fake": True,
                   "daemon_zid": other_zid, "pos_enu_m": [0.0, 0.0, 9.0], "in_air": True}
        for _ in range(3):
            other.session.put(f"{ROOT}/status", _fake_status(other_zid))
        other.session.put(f"{ROOT}/vehicles/uav9/telemetry", json.dumps(fake_tm).encode())
        other.session.put(f"{ROOT}/events", json.dumps({
            "schema": "reconfleet.event/1", "kind": "separation", "fake": True, "seq": FAKE_SEQ,
            "daemon_zid": other_zid}).encode())
        assert _replies(other.session, f"{ROOT}/status")  # its puts reached the daemon
        n = len(got)
        assert model.wait_for(lambda m: len(got) >= n + 2, 10)  # the daemon's keep coming
        assert got and all(st["daemon_zid"] == zid for st in got), got
        assert model.wait_for(lambda m: op.foreign_samples >= 5, 10), op.foreign_samples
        v = model.copy()
        assert model.states_seen in DAEMON_STATES and v["status"]["daemon_zid"] == zid
        assert v["telemetry"] == {} and not any(ev.get("fake") for ev in v["events"])
        assert op.daemon_zid == zid
        # the operator's watch says so (it counts what the client drops; more may come meanwhile)
        assert 5 <= v["foreign_samples"] <= op.foreign_samples
        text = Console(width=200, record=True)
        text.print(render(v))
        # the snapshot's count: the live counter may have moved on since the copy (CI: 7 vs 8)
        assert f"{v['foreign_samples']} samples from another session" in text.export_text()
        # the daemon restarts: a new session, whose samples the client confirms and admits
        foreign = op.foreign_samples
        d.stop()
        assert model.wait_for(lambda m: m.daemon_alive is False, 10)
        d = DaemonProcess(cfg, tmp_path / "daemon2.log").start()
        assert model.wait_for(lambda m: op.daemon_zid not in (None, zid) and len(
            [st for st in got if st["daemon_zid"] == op.daemon_zid]) >= 2, 30)
        new_zid = op.daemon_zid
        assert model.wait_for(lambda m: (m.status or {}).get("daemon_zid") == new_zid, 10)
        assert op.foreign_samples == foreign  # nothing of the new daemon's was dropped
        assert got[-1]["daemon_zid"] == new_zid
    finally:
        other.close()
        op.close()
        d.stop()


def test_command_reply_from_another_session_is_not_the_daemons(tmp_path: Path) -> None:
    """Without the ACL a second session can declare a ``cmd/**`` queryable that answers every
    command "ok" at once. ``DaemonClient.command`` must take only the daemon's reply (its
    session, learned from its status answer): with the daemon there its answer counts, and once
    the daemon is gone (crashed) the fake, reached directly, is not an answer."""
    zport, fport = free_tcp_port(), free_tcp_port()
    cfg = daemon_config(tmp_path, zport, free_udp_base(3))
    d = DaemonProcess(cfg, tmp_path / "daemon.log").start()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{fport}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    other = zenoh.open(conf)
    fake = other.declare_queryable(f"{ROOT}/cmd/**", lambda q: (q.reply(
        q.key_expr, json.dumps({"schema": "reconfleet.reply/1", "ok": True, "fake": True,
                                "state": "EXECUTING"}).encode()), q.drop()))
    op = DaemonClient("test", [f"tcp/127.0.0.1:{zport}", f"tcp/127.0.0.1:{fport}"]).open()
    try:
        wait_matched(op, d)
        assert op.status() is not None
        assert op.daemon_zid is not None and op.daemon_zid != str(other.zid())
        rep = op.command("land", {})
        assert rep.replied and not rep.raw.get("fake"), rep.raw
        assert not rep.ok and rep.state == "IDLE", rep  # the daemon: nothing to land
        gone = threading.Event()
        op.watch_liveliness(lambda key, alive: None if alive or not key.endswith(
            "/alive/daemon") else gone.set())
        d.stop()  # the daemon goes away: the fake is the only answer, and it is not one
        assert gone.wait(DAEMON_UP_GUARD_S), "the daemon's liveliness token stayed"
        rep = op.command("land", {}, timeout_s=2.0)
        assert not rep.raw.get("fake") and not rep.ok and not rep.replied, rep
        assert rep.error == NO_REPLY and op.foreign_samples >= 1
    finally:
        fake.undeclare()
        op.close()
        other.close()
        d.stop()
