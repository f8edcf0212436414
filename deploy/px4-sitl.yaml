# reconfleet config: three PX4 SIH instances started by `deploy/px4-sitl-fleet.sh 3`
# (instance i: system id i+1, API link to 127.0.0.1:14540+i). SIH has no camera or gimbal:
# captures are recorded as virtual (one warning per vehicle).
fleet_id: px4-sitl
scene:
  source: demo
fleet:
  vehicles:
    - {id: uav1, url: "udpin://127.0.0.1:14540", system_id: 1, has_camera: false}
    - {id: uav2, url: "udpin://127.0.0.1:14541", system_id: 2, has_camera: false}
    - {id: uav3, url: "udpin://127.0.0.1:14542", system_id: 3, has_camera: false}
flight:
  connect_timeout_s: 30.0
  health_timeout_s: 60.0     # PX4 SIH is healthy ~10 s after boot (measured, v1.16)
  takeoff_timeout_s: 60.0    # SIH: 5 m in 9.8 s, 16 m in 17.2 s after the command
  land_timeout_s: 120.0      # SIH: 22-26 s from 10-16 m to disarmed
  battery_min_pct: 30.0      # SIH drains to 50 % in ~30 s armed, then holds at 50 %
  datalink_loss_action: 1
  setpoint_lead_s: 0.06      # PX4 SIH lag after the drag/D feed-forward: 0.14 s at 2.5 m/s, ~0 at 4 m/s
  # the setpoints' outer loop on PX4's slow tracking wander (docs/benchmarks.md, h-capture5:
  # tracking RMS 0.40 -> 0.24 m, capture p95 at the planned time 0.71-0.79 -> 0.40 m). Virtual
  # captures fire at the planned time: the closest approach within a window
  # (virtual_capture_window_s) is chosen from poses recorded after it, in hindsight, which
  # a real camera cannot do, so it would flatter the capture error; off here.
  tracking_correction: true
  tracking_correction_gain_per_s: 0.6
  tracking_correction_p: 0.4
  tracking_correction_max_m: 0.8
  virtual_capture_window_s: 0.0
missions_dir: missions
