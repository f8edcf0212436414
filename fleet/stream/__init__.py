"""Plan -> timed setpoints: the mission clock, setpoint generation, feed-forward.

Modules: clock, feedforward, setpoints.
"""
