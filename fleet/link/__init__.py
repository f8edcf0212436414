"""One vehicle over MAVSDK: connection, telemetry, commands, PX4's rules.

Modules: protocol (``VehicleLink``, ``CameraLink``: what a mission needs from one vehicle),
vehicle (the MAVSDK implementation; ``mavsdk_link`` its factory), camera (its camera and
gimbal), telemetry (the ground side's telemetry store, shared with the in-process link of
fleet.sim.inprocess), config, mavsdk_runtime, px4_rules.
"""
