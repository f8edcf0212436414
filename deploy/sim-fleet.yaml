# reconfleet config: three simulated vehicles (`reconfleet sim -c deploy/sim-fleet.yaml`)
# flown with `reconfleet fly PLAN.json -c deploy/sim-fleet.yaml` (daemon.config format).
fleet_id: sim
scene:
  source: demo
fleet:
  vehicles:
    - {id: uav1, url: "udpin://127.0.0.1:14540", system_id: 1}
    - {id: uav2, url: "udpin://127.0.0.1:14541", system_id: 2}
    - {id: uav3, url: "udpin://127.0.0.1:14542", system_id: 3}
flight:
  setpoint_rate_hz: 20.0
  telemetry_rate_hz: 10.0
  battery_min_pct: 30.0
  home_tolerance_m: 3.0
  hover_tolerance_m: 1.0
  datalink_loss_action: 1   # NAV_DLL_ACT: Hold
missions_dir: missions
