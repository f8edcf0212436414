"""The reconfleet config file (YAML), validated with pydantic.

One file describes a whole deployment: the fleet, the scene and its geodetic origin, planner
parameters (camera, limits, d_safe...), flight tolerances, the zenoh session and where missions
are recorded. Every field has a default, so an empty file is a valid config (the built-in demo).
An invalid file raises ``ConfigError`` naming the file, the field and what is wrong.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, SecretStr, ValidationError, model_validator

from daemon.errors import ConfigError
from fleet.link import FleetConfig, default_fleet
from fleet.params import FlightTolerances
from planner.params import GeoOrigin, PlannerParams


class SceneConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    source: str = Field("demo", description="a built-in scene name or a mesh file path")
    origin: GeoOrigin | None = Field(None, description="None: the built-in scene's default")
    ground_z_m: float | None = Field(None, description="ground height of a user mesh")


DEFAULT_ZENOH_ENDPOINT = "tcp/127.0.0.1:7447"


def endpoint_host(endpoint: str) -> str:
    """The host part of a zenoh endpoint ``proto/host:port[#...]`` (brackets of IPv6 removed)."""
    body = endpoint.split("#", 1)[0].split("?", 1)[0]
    if "/" not in body:
        raise ValueError(f"zenoh endpoint {endpoint!r} is not proto/host:port")
    addr = body.split("/", 1)[1]
    host = addr.rsplit(":", 1)[0] if ":" in addr else addr
    return host.strip("[]")


def is_loopback_endpoint(endpoint: str) -> bool:
    host = endpoint_host(endpoint)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class TlsConfig(BaseModel):
    """TLS for the zenoh links (endpoints ``tls/host:port``). Paths to PEM files."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    root_ca_certificate: str = Field(description="CA that signed the peer certificates")
    certificate: str | None = Field(None, description="this node's certificate (listening side)")
    private_key: str | None = Field(None, description="this node's private key (listening side)")
    mutual: bool = Field(False, description="require client certificates too (mTLS)")


class SecurityConfig(BaseModel):
    """Authentication and access control of the daemon's zenoh session.

    ``users_file`` holds ``user:password`` lines (zenoh's usrpwd dictionary); ``operators`` may
    query ``cmd/**``; both they and ``viewers`` may subscribe, query ``status`` and ``plan`` and
    watch liveliness, and nothing else: no put, delete, liveliness token, queryable or reply on
    the fleet's keys (only the daemon speaks for the fleet). Everything else is denied (zenoh
    denials are silent: the client gets no reply). Rules: ``daemon.service.security.acl_rules``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    users_file: str = Field(description="zenoh usrpwd dictionary: one user:password a line")
    operators: list[str] = Field(min_length=1, description="usernames allowed to command")
    viewers: list[str] = Field(default_factory=list, description="usernames that only watch")
    user: str | None = Field(None, description="the daemon's own username (outgoing links)")
    password: SecretStr | None = Field(None, description="the daemon's own password")
    tls: TlsConfig | None = None

    @model_validator(mode="after")
    def _disjoint(self) -> SecurityConfig:
        both = set(self.operators) & set(self.viewers)
        if both:
            raise ValueError(f"users both operator and viewer: {sorted(both)}")
        return self


class ZenohConfig(BaseModel):
    """The daemon's one zenoh session.

    Default: peer mode listening on tcp/127.0.0.1:7447, multicast and gossip scouting off, lease
    2000 ms so that a killed daemon's liveliness token vanishes in about 1.5 to 2.5 s (zenoh's
    default lease of 10 s takes about 9 s). Endpoints must be loopback unless
    ``allow_remote`` is set: the defaults never reach beyond this machine.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["peer", "client", "router"] = "peer"
    listen: list[str] = Field(default_factory=lambda: [DEFAULT_ZENOH_ENDPOINT])
    connect: list[str] = Field(default_factory=list)
    lease_ms: int = Field(2000, ge=500, le=60000, description="transport/link/tx/lease")
    keep_alive: int = Field(4, ge=1, le=20, description="keep-alives per lease")
    allow_remote: bool = Field(False, description="permit endpoints that are not loopback")
    config_file: str | None = Field(
        None, description="a zenoh json5 file applied first; the fields here override it"
    )
    security: SecurityConfig | None = None
    event_queue_max: int = Field(
        1000, ge=16, le=1_000_000, description="events waiting to be sent at most "
        "(daemon.service.event_queue): when full, the oldest info event (telemetry-like: "
        "status texts, flight modes, progress) is dropped, counted and logged; state changes, "
        "phases, summaries and every warning or error are never dropped")

    @model_validator(mode="after")
    def _check_endpoints(self) -> ZenohConfig:
        for ep in [*self.listen, *self.connect]:
            try:
                loop_ok = is_loopback_endpoint(ep)
            except ValueError as err:
                raise ValueError(str(err)) from err
            if not loop_ok and not self.allow_remote:
                raise ValueError(
                    f"endpoint {ep!r} is not a loopback address (set allow_remote: true)"
                )
        if self.mode == "client" and not self.connect:
            raise ValueError("client mode needs at least one connect endpoint")
        if self.security and self.security.tls:
            bad = [ep for ep in [*self.listen, *self.connect] if not ep.startswith("tls/")]
            if bad:
                raise ValueError(f"TLS is configured but these endpoints are not tls/: {bad}")
        return self


class CommandLimits(BaseModel):
    """How the daemon admits commands (daemon.service.command_gate): bounded queue, per-client rate,
    expiry, cheap validation. Safety verbs (abort, land, return, pause) skip the rate limit and
    go ahead of every other command."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    queue_max: int = Field(32, ge=1, le=1024, description="commands waiting at most; more get "
                           "a 'busy' reply (a safety verb displaces a lower-priority one)")
    rate_hz: float = Field(10.0, gt=0, le=1000, description="per client: sustained commands/s "
                           "(plan, start, resume and invalid ones)")
    burst: int = Field(20, ge=1, le=1000, description="per client: commands in a burst")
    total_rate_hz: float = Field(50.0, gt=0, le=10000, description="all clients together: "
                                 "valid commands/s other than safety verbs (client ids are "
                                 "not authenticated; this bounds the loop's share)")
    max_clients: int = Field(256, ge=1, description="rate buckets kept (oldest dropped)")
    ttl_s: float = Field(3.0, gt=0, le=60, description="expiry of a command that names none "
                         "(from its arrival)")
    max_ttl_s: float = Field(30.0, gt=0, le=300, description="an expiry further ahead is "
                             "refused; no command waits longer than this in the queue")
    max_payload_bytes: int = Field(65536, ge=256, description="plan payloads")
    max_small_payload_bytes: int = Field(4096, ge=256, description="every other verb")
    max_json_depth: int = Field(16, ge=2, le=64, description="deeper nesting is malformed")
    request_ids_per_client: int = Field(
        1024, ge=1, le=100_000, description="per client (at most max_clients of them): the "
        "request_ids of admitted commands remembered; a command naming one again is refused "
        "'duplicate request_id' and never runs twice (oldest forgotten first)")
    request_id_ttl_s: float = Field(
        600.0, gt=0, le=86400, description="how long an admitted command's request_id is "
        "remembered (a replay later than this and than its expires_unix is not recognised)")


class DaemonConfig(BaseModel):
    """Behaviour of ``reconfleet daemon``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    on_signal: Literal["land", "return"] = Field(
        "land", description="SIGINT/SIGTERM in flight: pause, hold, then land where they are or "
        "fly the return legs home and land"
    )
    signal_hold_s: float = Field(2.0, ge=0, le=30, description="hold before landing on a signal")
    status_rate_hz: float = Field(4.0, ge=2.0, le=50.0)
    telemetry_rate_hz: float = Field(10.0, ge=10.0, le=50.0)
    progress_rate_hz: float = Field(1.0, gt=0, le=10.0)
    n_uavs: int | None = Field(None, ge=1, le=9, strict=True,
                               description="None: one per fleet vehicle (true is not 1)")
    plan_timeout_s: float = Field(900.0, gt=0, description="a planning run longer than this fails")
    vehicle_liveliness: bool = Field(True, description="a liveliness token per connected vehicle")
    commands: CommandLimits = CommandLimits()
    recover_on_start: bool = Field(
        True, description="at start-up, reconnect to the vehicles of an unfinished mission that "
        "was flying (state RECOVERING: return / land / abort accepted); off: only list it")
    mission_report: bool = Field(
        True, description="after a flight, write report.png and report.html to the mission "
        "directory (``reconfleet report DIR`` makes them later); tests that do not look at "
        "the report turn it off")
    planning_worker: str = Field(
        "daemon.service.planning:plan_in_worker", pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$",
        description="module:function run in the planning process (advanced; tests use a quick "
        "synthetic planner)",
    )


class ReconfleetConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    fleet_id: str = Field("default", pattern=r"^[A-Za-z0-9_-]{1,32}$")
    scene: SceneConfig = SceneConfig()
    planner: PlannerParams = PlannerParams()
    flight: FlightTolerances = FlightTolerances()
    fleet: FleetConfig = Field(default_factory=default_fleet)
    missions_dir: str = "missions"
    zenoh: ZenohConfig = ZenohConfig()
    daemon: DaemonConfig = DaemonConfig()

    def redacted(self) -> dict[str, Any]:
        """The config as JSON-ready data with every secret replaced by ``"**********"``."""
        return self.model_dump(mode="json")


def _field_path(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc)


def load_config(path: str | Path | None) -> ReconfleetConfig:
    """Load and validate a config file; ``None`` gives the built-in defaults."""
    if path is None:
        return ReconfleetConfig()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(str(p), f"cannot read the file ({err.strerror})") from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(str(p), f"not valid YAML: {err}") from err
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(str(p), "the top level must be a mapping")
    try:
        return ReconfleetConfig.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        raise ConfigError(str(p), first["msg"], field=_field_path(first["loc"])) from err
