"""What keeps the vehicles safe: the plan gate, preflight, live monitor, dead-man.

Modules: deadman, monitor, plan_gate, preflight.
"""
