"""The long-running mission service: mission operations, planning worker, state machine,
persistence, zenoh side, security.

Modules: command_gate, flight_gate, fly_runner, mission_context, mission_ops, persistence,
planning, planning_ops, publishing, recovery, replan_ops, security, service, state, zenoh_iface.
"""
