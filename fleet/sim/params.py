"""The simulated autopilot's PX4 parameters and their MAVLink encoding.

Names, types and defaults are PX4's (v1.16). Integer parameters travel "bytewise" in the float
field of PARAM_VALUE / PARAM_SET, as PX4 does (MAVSDK knows this for PX4 autopilots).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

# MAV_PARAM_TYPE
PARAM_TYPE_INT32 = 6
PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float | int
    is_int: bool
    description: str


_DEFS: tuple[ParamDef, ...] = (
    ParamDef("MIS_TAKEOFF_ALT", 2.5, False, "takeoff altitude above home, m"),
    ParamDef("COM_OF_LOSS_T", 1.0, False, "offboard setpoint timeout, s"),
    ParamDef("COM_OBL_RC_ACT", 0, True,
             "offboard loss action: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold"),
    ParamDef("COM_RCL_EXCEPT", 0, True, "RC loss exceptions bitmask (4 = offboard)"),
    ParamDef("NAV_DLL_ACT", 0, True, "data link loss action: 0 off, 1 Hold, 2 Return, 3 Land"),
    ParamDef("COM_DL_LOSS_T", 10, True, "data link (GCS heartbeat) loss timeout, s"),
    ParamDef("COM_LOW_BAT_ACT", 0, True,
             "battery failsafe: 0 warn, 1 Return, 2 Land, 3 Return then Land"),
    ParamDef("BAT_LOW_THR", 0.15, False, "low battery threshold (fraction)"),
    ParamDef("BAT_CRIT_THR", 0.07, False, "critical battery threshold (fraction)"),
    ParamDef("BAT_EMERGEN_THR", 0.05, False, "emergency battery threshold (fraction)"),
    ParamDef("GF_ACTION", 2, True, "geofence action: 0 none, 1 warn, 2 Hold, 3 Return, 4 Term"),
    ParamDef("COM_DISARM_PRFLT", 10.0, False, "auto-disarm if no takeoff after arming, s"),
    ParamDef("COM_DISARM_LAND", 2.0, False, "auto-disarm after landing, s"),
    ParamDef("MPC_XY_VEL_MAX", 12.0, False, "horizontal velocity limit, m/s"),
    ParamDef("MPC_Z_VEL_MAX_UP", 3.0, False, "climb rate limit, m/s"),
    ParamDef("MPC_Z_VEL_MAX_DN", 1.5, False, "descent rate limit, m/s"),
    ParamDef("MPC_XY_P", 0.95, False, "horizontal position gain, 1/s"),
    # The three parameters the fleet's acceleration feed-forward reads (fleet.stream.feedforward)
    # set to what describes THIS simulator's dynamics (fleet.sim.dynamics: a point mass, no drag,
    # no D term in the velocity loop), so a read is answered (PX4 leaves an unknown name
    # unanswered: MAVSDK's ~3 s timeout on every takeoff) and yields no correction. PX4 SIH's
    # values differ (SIH_KDV 1.0, MPC_XY_VEL_D_ACC 0.2); the dynamics honour a written value.
    ParamDef("MPC_XY_VEL_D_ACC", 0.0, False,
             "horizontal velocity-loop D gain, s (0: this simulator's loop has no D term)"),
    ParamDef("SIH_KDV", 0.0, False, "linear drag coefficient, N s/m (0: no drag here)"),
    ParamDef("SIH_MASS", 1.0, False,
             "vehicle mass, kg (PX4's default; the dynamics are per unit mass: only "
             "SIH_KDV / SIH_MASS matters)"),
    ParamDef("MPC_Z_P", 1.0, False, "vertical position gain, 1/s"),
    ParamDef("MPC_TILTMAX_AIR", 45.0, False, "maximum tilt, deg"),
    ParamDef("MPC_XY_CRUISE", 5.0, False, "cruise speed of auto modes (RTL), m/s"),
    ParamDef("MPC_LAND_SPEED", 0.7, False, "landing descent rate, m/s"),
    ParamDef("MPC_TKO_SPEED", 1.5, False, "takeoff climb rate, m/s"),
    ParamDef("RTL_RETURN_ALT", 60.0, False, "return altitude above home, m"),
    ParamDef("RTL_DESCEND_ALT", 30.0, False, "descend to this before landing at home, m"),
    ParamDef("SYS_FAILURE_EN", 0, True, "enable failure injection"),
    ParamDef("MAV_SYS_ID", 1, True, "MAVLink system id"),
    ParamDef("MAV_COMP_ID", 1, True, "MAVLink component id"),
)

PARAM_DEFS: dict[str, ParamDef] = {d.name: d for d in _DEFS}


def int_to_wire_float(value: int) -> float:
    """PX4 bytewise encoding: the int32's bytes reinterpreted as a float32."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def wire_float_to_int(value: float) -> int:
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


class ParamStore:
    """Typed parameter values by name and index; not thread-safe (owned by one vehicle)."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._names = [d.name for d in _DEFS]
        self._values: dict[str, float | int] = {d.name: d.default for d in _DEFS}
        self.generation = 0  # counts writes (PX4's parameter_update notifications)
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @property
    def count(self) -> int:
        return len(self._names)

    def names(self) -> list[str]:
        return list(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def index(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def get(self, name: str) -> float:
        return float(self._values[name])

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def set(self, name: str, value: float) -> None:
        """Set by name; raises KeyError for an unknown name (a MAVLink client gets silence)."""
        d = PARAM_DEFS.get(name)
        if d is None:
            raise KeyError(f"unknown parameter {name!r}")
        new = round(value) if d.is_int else float(value)
        if new != self._values[name]:  # PX4 notifies parameter_update only on a change
            self.generation += 1
        self._values[name] = new

    def wire(self, name: str) -> tuple[float, int]:
        """(param_value as sent, param_type) for PARAM_VALUE."""
        d = PARAM_DEFS[name]
        if d.is_int:
            return int_to_wire_float(int(self._values[name])), PARAM_TYPE_INT32
        return float(self._values[name]), PARAM_TYPE_REAL32

    def set_from_wire(self, name: str, value: float, param_type: int) -> None:
        """PARAM_SET: int types carry their bytes in the float; the stored type wins."""
        numeric = float(wire_float_to_int(value)) if param_type != PARAM_TYPE_REAL32 else value
        self.set(name, numeric)
