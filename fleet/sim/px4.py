"""PX4's MAVLink surface as the simulator reproduces it: flight modes, status bits, constants.

Values are those recorded from PX4 SIH (see /work/shared/reference/px4-sih-mavlink-exchange.md):
custom_mode = (main_mode << 16) | (sub_mode << 24), SYS_STATUS sensor bits, base_mode per mode.
"""

from __future__ import annotations

import enum


class Px4Mode(enum.Enum):
    """The navigation states the simulated autopilot has, with their PX4 (main, sub) modes."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    TAKEOFF = (4, 2)
    LOITER = (4, 3)
    MISSION = (4, 4)
    RTL = (4, 5)
    LAND = (4, 6)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> Px4Mode | None:
        """The mode DO_SET_MODE asks for (param2 main, param3 sub), or None if unknown.

        AUTO with sub 0 is taken as LOITER, like a GCS asking for "Auto" without a sub mode.
        """
        if main == 4 and sub == 0:
            return cls.LOITER
        for mode in cls:
            if mode.value == (main, sub if main == 4 else 0):
                return mode
        return None

    @classmethod
    def parse(cls, name: str) -> Px4Mode:
        """Mode from a user-facing name: 'hold'/'loiter', 'posctl'/'position', 'land', ..."""
        key = name.strip().lower().replace("-", "_")
        aliases = {"hold": cls.LOITER, "loiter": cls.LOITER, "position": cls.POSCTL,
                   "posctl": cls.POSCTL, "altctl": cls.ALTCTL, "altitude": cls.ALTCTL,
                   "land": cls.LAND, "rtl": cls.RTL, "return": cls.RTL, "manual": cls.MANUAL,
                   "offboard": cls.OFFBOARD, "stabilized": cls.STABILIZED}
        if key in aliases:
            return aliases[key]
        raise ValueError(f"unknown flight mode {name!r}; expected one of {sorted(aliases)}")


# MAV_MODE_FLAG bits
MODE_FLAG_CUSTOM_MODE_ENABLED = 0x01
MODE_FLAG_AUTO_ENABLED = 0x04
MODE_FLAG_GUIDED_ENABLED = 0x08
MODE_FLAG_STABILIZE_ENABLED = 0x10
MODE_FLAG_MANUAL_INPUT_ENABLED = 0x40
MODE_FLAG_SAFETY_ARMED = 0x80


def base_mode(mode: Px4Mode, armed: bool) -> int:
    """base_mode as PX4 reports it: 0x1D auto (0x9D armed), 0x11 offboard, 0x51 manual modes."""
    flags = MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_STABILIZE_ENABLED
    main = mode.value[0]
    if main == 4:
        flags |= MODE_FLAG_AUTO_ENABLED | MODE_FLAG_GUIDED_ENABLED
    elif main in (1, 2, 3, 7):
        flags |= MODE_FLAG_MANUAL_INPUT_ENABLED
    if armed:
        flags |= MODE_FLAG_SAFETY_ARMED
    return flags


# MAV_STATE
STATE_UNINIT = 0
STATE_BOOT = 1
STATE_STANDBY = 3
STATE_ACTIVE = 4
STATE_CRITICAL = 5

# MAV_LANDED_STATE
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR_*)
SENSOR_GPS = 0x20
SENSOR_XY_POSITION_CONTROL = 0x4000
SENSOR_LOGGING = 0x01000000
SENSOR_PREARM_CHECK = 0x10000000
# Recorded from PX4 SIH once booted.
SYS_STATUS_PRESENT = 0x0300402D
SYS_STATUS_ENABLED = 0x0301402D
SYS_STATUS_HEALTH = 0x3320C83F

# MAV_RESULT
RESULT_ACCEPTED = 0
RESULT_TEMPORARILY_REJECTED = 1
RESULT_DENIED = 2
RESULT_UNSUPPORTED = 3
RESULT_FAILED = 4

# AUTOPILOT_VERSION as recorded
AUTOPILOT_CAPABILITIES = 0xE8FF
FLIGHT_SW_VERSION = 0x01100000

# MAV_SEVERITY
SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_INFO = 6

GRAVITY_MPS2 = 9.80665
