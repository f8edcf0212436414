"""The comparison plans: the paper's baselines and oblique photography as users fly it.

Modules: oblique, paper.
"""
