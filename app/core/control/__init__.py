"""Control layer: the safety authority that decides whether commands flow and who may engage,
arm, disarm and stop (docs/safety.md).

Pure logic, no I/O: requests and events in, decisions and actions out. May import
`app.core.types` only. Never imports another layer of `app.core`, and never Qt.
"""
