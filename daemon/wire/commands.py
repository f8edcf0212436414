"""Ground-station command payloads, validated with pydantic, and the reply format.

A command is a zenoh query on ``reconfleet/<fleet_id>/cmd/<verb>`` whose payload is a JSON object
(an empty payload counts as ``{}``). Every payload is validated before anything happens: malformed
JSON, an unknown verb, an unknown or wrongly typed field, an out-of-range value give an error
reply naming the problem and change nothing. Types are strict (``true`` is not the number 1,
``"3"`` is not 3), nesting deeper than ``max_depth`` or more than ``MAX_JSON_CONTAINERS``
brackets is malformed (checked before decoding: junk costs microseconds). Every model accepts an
optional ``request_id`` (echoed in the reply) and ``expires_unix`` (the command's expiry, wall
clock; see daemon.service.command_gate) and forbids any other field; ``resume`` names the
``pause_id``
it answers (from the status).

Replies (schema ``reconfleet.reply/1``) are sent with ``query.reply`` when ``ok`` and with
``query.reply_err`` otherwise; both carry the same JSON body.
"""

from __future__ import annotations

import json
import time
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from daemon.errors import CommandRejected
from daemon.service.state import VERBS
from daemon.wire.models import (  # noqa: F401  (REPLY_SCHEMA re-exported)
    REPLY_SCHEMA,
    ReplyPayload,
    describe_validation_error,
)
from planner.params import PlannerParams

MAX_PAYLOAD_BYTES = 65536
MAX_JSON_DEPTH = 16
MAX_JSON_CONTAINERS = 256  # "[" and "{" in a payload (strings included): a cheap bound
_TOO_DEEP = object()


class Command(BaseModel):
    """What every command carries (its verb's model adds the rest)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    request_id: str | None = Field(None, max_length=64, pattern=r"^[A-Za-z0-9_.:-]*$")
    expires_unix: float | None = Field(
        None, gt=0, allow_inf_nan=False,
        description="wall-clock time after which the daemon drops the command unexecuted; "
        "None: arrival + daemon.commands.ttl_s")


class PlanCommand(Command):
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


class StartCommand(Command):
    """``cmd/start``: check the current plan (daemon.service.flight_gate), then connect, preflight,
    take off and fly it."""

    accept_incomplete: bool = Field(
        False, strict=True, description="fly a plan marked incomplete (stopped short of its "
        "coverage target); only an explicit true")


class ReasonCommand(Command):
    """``pause``, ``resume``, ``abort``, ``return``, ``land``, ``next_sortie``: an optional
    operator note."""

    reason: str | None = Field(None, max_length=200)


class ResumeCommand(ReasonCommand):
    """``resume``: lifts the pause it names (``pause_id`` from the status); any other is
    refused, so a resume sent before a newer (e.g. safety) pause cannot lift that one."""

    pause_id: int | None = Field(None, ge=0, description="the status pause_id being answered")


class DropCommand(ReasonCommand):
    """``drop``: the vehicle leaves the mission for good; the others are re-planned."""

    vehicle: str = Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_.-]+$",
                         description="the vehicle id")


COMMAND_MODELS: dict[str, type[Command]] = {
    "plan": PlanCommand,
    "start": StartCommand,
    "pause": ReasonCommand,
    "resume": ResumeCommand,
    "abort": ReasonCommand,
    "return": ReasonCommand,
    "land": ReasonCommand,
    "drop": DropCommand,
    "next_sortie": ReasonCommand,  # SWAP: fly the next sortie (as resume there)
}
assert set(COMMAND_MODELS) == set(VERBS)


def json_depth_over(obj: Any, max_depth: int) -> bool:
    """Is ``obj`` (parsed JSON) nested deeper than ``max_depth`` containers? Iterative."""
    stack: list[tuple[Any, int]] = [(obj, 1)]
    while stack:
        x, d = stack.pop()
        if isinstance(x, dict):
            children: Any = x.values()
        elif isinstance(x, list):
            children = x
        else:
            continue
        if d > max_depth:
            return True
        stack.extend((c, d + 1) for c in children if isinstance(c, dict | list))
    return False


def parse_command(verb: str, payload: bytes | None, state: str,
                  max_bytes: int = MAX_PAYLOAD_BYTES,
                  max_depth: int = MAX_JSON_DEPTH) -> Command:
    """Validate one command; raises ``CommandRejected`` naming the problem."""
    model = COMMAND_MODELS.get(verb)
    if model is None:
        raise CommandRejected(verb, f"unknown command; known: {', '.join(VERBS)}", state)
    raw = payload or b""
    if len(raw) > max_bytes:
        raise CommandRejected(verb, f"payload larger than {max_bytes} bytes", state)
    # cheap bound first (C-speed count): deep nesting never reaches the recursive decoder
    if raw.count(b"[") + raw.count(b"{") > MAX_JSON_CONTAINERS:
        raise CommandRejected(verb, f"malformed JSON: more than {MAX_JSON_CONTAINERS} arrays "
                              "and objects (brackets)", state)
    try:
        data = json.loads(raw) if raw.strip() else {}
    except json.JSONDecodeError as err:
        raise CommandRejected(verb, f"malformed JSON: {err.msg} at char {err.pos}", state) from err
    except UnicodeDecodeError as err:
        raise CommandRejected(verb, "malformed JSON: not UTF-8", state) from err
    except RecursionError:
        data = _TOO_DEEP  # nested beyond the interpreter's limit: refused below, no traceback
    if data is _TOO_DEEP or json_depth_over(data, max_depth):
        raise CommandRejected(verb, f"malformed JSON: nested deeper than {max_depth} levels",
                              state)
    if not isinstance(data, dict):
        raise CommandRejected(verb, "payload must be a JSON object", state)
    try:
        return model.model_validate(data)
    except ValidationError as err:
        why = describe_validation_error(err)
        raise CommandRejected(verb, f"invalid payload: {why}", state) from err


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
    try:  # strict, from JSON text: true is not 1, "3" is not 3
        merged = _deep_merge(base.model_dump(mode="json"), overrides)
        return PlannerParams.model_validate_json(json.dumps(merged), strict=True)
    except ValidationError as err:
        why = describe_validation_error(err)
        raise CommandRejected("plan", f"invalid params: {why}", state) from err


def reply_body(verb: str, ok: bool, state: str, state_before: str, error: str | None = None,
               request_id: str | None = None, data: dict[str, Any] | None = None) -> bytes:
    """The JSON reply to a command (``daemon.wire.models.ReplyPayload``)."""
    reply = ReplyPayload(verb=verb, ok=ok, error=error, state=state, state_before=state_before,
                         request_id=request_id, t_unix=time.time(), data=data or {})
    return json.dumps(reply.wire(), separators=(",", ":")).encode()
