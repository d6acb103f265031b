"""Logs layer: the CSV session log writer and its sidecar, and the reading and analysis of logs
(what `analyze` and the log-replay source use).

Owns the session-log files. May import `app.core.types` and `app.core.xdg` only. Never imports
another layer of `app.core`, and never Qt. (The PNG report needs QtGui, so it lives in
`app/report.py`, outside the core.)
"""
