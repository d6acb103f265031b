"""Processing layer: shaping maths, filters, calibration, the mixer, the per-axis pipeline and
device profiles (format, validation, store).

Pure functions and small stateful filters; the only I/O is the profile store's reading and
atomic writing of profile files. May import `app.core.types` and `app.core.xdg` only. Never
imports another layer of `app.core`, and never Qt.
"""
