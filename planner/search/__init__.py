"""The hybrid-A* search that grows each vehicle's quintic trajectory.

Modules: hybrid_astar, kernels.
"""
