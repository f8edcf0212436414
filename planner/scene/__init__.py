"""The scene: a proxy mesh loaded robustly (or built in), its surface samples and its safe space.

Modules: builtin, builtin_tall, mesh_header, mesh_io, parts, sampling, scene, space.
"""
