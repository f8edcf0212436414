"""The zenoh side both ends share (the daemon's daemon.service.zenoh_iface, the ground tools'
daemon.ground.client): the key space of one fleet (``KeySpace``), the payload encoding
(``dumps``: compact JSON, NaN/inf as null) and the session configuration (``session_config``:
scouting always off).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import zenoh

from daemon.config import ZenohConfig
from daemon.errors import DaemonError


@dataclass(frozen=True)
class KeySpace:
    """Every key the daemon uses for one fleet."""

    fleet_id: str

    @property
    def root(self) -> str:
        return f"reconfleet/{self.fleet_id}"

    @property
    def status(self) -> str:
        return f"{self.root}/status"

    def telemetry(self, vehicle_id: str) -> str:
        return f"{self.root}/vehicles/{vehicle_id}/telemetry"

    @property
    def telemetry_all(self) -> str:
        return f"{self.root}/vehicles/*/telemetry"

    @property
    def progress(self) -> str:
        return f"{self.root}/mission/progress"

    @property
    def events(self) -> str:
        return f"{self.root}/events"

    @property
    def plan(self) -> str:
        return f"{self.root}/plan"

    def cmd(self, verb: str) -> str:
        return f"{self.root}/cmd/{verb}"

    @property
    def cmd_all(self) -> str:
        return f"{self.root}/cmd/**"

    @property
    def alive_daemon(self) -> str:
        return f"{self.root}/alive/daemon"

    def alive_vehicle(self, vehicle_id: str) -> str:
        return f"{self.root}/alive/vehicles/{vehicle_id}"

    @property
    def alive_all(self) -> str:
        return f"{self.root}/alive/**"


def dumps(obj: Any) -> bytes:
    """Compact JSON; numpy values converted, NaN/inf as null (JSON has no NaN)."""
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False,
                          default=_json_default).encode()
    except ValueError:
        return json.dumps(_finite(obj), separators=(",", ":"), allow_nan=False,
                          default=_json_default).encode()


def _finite(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    tolist = getattr(x, "tolist", None)
    if callable(tolist):
        return _finite(tolist())
    return x


def _json_default(o: Any) -> Any:
    tolist = getattr(o, "tolist", None)
    if callable(tolist):
        return tolist()
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def session_config(zc: ZenohConfig, extra: dict[str, Any] | None = None,
                   listen: bool = True) -> zenoh.Config:
    """A zenoh Config from ours: file first, then mode, endpoints, scouting off, lease, extra.

    Multicast and gossip scouting are always off: nothing reaches beyond the configured
    endpoints. ``listen=False`` gives a client-side session that only connects.
    """
    try:
        conf = zenoh.Config.from_file(zc.config_file) if zc.config_file else zenoh.Config()
    except zenoh.ZError as err:
        raise DaemonError(f"zenoh config file {zc.config_file}: {err}") from err
    entries: dict[str, Any] = {
        "mode": zc.mode,
        "listen/endpoints": list(zc.listen) if listen else [],
        "connect/endpoints": list(zc.connect),
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
        "transport/link/tx/lease": zc.lease_ms,
        "transport/link/tx/keep_alive": zc.keep_alive,
    }
    entries.update(extra or {})
    for key, value in entries.items():
        try:
            conf.insert_json5(key, json.dumps(value))
        except zenoh.ZError as err:
            # The value may hold a password: name the key only.
            raise DaemonError(f"zenoh config {key}: invalid value ({type(err).__name__})") from err
    return conf


__all__ = ["KeySpace", "dumps", "session_config"]
