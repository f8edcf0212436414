"""Physical energy of a multirotor flight: electrical power as a function of velocity, climb and
acceleration, integrated along a trajectory in Wh (issue 13; shared with the sortie / battery
planning of later issues). J (eq. 13, planner.traj.trajectory) stays the paper's measure; this is
the
battery's.

Model (momentum theory for the induced power, blade-element theory for the profile power, a flat
plate for the body; e.g. Leishman, *Principles of Helicopter Aerodynamics*, 2nd ed. 2006, ch. 2
and 5; Zeng, Xu, Zhang, "Energy minimization for wireless communication with rotary-wing UAV",
IEEE Trans. Wireless Commun. 18(4), 2019, eq. 12; Liu, Sengupta, Kurzhanskiy, "A power
consumption model for multi-rotor small unmanned aircraft systems", ICUAS 2017). No wind:
airspeed = ground velocity v (3,) ENU. For a state (v, a):

- thrust vector ``T_vec = m (a + g e_z) + D``, ``D = 1/2 rho CdA |v| v`` (the rotors supply the
  acceleration, the weight and the body drag); total thrust ``T = |T_vec|``, per rotor ``T/n``;
- the air through the discs: ``V_perp = v . T_vec / T`` (along the thrust axis, + = climb) and
  ``V_par = |v - V_perp T_vec / T|`` (in the disc plane);
- induced velocity by Glauert's relation ``v_i = v_h^2 / sqrt(V_par^2 + (V_perp + v_i)^2)``,
  ``v_h = sqrt(T / (2 rho A))`` (A = total disc area), solved by Newton's method;
- **induced** power ``kappa T v_i`` (kappa: induced-power factor, non-uniform inflow and tip
  losses); **profile** power ``P0 (T / T_hover)^(3/2) (1 + 3 V_par^2 / U_tip^2)`` with ``P0 =
  delta / 8 rho s A U_tip^3`` at hover (blade-element theory; rotor speed ~ sqrt(thrust), so the
  profile power scales with thrust^(3/2)); **parasitic** power ``1/2 rho CdA |v|^3``; **work**
  ``m (a + g e_z) . v`` (climb and acceleration; negative when descending or braking);
- mechanical power = induced + profile + parasitic + work, clipped at 0 (no regeneration), and
  the electrical power ``P = P_mech / eta + P_avionics``. At rest (v = 0, a = 0) this is the hover
  power ``(kappa m g v_h + P0) / eta + P_avionics``, v_h = sqrt(m g / (2 rho A)).

Phantom 4 RTK class parameters (``EnergyParams`` defaults), sources:

- take-off mass 1.391 kg, battery PH4-5870mAh-15.2V LiPo 4S 89.2 Wh, max flight time about
  30 min, max speed 50 km/h (P mode), max ascent 6 m/s, descent 3 m/s: DJI, *Phantom 4 RTK
  Specs* (dji.com/phantom-4-rtk/info) and *Phantom 4 RTK User Manual* v2.4 (2021);
- 4 rotors, 9450S propellers (9.4 in = 0.239 m diameter, 2 blades): DJI Phantom 4 series
  propeller specification; blade chord about 2 cm -> solidity s = 2 c / (pi R) ~ 0.1;
- profile drag coefficient delta = 0.02 (small rotors at low Reynolds numbers, where the
  figure of merit is 0.5-0.7; Leishman ch. 2), tip speed 79 m/s from a thrust coefficient C_T
  of 0.01 at hover (about 6300 rpm), induced factor kappa = 1.15 (Leishman ch. 2), drag area
  CdA = 0.02 m^2 (body 0.29 x 0.29 x 0.20 m, our estimate), motor+ESC+propeller electrical
  efficiency eta = 0.8 and avionics, gimbal, camera and RTK 12 W (our estimates);
- with these, hover takes about 155 W, i.e. 34 min on the full 89.2 Wh, consistent with DJI's
  "about 30 min" flight time; ``usable_fraction`` 0.8 keeps a 20 % landing reserve (DJI Pilot's
  default low-battery warning is at 20-30 %), usable capacity 71.4 Wh.

Arrays: velocities and accelerations (n, 3) m/s, m/s^2 ENU; powers (n,) W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from pydantic import BaseModel, ConfigDict, Field

from planner.arrays import FloatArray

G_MPS2 = 9.80665
_NEWTON_ITERS = 30


class EnergyParams(BaseModel):
    """A multirotor's power model parameters (defaults: Phantom 4 RTK class; sources in the
    planner.energy module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mass_kg: float = Field(1.391, gt=0, description="take-off mass (DJI P4 RTK spec)")
    n_rotors: int = Field(4, ge=1)
    rotor_radius_m: float = Field(0.1194, gt=0, description="9450S propeller, 9.4 in diameter")
    air_density_kgpm3: float = Field(1.225, gt=0, description="ISA sea level")
    induced_factor: float = Field(1.15, ge=1.0, description="kappa (Leishman ch. 2)")
    solidity: float = Field(0.1, gt=0, lt=1, description="blade area / disc area")
    profile_drag_coeff: float = Field(0.02, gt=0, description="delta, mean blade drag coeff.")
    tip_speed_mps: float = Field(79.0, gt=0, description="at hover (C_T = 0.01)")
    drag_area_m2: float = Field(0.02, ge=0, description="body drag area C_D * A_f")
    efficiency: float = Field(0.8, gt=0, le=1, description="electrical -> rotor shaft power")
    avionics_w: float = Field(12.0, ge=0, description="flight controller, gimbal, camera, RTK")
    battery_wh: float = Field(89.2, gt=0, description="PH4-5870mAh-15.2V (DJI spec)")
    usable_fraction: float = Field(0.8, gt=0, le=1, description="the rest is landing reserve")

    @property
    def disc_area_m2(self) -> float:
        return self.n_rotors * math.pi * self.rotor_radius_m**2

    @property
    def usable_wh(self) -> float:
        return self.battery_wh * self.usable_fraction

    @property
    def hover_induced_velocity_mps(self) -> float:
        """v_h = sqrt(m g / (2 rho A))."""
        return math.sqrt(self.mass_kg * G_MPS2 / (2 * self.air_density_kgpm3 * self.disc_area_m2))

    @property
    def hover_profile_w(self) -> float:
        """P0 = delta / 8 rho s A U_tip^3 (shaft power, all rotors)."""
        return (self.profile_drag_coeff / 8 * self.air_density_kgpm3 * self.solidity
                * self.disc_area_m2 * self.tip_speed_mps**3)

    def hover_power_w(self) -> float:
        """Closed form of the electrical power at rest (see the module docstring)."""
        w = self.mass_kg * G_MPS2
        return ((self.induced_factor * w * self.hover_induced_velocity_mps
                 + self.hover_profile_w) / self.efficiency + self.avionics_w)


@dataclass(frozen=True)
class PowerTerms:
    """Electrical power (n,) W and its mechanical parts (n,) W (shaft power, before 1/eta)."""

    total_w: FloatArray
    induced_w: FloatArray
    profile_w: FloatArray
    parasitic_w: FloatArray
    work_w: FloatArray


def power_terms(vel_mps: ArrayLike, acc_mps2: ArrayLike, p: EnergyParams | None = None
                ) -> PowerTerms:
    """Power of a multirotor at states (v, a), each (n, 3) ENU (see the module docstring)."""
    p = p or EnergyParams()
    v = np.atleast_2d(np.asarray(vel_mps, dtype=np.float64))
    a = np.atleast_2d(np.asarray(acc_mps2, dtype=np.float64))
    rho, m = p.air_density_kgpm3, p.mass_kg
    speed = np.linalg.norm(v, axis=1)
    drag = 0.5 * rho * p.drag_area_m2 * speed[:, None] * v
    inertial = m * (a + np.array([0.0, 0.0, G_MPS2]))
    tvec = inertial + drag
    thrust = np.maximum(np.linalg.norm(tvec, axis=1), 1e-9)
    axis = tvec / thrust[:, None]
    v_perp = np.einsum("ij,ij->i", v, axis)
    v_par = np.linalg.norm(v - v_perp[:, None] * axis, axis=1)
    vh2 = thrust / (2 * rho * p.disc_area_m2)
    vi = np.sqrt(vh2)
    for _ in range(_NEWTON_ITERS):  # f(vi) = vi * sqrt(V_par^2 + (V_perp + vi)^2) - v_h^2
        root = np.sqrt(v_par**2 + (v_perp + vi) ** 2)
        f = vi * root - vh2
        df = root + vi * (v_perp + vi) / np.maximum(root, 1e-9)
        vi = np.maximum(vi - f / np.maximum(df, 1e-9), 1e-6)
    induced = p.induced_factor * thrust * vi
    t_hover = m * G_MPS2
    profile = p.hover_profile_w * (thrust / t_hover) ** 1.5 * (1 + 3 * v_par**2
                                                                / p.tip_speed_mps**2)
    parasitic = 0.5 * rho * p.drag_area_m2 * speed**3
    work = np.einsum("ij,ij->i", inertial, v)
    mech = np.maximum(induced + profile + parasitic + work, 0.0)
    return PowerTerms(mech / p.efficiency + p.avionics_w, induced, profile, parasitic, work)


def power_w(vel_mps: ArrayLike, acc_mps2: ArrayLike, p: EnergyParams | None = None) -> FloatArray:
    """Electrical power (n,) W at states (v, a) (n, 3)."""
    return power_terms(vel_mps, acc_mps2, p).total_w


def trajectory_energy_wh(traj: Any, p: EnergyParams | None = None, dt_s: float = 0.1) -> float:
    """Electrical energy (Wh) of flying ``traj`` (a planner.traj.trajectory.PiecewiseQuintic) from
    its
    start to its end: the power sampled every <= dt_s and integrated by the trapezoidal rule
    (take-off to the start point and landing are not part of a plan's trajectory)."""
    t0, t1 = float(traj.start_s), float(traj.duration_s)
    if t1 <= t0:
        return 0.0
    n = max(2, math.ceil((t1 - t0) / dt_s) + 1)
    t = np.linspace(t0, t1, n)
    pw = power_w(traj.derivative(t, 1), traj.derivative(t, 2), p)
    return float(np.trapezoid(pw, t)) / 3600.0


def plan_energy(plan: Any, p: EnergyParams | None = None) -> dict[str, Any]:
    """Per-vehicle energy (Wh) and battery fraction (of the usable capacity) of a plan, plus the
    total and the largest fraction."""
    p = p or EnergyParams()
    wh = [trajectory_energy_wh(v.trajectory, p) for v in plan.vehicles]
    frac = [e / p.usable_wh for e in wh]
    return {"energy_wh": float(sum(wh)), "energy_wh_per_vehicle": wh,
            "battery_fraction_per_vehicle": frac, "max_battery_fraction": max(frac, default=0.0)}
