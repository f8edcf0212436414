"""What every simulated vehicle is, whatever carries its MAVLink: ``SimVehicleSpec`` (its
identity and home), ``TrueState`` (the simulator's ground truth) and ``VehicleCore``, the
autopilot, parameters, status-text queue, fault injection and ground truth that
``fleet.sim.vehicle.SimVehicle`` (over UDP) and ``fleet.sim.inprocess_vehicle.InProcessVehicle``
(in the ground process) share.

The fault methods are the ones ``fleet.sim.faults.FaultSpec.apply`` calls; they and
``true_state`` are thread-safe (they take the vehicle's lock). Times are seconds of simulated
time since boot.
"""

from __future__ import annotations

import logging
import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from fleet.params import SimParams
from fleet.sim import px4
from fleet.sim.autopilot import Autopilot
from fleet.sim.params import ParamStore
from fleet.sim.px4 import Px4Mode
from fleet.sim.telemetry import Geo
from planner.params import GeoOrigin

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimVehicleSpec:
    """One simulated vehicle. ``home`` is its geodetic home and local NED origin (EKF origin)."""

    system_id: int
    home: GeoOrigin
    vehicle_id: str | None = None  # e.g. "uav1"; default f"uav{system_id}"
    yaw_rad: float = 0.0
    has_camera: bool = True
    battery_pct: float = 100.0
    params: dict[str, float] = field(default_factory=dict)  # PX4 parameter overrides
    target_port: int | None = None  # where it sends; default SimFleet base_port + instance

    @property
    def id(self) -> str:
        return self.vehicle_id or f"uav{self.system_id}"


@dataclass(frozen=True)
class TrueState:
    """The simulator's ground truth (not what the vehicle reports: no GPS error)."""

    t_s: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    lla: np.ndarray  # lat_deg, lon_deg, alt_m
    yaw_rad: float
    mode: Px4Mode
    armed: bool
    in_air: bool
    battery_pct: float
    link_up: bool
    gps_ok: bool
    failsafe: str | None
    gimbal_pitch_rad: float
    images_captured: int


class VehicleCore(ABC):
    """One simulated vehicle's autopilot and faults (see the module docstring).

    A subclass carries the link: it says whether the link is up (``link_is_up``), takes it down
    and up (``set_link_up``) and reports its camera (``camera_state``) and what follows each
    physics step (``on_stepped``, under the lock).
    """

    def __init__(self, spec: SimVehicleSpec, seed: int, params: SimParams) -> None:
        self.spec = spec
        self.id = spec.id
        self.system_id = spec.system_id
        self.lock = threading.RLock()  # the dead-man and fault injection call from threads
        self.store = ParamStore({"MAV_SYS_ID": spec.system_id, **spec.params})
        self.texts: list[tuple[int, str]] = []  # (MAV_SEVERITY, text) not yet sent
        self.ap = Autopilot(params, self.store, seed, self._queue_text)
        self.ap.body.state.yaw_rad = spec.yaw_rad
        self.ap.battery.set_pct(spec.battery_pct)
        self.geo = Geo(spec.home)
        self._link_restore_t: float | None = None
        self._gps_restore_t: float | None = None

    # ------------------------------------------------------------------ the link's part
    @abstractmethod
    def link_is_up(self) -> bool:
        """True unless the link is dropped (``link_drop``)."""

    @abstractmethod
    def set_link_up(self, up: bool) -> None:
        """Take the link down (False) or up again (True)."""

    @abstractmethod
    def camera_state(self) -> tuple[float, int]:
        """(gimbal pitch in radians, images captured so far)."""

    @abstractmethod
    def on_stepped(self) -> None:
        """After every physics step, under the lock."""

    # ------------------------------------------------------------------ stepping
    @property
    def t(self) -> float:
        """Simulated seconds since boot."""
        return self.ap.t

    def step(self, dt: float) -> None:
        """One physics step; faults with durations end here."""
        with self.lock:
            self.ap.step(dt)
            self.on_stepped()
            if self._link_restore_t is not None and self.ap.t >= self._link_restore_t:
                self._link_restore_t = None
                self.set_link_up(True)
                log.info("%s: link restored", self.id)
            if self._gps_restore_t is not None and self.ap.t >= self._gps_restore_t:
                self._gps_restore_t = None
                self.ap.set_gps(True)

    def _queue_text(self, severity: int, text: str) -> None:
        lvl = logging.WARNING if severity <= px4.SEVERITY_CRITICAL else logging.INFO
        log.log(lvl, "%s: %s", self.id, text)
        self.texts.append((severity, text))

    # ------------------------------------------------------------------ faults (thread-safe)
    def link_drop(self, duration_s: float) -> None:
        """No MAVLink in either direction for ``duration_s`` seconds of simulated time."""
        with self.lock:
            self.set_link_up(False)
            self._link_restore_t = self.ap.t + duration_s
            log.warning("%s: link dropped for %.1f s", self.id, duration_s)

    def gps_loss(self, on: bool = True, duration_s: float | None = None) -> None:
        """Lose (on=True) or regain GPS; with ``duration_s`` it comes back by itself."""
        with self.lock:
            self.ap.set_gps(not on)
            self._gps_restore_t = self.ap.t + duration_s if on and duration_s else None

    def low_battery(self, pct: float) -> None:
        """Set the remaining charge; COM_LOW_BAT_ACT applies at the thresholds."""
        with self.lock:
            self.ap.battery.set_pct(pct)
            log.warning("%s: battery set to %.0f %%", self.id, pct)

    def drift(self, vel_ned: tuple[float, float, float] | np.ndarray) -> None:
        """A velocity the vehicle moves with that its estimator does not see (NED, m/s)."""
        with self.lock:
            self.ap.drift_vel_ned = np.asarray(vel_ned, dtype=float).reshape(3)
            log.warning("%s: drifting at %s m/s NED", self.id, self.ap.drift_vel_ned.tolist())

    def slow(self, factor: float) -> None:
        """Cap the velocity limits at ``factor`` (0 < factor <= 1) of PX4's."""
        if not 0.0 < factor <= 1.0:
            raise ValueError(f"slow factor must be in (0, 1], got {factor}")
        with self.lock:
            self.ap.speed_factor = factor

    def operator_mode(self, mode: Px4Mode | str) -> None:
        """Switch mode as an RC operator would: the user intent changes, offboard is left."""
        m = Px4Mode.parse(mode) if isinstance(mode, str) else mode
        with self.lock:
            self.ap.set_mode(m, by_operator=True)
            self._queue_text(px4.SEVERITY_WARNING, f"Mode switched by RC operator: {m.name}")

    def set_param(self, name: str, value: float) -> None:
        with self.lock:
            self.store.set(name, value)

    def true_state(self) -> TrueState:
        with self.lock:
            st = self.ap.body.state
            pitch_rad, images = self.camera_state()
            return TrueState(
                t_s=self.ap.t, pos_ned=st.pos_ned.copy(), vel_ned=st.vel_ned.copy(),
                lla=self.geo.lla_uncached(st.pos_ned), yaw_rad=st.yaw_rad, mode=self.ap.mode,
                armed=self.ap.armed, in_air=self.ap.in_air,
                battery_pct=self.ap.battery.remaining_pct, link_up=self.link_is_up(),
                gps_ok=self.ap.gps_ok, failsafe=self.ap.failsafe,
                gimbal_pitch_rad=pitch_rad, images_captured=images)
