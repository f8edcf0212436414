"""FleetMission: flying a plan on the fleet, its phases, captures, records, recovery.

Modules: captures, connect, core, dropout, fleet_mission, handle, phases, records, recovery,
rejoin, report, sequence, sorties, state, types, vehicle_run, watch.
"""
