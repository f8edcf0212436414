"""Measuring any plan from its file alone: metrics, held-out coverage, the figures every method is
compared on.

Modules: evaluate, figures, holdout.
"""
