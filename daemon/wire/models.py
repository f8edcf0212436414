"""The daemon's wire payloads, typed on both sides: frozen pydantic models with a ``schema`` field.

The daemon builds them (daemon.wire.payloads) and publishes ``WirePayload.wire()``; the
ground-station
side (daemon.ground.client, daemon.ground.watch_model, daemon.cli.ops) parses every sample with
``parse_*``,
which raises ``PayloadError`` naming the schema and the first problems of a malformed payload
(a wrong or missing ``schema``, a missing ``state``, a wrongly typed field).

Schemas: ``reconfleet.status/1``, ``reconfleet.telemetry/1``, ``reconfleet.progress/1``,
``reconfleet.event/1``, ``reconfleet.reply/1``. Unknown fields are kept (``extra="allow"``): a
newer daemon may add fields, an older client still reads the ones it knows. Nested blocks whose
shape belongs to another module (``plan``, ``planning``, ``safety``, ``recovery``, event
``data``) stay JSON objects.

Ordering: ``status.seq`` orders statuses, ``event.seq`` events; ``state_seq`` (status and every
event, the number of the ``state`` they name: 0 at the daemon's start, +1 at every change, see
daemon.service.state.StateMachine) orders what both say about the state, since the two keys
may arrive in either order. All three restart from 0 with the daemon: they compare only
between samples naming the same ``daemon_zid``. ``state_seq`` came after schema version 1
(optional, absent from older daemons: a client then has no common order; see
daemon.ground.status_tracker).
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from daemon.errors import DaemonError

STATUS_SCHEMA = "reconfleet.status/1"
TELEMETRY_SCHEMA = "reconfleet.telemetry/1"
PROGRESS_SCHEMA = "reconfleet.progress/1"
EVENT_SCHEMA = "reconfleet.event/1"
REPLY_SCHEMA = "reconfleet.reply/1"

Level = Literal["debug", "info", "warning", "error"]
Vec3 = list[float | None]


class PayloadError(DaemonError):
    """A payload that is not what its schema says: ``schema`` expected, ``reason`` why."""

    def __init__(self, schema: str, reason: str) -> None:
        super().__init__(f"malformed {schema} payload: {reason}")
        self.schema = schema
        self.reason = reason


class WirePayload(BaseModel):
    """Base of every published payload: frozen, unknown fields kept, ``schema`` first."""

    model_config = ConfigDict(frozen=True, extra="allow", populate_by_name=True)
    SCHEMA: ClassVar[str] = ""

    schema_: str = Field("", alias="schema", description="the payload's schema (SCHEMA)")
    daemon_zid: str | None = Field(None, description="the daemon's zenoh session (set by "
                                   "daemon.service.zenoh_iface when published)")

    @model_validator(mode="before")
    @classmethod
    def _schema_default(cls, data: Any) -> Any:
        if isinstance(data, dict) and "schema" not in data and "schema_" not in data:
            return {"schema": cls.SCHEMA, **data}
        return data

    def wire(self) -> dict[str, Any]:
        """The JSON object sent: the fields given when built (unset optional ones left out)."""
        d = self.model_dump(exclude_unset=True, by_alias=True)
        return {"schema": self.schema_, **{k: v for k, v in d.items() if k != "schema"}}


class VehicleStatus(BaseModel):
    """One vehicle in the status (``not_connected`` ones carry only state and connected)."""

    model_config = ConfigDict(frozen=True, extra="allow")

    state: str
    connected: bool = False
    flight_mode: str | None = None
    armed: bool | None = None
    in_air: bool | None = None
    battery_pct: float | None = None
    captures_done: int | None = None
    captures_planned: int | None = None

    def wire(self) -> dict[str, Any]:
        return self.model_dump(exclude_unset=True)


class StatusPayload(WirePayload):
    """``reconfleet.status/1``: the daemon's state, >= 2 Hz and on every change."""

    SCHEMA: ClassVar[str] = STATUS_SCHEMA

    # a client needs state and seq (ordering); the daemon always sends fleet_id and t_unix
    state: str
    seq: int
    state_seq: int | None = Field(None, description="the number of ``state`` (module "
                                  "docstring, Ordering)")
    fleet_id: str | None = None
    t_unix: float | None = None
    state_since_unix: float | None = None
    reason: str = ""
    aborting: bool = False
    fleet_phase: str | None = None
    mission_id: str | None = None
    mission_time_s: float | None = None
    clock_rate: float | None = None
    min_separation_m: float | None = None
    min_separation_seen_m: float | None = None
    d_safe_m: float | None = None
    safety: dict[str, Any] | None = None
    vehicles: dict[str, VehicleStatus] = Field(default_factory=dict)
    plan: dict[str, Any] | None = None
    planning: dict[str, Any] | None = None
    unfinished: list[dict[str, Any]] = Field(default_factory=list)
    last_error: str | None = None
    pause_id: int | None = Field(None, description="the pause a resume must name")
    pause_reason: str | None = None
    commands: dict[str, Any] | None = None
    recovery: dict[str, Any] | None = None
    loop_lag_max_ms: float | None = None
    duplicate_autopilot: dict[str, str] | None = Field(
        None, description="vehicle -> what its link heard, for each vehicle of the mission "
        "whose link hears two autopilots with its system id (fleet.mission.flight_watch: it is "
        "landing, out of mission control); absent: none")

    def wire(self) -> dict[str, Any]:
        d = super().wire()
        if "vehicles" in d:
            d["vehicles"] = {k: v.wire() for k, v in self.vehicles.items()}
        return d


class TelemetryPayload(WirePayload):
    """``reconfleet.telemetry/1``: one vehicle's sample, >= 10 Hz while connected."""

    SCHEMA: ClassVar[str] = TELEMETRY_SCHEMA

    vehicle_id: str
    seq: int
    t_daemon_unix: float
    t_sample_unix: float | None = None
    mission_time_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    pos_enu_m: Vec3 | None = None
    vel_enu_mps: Vec3 | None = None
    yaw_rad: float | None = None
    heading_deg: float | None = None
    battery_pct: float | None = None
    flight_mode: str | None = None
    armed: bool | None = None
    in_air: bool | None = None
    link_ok: bool | None = None
    link_quality: float | None = None
    tracking_error_m: float | None = None
    state: str | None = None


class VehicleCaptures(BaseModel):
    model_config = ConfigDict(frozen=True, extra="allow")

    done: int
    planned: int


class CaptureProgress(BaseModel):
    model_config = ConfigDict(frozen=True, extra="allow")

    done: int
    planned: int
    vehicles: dict[str, VehicleCaptures] = Field(default_factory=dict)


class ProgressPayload(WirePayload):
    """``reconfleet.progress/1``: capture and planning progress."""

    SCHEMA: ClassVar[str] = PROGRESS_SCHEMA

    t_unix: float
    state: str
    captures: CaptureProgress
    planning: dict[str, Any] | None = None


class EventPayload(WirePayload):
    """``reconfleet.event/1``: one event (reliable, never dropped)."""

    SCHEMA: ClassVar[str] = EVENT_SCHEMA

    seq: int
    t_unix: float
    kind: str
    level: Level = "info"
    message: str = ""
    vehicle_id: str | None = None
    state: str | None = None
    state_seq: int | None = Field(None, description="the number of ``state`` (module "
                                  "docstring, Ordering); of a ``state`` event: the number of "
                                  "``data.to``")
    mission_time_s: float | None = None
    data: dict[str, Any] = Field(default_factory=dict)


class ReplyPayload(WirePayload):
    """``reconfleet.reply/1``: the answer to a command (``ok`` or the reason it was refused)."""

    SCHEMA: ClassVar[str] = REPLY_SCHEMA

    verb: str
    ok: bool
    error: str | None = None
    state: str | None = None
    state_before: str | None = None
    request_id: str | None = None
    t_unix: float | None = None
    data: dict[str, Any] = Field(default_factory=dict)


P = TypeVar("P", bound=WirePayload)


def describe_validation_error(err: ValidationError) -> str:
    """The first three problems of a pydantic error, each as ``field.path: message``."""
    parts = []
    for e in err.errors()[:3]:
        loc = ".".join(str(p) for p in e["loc"]) or "payload"
        parts.append(f"{loc}: {e['msg']}")
    return "; ".join(parts)


def parse(model: type[P], obj: Any) -> P:
    """``obj`` (decoded JSON) as ``model``; raises ``PayloadError`` naming the problem."""
    schema = model.SCHEMA
    if not isinstance(obj, dict):
        raise PayloadError(schema, f"not a JSON object ({type(obj).__name__})")
    got = obj.get("schema")
    if got != schema:
        raise PayloadError(schema, f"schema is {got!r}, expected {schema!r}")
    try:
        return model.model_validate(obj)
    except ValidationError as err:
        raise PayloadError(schema, describe_validation_error(err)) from err


def status_overtaken(old: dict[str, Any] | None, new: dict[str, Any]) -> bool:
    """Is status ``new`` older than ``old`` of the same daemon (a lower ``seq``: a query reply
    overtaken by the subscription, or the reverse)? Clients keep ``old`` then."""
    return (old is not None and old.get("daemon_zid") == new.get("daemon_zid")
            and isinstance(old.get("seq"), int) and isinstance(new.get("seq"), int)
            and new["seq"] < old["seq"])


def parse_status(obj: Any) -> StatusPayload:
    return parse(StatusPayload, obj)


def parse_telemetry(obj: Any) -> TelemetryPayload:
    return parse(TelemetryPayload, obj)


def parse_progress(obj: Any) -> ProgressPayload:
    return parse(ProgressPayload, obj)


def parse_event(obj: Any) -> EventPayload:
    return parse(EventPayload, obj)


def parse_reply(obj: Any) -> ReplyPayload:
    return parse(ReplyPayload, obj)


SCHEMA_MODELS: dict[str, type[WirePayload]] = {
    m.SCHEMA: m for m in (StatusPayload, TelemetryPayload, ProgressPayload, EventPayload,
                          ReplyPayload)}
