"""Simulation layer: the built-in vehicle, a MAVLink endpoint with multicopter dynamics, so the
whole app runs with no SITL installed.

May import `app.core.types` and `app.core.link` (the MAVLink connection helpers it shares with
the ground-station side). Never imports input, processing, control, logs, motion or engine,
and never Qt.
"""
