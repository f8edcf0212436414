"""The planner's outer loop: preparation, tracks and legs, separation, the flyable check and the
completion record.

Modules: balance, completion, flyable, legs, outer_loop, prep, replan, separation, sorties,
track.
"""
