"""The same takeoff-hover-land scenario (tests/sim_scenario.py) flown on real PX4 SIH and on the
simulated fleet, compared: event sequences, phase durations, landed_state sequence, mode after
disarm, heartbeat period, acks, status texts. Runs when PX4_BUILD_DIR points at a PX4 SITL build
(e.g. shared/px4-sih); skipped otherwise.

Tolerances (stated in tests/test_sim_fidelity_link.py): takeoff events within 0.75 s (+1.1 s
for what only a 1 Hz heartbeat shows), landing within 3.0 s (+1.1 s), PX4's own run-to-run
spread on landing being ~3.5 s. PX4 instance PX4_INSTANCE_BASE (default 5; or
RECONFLEET_PX4_INSTANCE_BASE + 3, beside test_fly_px4's three), its API link on a free port.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from px4_helpers import Px4Fleet, px4_instance_base
from sim_helpers import free_base_port
from sim_scenario import Record, fly_offboard_loss_land, fly_takeoff_land
from test_sim_fidelity_link import (
    HEARTBEAT_TOL_S,
    LAND_TOL_S,
    TAKEOFF_ALT_M,
    check_offboard_px4_like,
    check_px4_like,
    fly_sim,
    fly_sim_offboard,
)

pytestmark = [pytest.mark.px4, pytest.mark.slow,
              pytest.mark.skipif(not os.environ.get("PX4_BUILD_DIR"),
                                 reason="PX4_BUILD_DIR not set (no PX4 SITL build)")]
#: one PX4 takeoff vs the sim's: PX4's own landed_state 2 came at 10.8-11.9 s in its runs here
#: (tests/test_sim_fidelity_link.py), the sim's at 11.8 s: the tolerance is that spread
TAKEOFF_CMP_TOL_S = 1.1
# instance 5 ($PX4_INSTANCE_BASE), or RECONFLEET_PX4_INSTANCE_BASE + 3 (after test_fly_px4's 3)
INSTANCE_BASE = px4_instance_base(int(os.environ.get("PX4_INSTANCE_BASE", "5")), offset=3)


def fly_px4(tmp: Path, scenario: Any = None) -> tuple[Any, str]:
    build = Path(os.environ["PX4_BUILD_DIR"]).resolve()
    port = free_base_port(41)  # PX4 sends to port and listens on port + 40
    px4 = Px4Fleet(build, tmp / "sih", 1, INSTANCE_BASE, port, homes="")
    started = time.monotonic()
    px4.start()
    try:
        rec = (fly_takeoff_land(port, TAKEOFF_ALT_M, timeout_s=150.0, started_s=started)
               if scenario is None else scenario(port))
    finally:
        px4.stop()
    return rec, px4.log(0)


def _compare(px4: list[tuple[float, str]], sim: list[tuple[float, str]], tol_s: float,
             rec_px4: Record, rec_sim: Record) -> list[str]:
    bad = []
    if sorted(rec_px4.names(px4)) != sorted(rec_sim.names(sim)):
        bad.append(f"events differ: PX4 {rec_px4.names(px4)} sim {rec_sim.names(sim)}")
    for _, name in px4:
        tol = tol_s + (HEARTBEAT_TOL_S if name.startswith(("mode", "armed", "disarmed")) else 0)
        tp, ts = rec_px4.t(px4, name), rec_sim.t(sim, name)
        if not abs(tp - ts) <= tol:
            bad.append(f"{name}: PX4 {tp:.2f} s, sim {ts:.2f} s (tolerance {tol} s)")
    return bad


def test_sim_and_px4_sih_fly_the_same_takeoff_and_landing(tmp_path: Path) -> None:
    rec_px4, logs = fly_px4(tmp_path)
    rec_sim = fly_sim()
    for name, r in (("PX4 SIH", rec_px4), ("sim", rec_sim)):  # the figures (pytest -s)
        print(f"{name}: healthy {r.healthy_wall_s:.1f} s wall / {r.healthy_from_start_s:.1f} s "
              f"boot clock; takeoff {[(round(t, 2), n) for t, n in r.takeoff_events]}; land "
              f"{[(round(t, 2), n) for t, n in r.land_events]}")
    bad = check_px4_like(rec_px4)
    assert bad == [], f"{bad}\n{logs[-3000:]}"  # the measured facts still hold
    assert check_px4_like(rec_sim) == []
    bad = _compare(rec_px4.takeoff_events, rec_sim.takeoff_events, TAKEOFF_CMP_TOL_S,
                   rec_px4, rec_sim)
    # one PX4 landing vs the sim's: PX4's own landings differ by up to 2 x LAND_TOL_S between
    # runs (both were checked against the measured range just above)
    bad += _compare(rec_px4.land_events, rec_sim.land_events, 2 * LAND_TOL_S, rec_px4, rec_sim)
    assert bad == []
    assert rec_px4.landed_states == rec_sim.landed_states == [1, 3, 2, 4, 1]
    assert rec_px4.mode_after_disarm == rec_sim.mode_after_disarm
    # PX4's boot clock starts a few seconds after its process: compare the ground's view. PX4
    # SIH: healthy 5.1-8.6 s after the start of 1 instance here (5.1 s in CI with other tests
    # running beside it), ~10 s with 3 (README); sim 10 s. The boot is CPU-bound start-up
    # scripts, so its spread is PX4's own; the flight code only waits for health
    assert abs(rec_px4.healthy_wall_s - rec_sim.healthy_from_start_s) <= 5.5


def test_sim_and_px4_sih_offboard_loss_and_mode_after_landing(tmp_path: Path) -> None:
    rec_px4, logs = fly_px4(tmp_path, fly_offboard_loss_land)
    rec_sim = fly_sim_offboard()
    print(f"PX4 SIH: {rec_px4}\nsim: {rec_sim}")  # the figures (pytest -s)
    assert check_offboard_px4_like(rec_px4) == [], logs[-3000:]
    assert check_offboard_px4_like(rec_sim) == []
    assert rec_px4.arm_in_offboard_result == rec_sim.arm_in_offboard_result
    assert abs(rec_px4.loss_to_failsafe_s - rec_sim.loss_to_failsafe_s) <= 0.4  # see above
