"""Which vehicles make up the fleet and how to reach them."""

from __future__ import annotations

import contextlib
import ipaddress

from pydantic import BaseModel, ConfigDict, Field, model_validator

DEFAULT_BASE_PORT = 14540
WILDCARD_HOST = "0.0.0.0"
LISTEN_SCHEMES = ("udpin", "udp", "tcpin")


def endpoint_key(url: str) -> tuple[str, str, str]:
    """A MAVSDK connection URL as (scheme, host, port) in one spelling, for comparing them:
    scheme lower case, trailing ``/`` dropped, ``localhost`` as 127.0.0.1, IP addresses in their
    canonical form (``[::1]`` -> ``::1``), an empty listen host as 0.0.0.0, the port as a number.
    ``serial://`` and anything without ``host:port`` keep their path (host ""), case kept.
    """
    text = url.strip().rstrip("/")
    scheme, sep, rest = text.partition("://")
    if not sep:
        return ("", "", text)
    scheme = scheme.lower()
    host, colon, port = rest.rpartition(":")
    if scheme.startswith("serial") or not colon or not port.isdigit():
        return (scheme, "", rest)
    host = host.strip("[]").lower()
    if host == "localhost":
        host = "127.0.0.1"
    elif not host and scheme in LISTEN_SCHEMES:
        host = WILDCARD_HOST
    with contextlib.suppress(ValueError):  # a host name stays as written (lower case)
        host = str(ipaddress.ip_address(host))
    return (scheme, host, str(int(port)))


def same_endpoint(a: str, b: str) -> bool:
    """Do two URLs name the same link? A listening socket on the wildcard address takes the
    port on every address, so ``udpin://0.0.0.0:P`` and ``udpin://127.0.0.1:P`` collide."""
    ka, kb = endpoint_key(a), endpoint_key(b)
    if ka == kb:
        return True
    listen = ka[0] in LISTEN_SCHEMES and kb[0] in LISTEN_SCHEMES
    wild = {ka[1], kb[1]} & {WILDCARD_HOST, "::"}
    return listen and bool(wild) and ka[2] == kb[2] and bool(ka[1]) and bool(kb[1])


class VehicleConfig(BaseModel):
    """One vehicle. ``url`` is a MAVSDK connection URL; PX4 SITL instance i sends to 14540+i."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: str = Field(pattern=r"^[A-Za-z0-9_-]{1,32}$")
    url: str
    system_id: int = Field(ge=1, le=254)
    launch_enu_m: tuple[float, float, float] | None = Field(
        None, description="launch point in the plan frame; None takes the plan's"
    )
    has_camera: bool = True


class FleetConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    vehicles: list[VehicleConfig] = Field(min_length=1, max_length=9)

    @model_validator(mode="after")
    def _unique(self) -> FleetConfig:
        for attr in ("id", "system_id"):
            values = [getattr(v, attr) for v in self.vehicles]
            dup = {x for x in values if values.count(x) > 1}
            if dup:
                raise ValueError(f"duplicate vehicle {attr}: {sorted(map(str, dup))}")
        urls = [v.url for v in self.vehicles]
        for i, a in enumerate(urls):
            for b in urls[i + 1:]:
                if same_endpoint(a, b):
                    raise ValueError(f"duplicate vehicle url: {a!r} and {b!r} are the same "
                                     "endpoint")
        return self


def default_fleet(n: int = 3, base_port: int = DEFAULT_BASE_PORT) -> FleetConfig:
    """n vehicles like PX4 SITL instances 0..n-1: ids uav1.., sysid i+1, udpin on base+i."""
    if not 1 <= n <= 9:
        raise ValueError(f"fleet size must be 1 to 9, got {n}")
    return FleetConfig(vehicles=[
        VehicleConfig(id=f"uav{i + 1}", url=f"udpin://127.0.0.1:{base_port + i}",
                      system_id=i + 1)
        for i in range(n)
    ])
