"""Wire payloads typed on both sides (daemon.wire.models): what the daemon builds parses back into
the
same model, and a malformed payload gets a clear error naming the problem, in the parser and
in a real client over real zenoh sessions on loopback."""

from __future__ import annotations

import json
import threading
from typing import Any

import numpy as np
import pytest
import zenoh
from daemon_helpers import free_tcp_port
from daemon_waits import status_once_matched, subscriber_matched

from daemon.config import ZenohConfig
from daemon.ground import DaemonClient, WatchModel
from daemon.wire import (
    KeySpace,
    PayloadError,
    StatusPayload,
    dumps,
    parse_event,
    parse_progress,
    parse_reply,
    parse_status,
    parse_telemetry,
    payloads,
    reply_body,
    session_config,
)

#: hang guard of a session reaching another over loopback (matching, one answer, a sample)
REACH_GUARD_S = 10.0
SNAP: dict[str, Any] = {
    "mission_time_s": 12.5, "clock_rate": 1.0, "phase": "executing", "min_separation_m": 9.0,
    "vehicles": {"uav1": {"pos_enu": np.array([1.0, 2.0, 10.0]), "vel_enu": [1.0, 0.0, 0.0],
                          "yaw_rad": 0.5, "battery_pct": 80.0, "flight_mode": "OFFBOARD",
                          "armed": True, "in_air": True, "link_ok": True,
                          "captures_done": 1, "captures_planned": 3}}}


def _status() -> StatusPayload:
    return payloads.build_status(
        fleet_id="f", zid="z", seq=3, state="EXECUTING", since_unix=1.0, reason="r",
        aborting=False, snapshot=SNAP, vehicle_ids=["uav1", "uav2"], mission_id="m1",
        plan=None, planning=None, unfinished=[], last_error=None, d_safe_m=5.0,
        pause_id=2, pause_reason="operator", commands={"queued": 0, "refused": {}})


def test_what_the_daemon_builds_parses_back_on_the_client_side() -> None:
    st = _status()
    wire = json.loads(dumps(st.wire()))
    back = parse_status(wire)
    assert back.state == "EXECUTING" and back.pause_id == 2 and back.mission_id == "m1"
    assert back.vehicles["uav1"].captures_done == 1 and back.vehicles["uav1"].in_air is True
    assert wire["vehicles"]["uav2"] == {"state": "not_connected", "connected": False}
    assert back.min_separation_m is None and back.mission_time_s == 12.5
    tm = payloads.build_telemetry("uav1", SNAP["vehicles"]["uav1"], 12.5, 7, 100.0)
    assert parse_telemetry(json.loads(dumps(tm.wire()))) == tm
    pr = payloads.build_progress("EXECUTING", SNAP, {"uav1": 3}, None)
    back_pr = parse_progress(json.loads(dumps(pr.wire())))
    assert back_pr.captures.vehicles["uav1"].planned == 3 and back_pr.captures.done == 1
    ev = payloads.build_event(4, "paused", "held", state="PAUSED", data={"reason": "x"},
                              level="warning")
    assert parse_event(json.loads(dumps(ev.wire()))) == ev
    rep = parse_reply(json.loads(reply_body("pause", False, "IDLE", "IDLE", "no", "r1")))
    assert (rep.verb, rep.ok, rep.error, rep.request_id) == ("pause", False, "no", "r1")
    # a newer daemon's extra field is kept, not refused
    assert parse_status({**wire, "new_field": 1}).model_extra == {"new_field": 1}
    with pytest.raises(ValueError):  # frozen: a payload is a value
        back.state = "IDLE"  # type: ignore[misc]


@pytest.mark.parametrize(("parse", "obj", "needle"), [
    (parse_status, [1, 2], "not a JSON object"),
    (parse_status, {"schema": "reconfleet.telemetry/1", "state": "IDLE", "seq": 1},
     "schema is 'reconfleet.telemetry/1', expected 'reconfleet.status/1'"),
    (parse_status, {"schema": "reconfleet.status/1", "seq": 1}, "state: Field required"),
    (parse_status, {"schema": "reconfleet.status/1", "state": 3, "seq": 1}, "state:"),
    (parse_telemetry, {"schema": "reconfleet.telemetry/1", "vehicle_id": "a", "seq": 1,
                       "t_daemon_unix": 1.0, "pos_enu_m": "up"}, "pos_enu_m"),
    (parse_event, {"schema": "reconfleet.event/1", "seq": 1, "t_unix": 1.0, "kind": "x",
                   "level": "loud"}, "level"),
    (parse_reply, {"schema": "reconfleet.reply/1", "verb": "pause"}, "ok: Field required"),
])
def test_a_malformed_payload_gets_a_clear_error(parse: Any, obj: Any, needle: str) -> None:
    with pytest.raises(PayloadError) as info:
        parse(obj)
    assert needle in str(info.value) and "malformed reconfleet." in str(info.value)


def test_the_watch_model_does_not_show_a_malformed_status() -> None:
    m = WatchModel("f")
    m.on_status({"schema": "reconfleet.status/1", "seq": 1})
    assert m.status is None and m.malformed == 1 and "state" in (m.malformed_last or "")
    m.on_status(_status().wire())
    assert m.status is not None and m.state == "EXECUTING"


def test_a_client_drops_malformed_samples_of_the_daemon_with_the_reason() -> None:
    """A real zenoh session plays the daemon (it answers status naming itself, so its samples
    are admitted as the daemon's) and publishes good and malformed payloads; the client hands
    on only the good ones and counts the others; a malformed command reply is an error."""
    port = free_tcp_port()
    keys = KeySpace("wire")
    zc = ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], connect=[])
    fake = zenoh.open(session_config(zc))
    zid = str(fake.zid())
    status = {**_status().wire(), "fleet_id": "wire", "daemon_zid": zid}
    decls = [
        fake.declare_queryable(keys.status, lambda q: (q.reply(keys.status, dumps(status)),
                                                        q.drop())),
        fake.declare_queryable(keys.cmd_all, lambda q: (q.reply(q.key_expr, dumps(
            {"schema": "reconfleet.reply/1", "verb": "pause", "ok": [1], "daemon_zid": zid})),
            q.drop())),
    ]
    got: list[dict[str, Any]] = []
    arrived = threading.Condition()

    def on_tm(_vid: str, d: dict[str, Any]) -> None:
        with arrived:
            got.append(d)
            arrived.notify_all()

    try:
        with DaemonClient("wire", connect=[f"tcp/127.0.0.1:{port}"]) as c:
            # the client's session reaches the fake daemon's queryable: then one query
            assert status_once_matched(c, REACH_GUARD_S) is not None
            assert c.daemon_zid == zid
            c.subscribe_telemetry(on_tm)
            good = {**payloads.build_telemetry("uav1", SNAP["vehicles"]["uav1"], 1.0, 1,
                                               1.0).wire(), "daemon_zid": zid}
            bad = {**good, "seq": "one", "pos_enu_m": "up"}
            # once the client's subscription reaches the fake daemon, one bad and one good
            # sample, in this order (one publisher: delivered in order)
            with subscriber_matched(fake, keys.telemetry("uav1")) as (pub, matched):
                assert matched.wait(REACH_GUARD_S)
                pub.put(dumps(bad))
                pub.put(dumps(good))
                with arrived:
                    assert arrived.wait_for(lambda: bool(got), REACH_GUARD_S)
            assert got and all(d["seq"] == 1 and d["pos_enu_m"] == [1.0, 2.0, 10.0]
                               for d in got)
            assert c.malformed_samples >= 1
            rep = c.command("pause", {})
            assert rep.replied and not rep.ok and rep.reply is None
            assert "malformed reconfleet.reply/1 payload: ok:" in (rep.error or "")
            assert c.status_model() == parse_status(status)
    finally:
        for d in decls:
            d.undeclare()
        fake.close()



def test_a_status_query_before_the_first_status_names_the_daemon_as_starting() -> None:
    """The daemon's session answers status queries as soon as it is open, before the first
    status is set: that reply names the daemon (``daemon_zid``) and parses, so a client that
    comes early sees STARTING and learns the daemon instead of dropping the reply as foreign."""
    import asyncio

    from daemon.service import DaemonZenoh

    port = free_tcp_port()
    zc = ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], connect=[])

    async def run() -> None:
        dz = DaemonZenoh(zc, "early", ["uav1"])
        await dz.open()
        try:
            def ask() -> tuple[dict[str, Any] | None, str | None]:
                with DaemonClient("early", connect=[f"tcp/127.0.0.1:{port}"]) as c:
                    # its status queryable matched (the session may be slow), one query
                    return status_once_matched(c, REACH_GUARD_S), c.daemon_zid
            st, learnt = await asyncio.to_thread(ask)
            assert st is not None and st["state"] == "STARTING", st
            assert learnt == dz.zid
        finally:
            await dz.close()

    asyncio.run(run())
