"""Command payload validation, parameter merging, and the reply format."""

from __future__ import annotations

import json

import pytest

from daemon.commands import (
    MAX_PAYLOAD_BYTES,
    PlanCommand,
    ReasonCommand,
    merged_planner_params,
    parse_command,
    reply_body,
)
from daemon.errors import CommandRejected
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
