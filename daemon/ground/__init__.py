"""Ground-station tools: the client, the live watch view, which session speaks for the fleet.

Modules: client, daemon_source, status_tracker, watch, watch_model.
"""
