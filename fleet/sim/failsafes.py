"""The simulated autopilot's failsafes (PX4 commander semantics, see fleet.sim.autopilot).

- GPS loss in the air, in a mode that needs a position -> LAND without position;
- offboard loss, OFFBOARD_LOSS_LATENCY_S after COM_OF_LOSS_T without a setpoint (SIH: 1.05-1.09
  s after the last one) -> COM_OBL_RC_ACT as PX4's failsafe framework maps it: 0 Position,
  1 Altitude, 2 Manual (Stabilized): the user-takeover fallbacks; without RC the vehicle sinks at
  MPC_LAND_SPEED in that mode (recorded for 0: POSCTL), and they clear when setpoints resume
  (the intended mode stays OFFBOARD); 3 Return, 4 Land, 5 Hold latch until a mode change or
  disarm; 6 Terminate / 7 Disarm are simulated as Land (the simulator never drops a vehicle);
- data link loss (GCS heartbeat older than COM_DL_LOSS_T) -> NAV_DLL_ACT 1 Hold, 2 Return, 3 Land;
- battery at BAT_CRIT_THR -> COM_LOW_BAT_ACT (1 Return, 2 Land, 3 Return), at BAT_EMERGEN_THR Land.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from fleet.sim import px4
from fleet.sim.battery import Battery
from fleet.sim.params import ParamStore
from fleet.sim.px4 import Px4Mode

OFFBOARD_LOSS_LATENCY_S = 0.06  # commander's check period: 1.06 s with COM_OF_LOSS_T = 1
OFFBOARD_LOSS_FALLBACK = {0: Px4Mode.POSCTL, 1: Px4Mode.ALTCTL, 2: Px4Mode.STABILIZED}
OFFBOARD_LOSS_LATCHED = {3: Px4Mode.RTL, 4: Px4Mode.LAND, 5: Px4Mode.LOITER}

POSITION_MODES = {Px4Mode.POSCTL, Px4Mode.LOITER, Px4Mode.TAKEOFF, Px4Mode.RTL,
                  Px4Mode.OFFBOARD, Px4Mode.MISSION, Px4Mode.AUTO_READY, Px4Mode.LAND}


class FailsafeHost(Protocol):
    """What the failsafes read and drive on their vehicle (``fleet.sim.autopilot.Autopilot``
    is one): the failsafes module does not import the autopilot, the autopilot imports it."""

    store: ParamStore
    battery: Battery
    say: Callable[[int, str], None]
    mode: Px4Mode
    intended_mode: Px4Mode
    failsafe: str | None
    gps_ok: bool
    gcs_last_t: float | None
    dll_active: bool
    battery_level: int
    t: float

    @property
    def in_air(self) -> bool: ...

    def setpoints_fresh(self, grace_s: float = 0.0) -> bool: ...

    def trigger(self, reason: str, mode: Px4Mode, clears: bool) -> None: ...


def check(ap: FailsafeHost) -> None:
    """Run every armed step: GPS, offboard, data link and battery failsafes."""
    st = ap.store
    if (not ap.gps_ok and ap.in_air and ap.failsafe != "gps loss"
            and ap.mode in POSITION_MODES):
        ap.trigger("gps loss", Px4Mode.LAND, clears=False)
    if (ap.intended_mode is Px4Mode.OFFBOARD and ap.mode is Px4Mode.OFFBOARD
            and not ap.setpoints_fresh(OFFBOARD_LOSS_LATENCY_S)):
        act = st.get_int("COM_OBL_RC_ACT")
        if act in OFFBOARD_LOSS_FALLBACK:
            ap.trigger("offboard loss", OFFBOARD_LOSS_FALLBACK[act], clears=True)
        else:
            ap.trigger("offboard loss", OFFBOARD_LOSS_LATCHED.get(act, Px4Mode.LAND),
                       clears=False)
    dll = st.get_int("NAV_DLL_ACT")
    if (ap.gcs_last_t is not None and not ap.dll_active
            and ap.t - ap.gcs_last_t > st.get("COM_DL_LOSS_T")):
        ap.dll_active = True
        ap.say(px4.SEVERITY_CRITICAL, "Connection to ground station lost")
        if dll in (1, 2, 3) and ap.in_air:
            target = {1: Px4Mode.LOITER, 2: Px4Mode.RTL, 3: Px4Mode.LAND}[dll]
            ap.trigger("data link loss", target, clears=False)
    _battery(ap)


def battery_level(ap: FailsafeHost) -> int:
    """0 ok, 1 low, 2 critical, 3 emergency (BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR)."""
    st = ap.store
    frac = ap.battery.remaining_pct / 100.0
    return (3 if frac <= st.get("BAT_EMERGEN_THR") else 2 if frac <= st.get("BAT_CRIT_THR")
            else 1 if frac <= st.get("BAT_LOW_THR") else 0)


def _battery(ap: FailsafeHost) -> None:
    level = battery_level(ap)
    if level <= ap.battery_level:
        return
    ap.battery_level = level
    act = ap.store.get_int("COM_LOW_BAT_ACT")
    if level == 1:
        ap.say(px4.SEVERITY_WARNING, "Low battery level")
    elif level == 2:
        ap.say(px4.SEVERITY_CRITICAL, "Critical battery level")
        if ap.in_air and act in (1, 2, 3):
            ap.trigger("low battery", Px4Mode.LAND if act == 2 else Px4Mode.RTL, False)
    elif ap.in_air and act in (1, 2, 3):
        ap.say(px4.SEVERITY_CRITICAL, "Emergency battery level")
        ap.trigger("low battery", Px4Mode.LAND, clears=False)
