"""Which vehicles make up the fleet and how to reach them."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

DEFAULT_BASE_PORT = 14540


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
        for attr in ("id", "system_id", "url"):
            values = [getattr(v, attr) for v in self.vehicles]
            dup = {x for x in values if values.count(x) > 1}
            if dup:
                raise ValueError(f"duplicate vehicle {attr}: {sorted(map(str, dup))}")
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
