"""The reconfleet config file (YAML), validated with pydantic.

One file describes a whole deployment: the fleet, the scene and its geodetic origin, planner
parameters (camera, limits, d_safe...), flight tolerances, the zenoh session and where missions
are recorded. Every field has a default, so an empty file is a valid config (the built-in demo).
An invalid file raises ``ConfigError`` naming the file, the field and what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from daemon.errors import ConfigError
from fleet.config import FleetConfig, default_fleet
from planner.params import FlightTolerances, GeoOrigin, PlannerParams


class SceneConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    source: str = Field("demo", description="a built-in scene name or a mesh file path")
    origin: GeoOrigin | None = Field(None, description="None: the built-in scene's default")
    ground_z_m: float | None = Field(None, description="ground height of a user mesh")


class ReconfleetConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    fleet_id: str = Field("default", pattern=r"^[A-Za-z0-9_-]{1,32}$")
    scene: SceneConfig = SceneConfig()
    planner: PlannerParams = PlannerParams()
    flight: FlightTolerances = FlightTolerances()
    fleet: FleetConfig = Field(default_factory=default_fleet)
    missions_dir: str = "missions"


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
