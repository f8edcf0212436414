"""Command payload validation, parameter merging, and the reply format."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from daemon.config import load_config
from daemon.errors import CommandRejected, ConfigError
from daemon.wire import (
    MAX_PAYLOAD_BYTES,
    PlanCommand,
    ReasonCommand,
    merged_planner_params,
    parse_command,
    reply_body,
)
from planner.params import PlannerParams


@pytest.mark.parametrize(("verb", "payload", "needle"), [
    ("plan", b"{not json", "malformed JSON"),
    ("plan", b"[1, 2]", "must be a JSON object"),
    ("plan", b'"text"', "must be a JSON object"),
    ("plan", b'{"scene": "demo", "colour": "red"}', "colour"),
    ("plan", b'{"n_uavs": 0}', "n_uavs"),
    ("plan", b'{"n_uavs": 12}', "n_uavs"),
    ("plan", b'{"n_uavs": "three"}', "n_uavs"),
    ("plan", b'{"seed": -1}', "seed"),
    ("plan", b'{"scene": ""}', "scene"),
    ("start", b'{"now": true}', "now"),
    ("pause", b'{"reason": 5}', "reason"),
    ("abort", json.dumps({"reason": "x" * 500}).encode(), "reason"),
    ("land", b'{"request_id": "bad id with spaces"}', "request_id"),
    ("fly_to_moon", b"{}", "unknown command"),
    ("plan", b"\xff\xfe", "malformed JSON"),
    ("plan", b" " * (MAX_PAYLOAD_BYTES + 1), "larger than"),
    ("plan", b'{"params": ' + b"[" * 30000 + b"]" * 30000 + b"}", "more than 256 arrays"),
    ("plan", b'{"params": ' + b'{"a": ' * 19 + b"1" + b"}" * 20, "nested deeper than 16"),
    ("plan", b'{"n_uavs": true}', "n_uavs"),
    ("plan", b'{"seed": 1.0}', "seed"),
    ("resume", b'{"pause_id": "1"}', "pause_id"),
    ("start", b'{"expires_unix": NaN}', "expires_unix"),
])
def test_bad_payloads_are_rejected(verb: str, payload: bytes, needle: str) -> None:
    with pytest.raises(CommandRejected) as info:
        parse_command(verb, payload, "IDLE")
    assert needle in str(info.value)
    assert info.value.state == "IDLE"


def test_good_payloads() -> None:
    assert parse_command("start", None, "PLANNED").request_id is None
    assert parse_command("start", b"", "PLANNED").request_id is None
    cmd = parse_command("plan", b'{"scene": "demo", "n_uavs": 2, "seed": 4, '
                        b'"params": {"search": {"max_rounds": 1}}, "request_id": "a-1"}', "IDLE")
    assert isinstance(cmd, PlanCommand) and cmd.n_uavs == 2 and cmd.request_id == "a-1"
    assert isinstance(parse_command("pause", b'{"reason": "wind"}', "EXECUTING"), ReasonCommand)


def test_param_overrides_are_validated_and_merged() -> None:
    base = PlannerParams()
    p = merged_planner_params(base, {"search": {"max_rounds": 2}}, "IDLE")
    assert p.search.max_rounds == 2 and p.search.max_wall_s == base.search.max_wall_s
    assert merged_planner_params(base, {}, "IDLE") is base
    with pytest.raises(CommandRejected, match=r"search\.max_rounds"):
        merged_planner_params(base, {"search": {"max_rounds": 0}}, "IDLE")
    with pytest.raises(CommandRejected, match="nonsense"):
        merged_planner_params(base, {"nonsense": 1}, "IDLE")
    with pytest.raises(CommandRejected, match=r"safety\.d_safe_m"):
        merged_planner_params(base, {"safety": {"d_safe_m": -3}}, "IDLE")


def test_reply_body() -> None:
    body = json.loads(reply_body("start", False, "IDLE", "IDLE", "no plan", "r1"))
    assert body["schema"] == "reconfleet.reply/1"
    assert body["ok"] is False and body["error"] == "no plan" and body["request_id"] == "r1"
    assert body["state"] == "IDLE" and body["verb"] == "start"


@pytest.mark.parametrize(("text", "field"), [
    ("daemon:\n  on_signal: fly\n", "daemon.on_signal"),
    ("daemon:\n  status_rate_hz: 1\n", "daemon.status_rate_hz"),
    ("daemon:\n  telemetry_rate_hz: 5\n", "daemon.telemetry_rate_hz"),
    ("daemon:\n  n_uavs: true\n", "daemon.n_uavs"),
    ("zenoh:\n  mode: router2\n", "zenoh.mode"),
    ("zenoh:\n  lease_ms: 10\n", "zenoh.lease_ms"),
    ("zenoh:\n  listen: ['tcp/192.168.1.5:7447']\n", "loopback"),
    ("zenoh:\n  mode: client\n", "connect endpoint"),
    ("zenoh:\n  security:\n    users_file: u.txt\n    operators: []\n",
     "zenoh.security.operators"),
])
def test_daemon_config_errors_name_the_field(tmp_path: Path, text: str, field: str) -> None:
    f = tmp_path / "c.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(f)
    assert field in str(info.value) and str(f) in str(info.value)


def test_payloads_are_json_with_nulls_for_missing_or_non_finite() -> None:
    import math

    import numpy as np

    from daemon.wire import dumps, status_payload, telemetry_payload

    raw = dumps({"a": float("nan"), "b": np.array([1.5, np.inf]), "c": np.float64(2.0)})
    assert json.loads(raw) == {"a": None, "b": [1.5, None], "c": 2.0}
    tm = telemetry_payload("uav1", {"pos_enu": np.array([1.0, 2.0, 3.0]), "yaw_rad": math.pi,
                                    "link_ok": False, "battery_pct": float("nan")},
                           None, 7, 100.0)
    assert tm["schema"] == "reconfleet.telemetry/1" and tm["pos_enu_m"] == [1.0, 2.0, 3.0]
    assert tm["heading_deg"] == 180.0 and tm["battery_pct"] is None and tm["lat_deg"] is None
    assert tm["link_quality"] == 0.0 and tm["state"] == "lost"
    json.loads(dumps(tm))
    st = status_payload(fleet_id="f", zid="z", seq=1, state="IDLE", since_unix=0.0, reason="",
                        aborting=False, snapshot=None, vehicle_ids=["uav1", "uav2"],
                        mission_id=None, plan=None, planning=None, unfinished=[],
                        last_error=None, d_safe_m=5.0)
    assert st["vehicles"] == {"uav1": {"state": "not_connected", "connected": False},
                              "uav2": {"state": "not_connected", "connected": False}}
    assert st["mission_time_s"] is None and st["min_separation_m"] is None
    from daemon.wire import separation_now_m

    vs = {"a": {"pos_enu": [0, 0, 10], "in_air": True}, "b": {"pos_enu": [3, 4, 10]},
          "c": {"pos_enu": [0, 1, 0], "in_air": False}, "d": {"pos_enu": None}}
    assert separation_now_m(vs) == 5.0
    assert separation_now_m({"a": vs["a"]}) is None


def test_builtin_scene_names_match_the_planner() -> None:
    from daemon.service import BUILTIN_SCENES
    from planner.scene import SCENE_NAMES

    assert tuple(BUILTIN_SCENES) == tuple(SCENE_NAMES)
