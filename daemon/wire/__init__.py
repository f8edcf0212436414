"""The wire contract shared by the daemon and every ground-station client: the typed payload
models, the payload builders and the commands.

Modules: commands, models, payloads.
"""
