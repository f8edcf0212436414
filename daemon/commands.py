"""Ground-station command payloads, validated with pydantic, and the reply format.

A command is a zenoh query on ``reconfleet/<fleet_id>/cmd/<verb>`` whose payload is a JSON object
(an empty payload counts as ``{}``). Every payload is validated before anything happens: malformed
JSON, an unknown verb, an unknown or wrongly typed field, an out-of-range value give an error
reply naming the problem and change nothing. Every model accepts an optional ``request_id``
(echoed in the reply) and forbids any other field.

Replies (schema ``reconfleet.reply/1``) are sent with ``query.reply`` when ``ok`` and with
``query.reply_err`` otherwise; both carry the same JSON body.
"""

from __future__ import annotations

import json
import time
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from daemon.errors import CommandRejected
from daemon.state import VERBS
from planner.params import PlannerParams

MAX_PAYLOAD_BYTES = 65536
REPLY_SCHEMA = "reconfleet.reply/1"


class _Command(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    request_id: str | None = Field(None, max_length=64, pattern=r"^[A-Za-z0-9_.:-]*$")


class PlanCommand(_Command):
    """``cmd/plan``: plan a mission. Fields left out take the daemon's config."""

    scene: str | None = Field(
        None, min_length=1, max_length=64,
        description="a built-in scene name or the configured scene; None: the configured one",
    )
    params: dict[str, Any] = Field(
        default_factory=dict,
        description="overrides of planner parameters (nested like PlannerParams), merged over "
        "the config's and validated",
    )
    n_uavs: int | None = Field(None, ge=1, le=9, description="None: the config's fleet size")
    seed: int | None = Field(None, ge=0, le=2**31 - 1)


class StartCommand(_Command):
    """``cmd/start``: check the current plan (daemon.flight_gate), then connect, preflight,
    take off and fly it."""

    accept_incomplete: bool = Field(
        False, strict=True, description="fly a plan marked incomplete (stopped short of its "
        "coverage target); only an explicit true")


class ReasonCommand(_Command):
    """``pause``, ``resume``, ``abort``, ``return``, ``land``: an optional operator note."""

    reason: str | None = Field(None, max_length=200)


COMMAND_MODELS: dict[str, type[_Command]] = {
    "plan": PlanCommand,
    "start": StartCommand,
    "pause": ReasonCommand,
    "resume": ReasonCommand,
    "abort": ReasonCommand,
    "return": ReasonCommand,
    "land": ReasonCommand,
}
assert set(COMMAND_MODELS) == set(VERBS)


def _describe(err: ValidationError) -> str:
    parts = []
    for e in err.errors()[:3]:
        loc = ".".join(str(p) for p in e["loc"]) or "payload"
        parts.append(f"{loc}: {e['msg']}")
    return "; ".join(parts)


def parse_command(verb: str, payload: bytes | None, state: str) -> _Command:
    """Validate one command; raises ``CommandRejected`` naming the problem."""
    model = COMMAND_MODELS.get(verb)
    if model is None:
        raise CommandRejected(verb, f"unknown command; known: {', '.join(VERBS)}", state)
    raw = payload or b""
    if len(raw) > MAX_PAYLOAD_BYTES:
        raise CommandRejected(verb, f"payload larger than {MAX_PAYLOAD_BYTES} bytes", state)
    text = raw.decode("utf-8", errors="replace").strip()
    try:
        data = json.loads(text) if text else {}
    except json.JSONDecodeError as err:
        raise CommandRejected(verb, f"malformed JSON: {err.msg} at char {err.pos}", state) from err
    if not isinstance(data, dict):
        raise CommandRejected(verb, "payload must be a JSON object", state)
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise CommandRejected(verb, f"invalid payload: {_describe(err)}", state) from err


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def merged_planner_params(base: PlannerParams, overrides: dict[str, Any],
                          state: str) -> PlannerParams:
    """``base`` with ``overrides`` merged in; invalid fields raise ``CommandRejected``."""
    if not overrides:
        return base
    try:
        return PlannerParams.model_validate(_deep_merge(base.model_dump(), overrides))
    except ValidationError as err:
        raise CommandRejected("plan", f"invalid params: {_describe(err)}", state) from err


def reply_body(verb: str, ok: bool, state: str, state_before: str, error: str | None = None,
               request_id: str | None = None, data: dict[str, Any] | None = None) -> bytes:
    """The JSON reply to a command."""
    return json.dumps({
        "schema": REPLY_SCHEMA,
        "verb": verb,
        "ok": ok,
        "error": error,
        "state": state,
        "state_before": state_before,
        "request_id": request_id,
        "t_unix": time.time(),
        "data": data or {},
    }, separators=(",", ":")).encode()
