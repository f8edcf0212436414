"""The plan file (the contract with the fleet, the daemon and outside tools), its scene reference
and exports.

Modules: export, planfile, scene_ref, sortie_file.
"""
