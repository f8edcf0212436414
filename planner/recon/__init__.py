"""Reconstructability: camera model, candidate viewpoints, visibility, the heuristic (paper eq.
1-8) and the loss map with its task locations.

Modules: camera, candidates, capture_gain, heuristic, reconstructability, rlm, tasks3d,
visibility.
"""
