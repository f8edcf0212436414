"""Trajectories: the piecewise quintic type and its interface, builders, refit and one re-timing
rule.

Modules: build, polynomials, quintic, refit, retime, trajectory.
"""
