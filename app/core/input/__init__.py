"""Input layer: evdev devices (discovery, classification), the source protocol and its backends
(evdev, evemu recordings, the demo pilot, session-log replay), the select loop and hotplug.

Owns every read of `/dev/input`, recordings and stdin; stamps each event with
`time.monotonic_ns()`. May import `app.core.types`, `app.core.xdg`, `app.core.processing` (the
profile format's code names, profile matching for `devices`) and `app.core.logs` (the session-log
reader the replay source uses). Never imports the link, control, sim, motion or engine layers,
and never Qt.
"""
