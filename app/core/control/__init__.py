"""Control layer: the safety authority that decides whether commands flow and who may engage,
arm, disarm and stop (docs/safety.md).

Pure logic, no I/O: requests and events in, decisions and actions out. May import
`app.core.types` only. Never imports another layer of `app.core`, and never Qt.
"""

from app.core.control.safety import (
    ALARMS,
    FAILSAFE_ACTIONS,
    ControlResult,
    ControlStatus,
    EngageResult,
    SafetyActions,
    SafetyArbiter,
    SafetyConfig,
    Transition,
)

__all__ = [
    "ALARMS",
    "FAILSAFE_ACTIONS",
    "ControlResult",
    "ControlStatus",
    "EngageResult",
    "SafetyActions",
    "SafetyArbiter",
    "SafetyConfig",
    "Transition",
]
