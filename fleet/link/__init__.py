"""One vehicle over MAVSDK: connection, telemetry, commands, PX4's rules.

Modules: config, mavsdk_runtime, px4_rules, telemetry, vehicle.
"""
