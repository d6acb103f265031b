"""The log tells the story: what happened to the vehicle, as event rows in the session log.

`SessionEvents` is a CockpitCore listener (`core.add_listener`): every core event of a kind in
`EVENT_KINDS` becomes one event row (`SessionLog.note_event(kind, detail)`), the detail in words
and through `app.core.text.printable` (a vehicle's words never carry a control character into
the file). Vehicle texts (STATUSTEXT) are kept to 20 rows a second like everywhere else, the
rest counted in a row "N more messages". Safety transitions are written by the engine itself
(kind `transition`). docs/log-format.md lists every kind; `analysis` counts them.

Runs on whichever thread emits (input, link): it only formats a short text and queues a row, it
never waits (note_event drops and counts when the log's queue is full).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from app.core.text import LineBudget, more_messages, printable
from app.core.types import VehicleState

# Kind -> what it means (docs/log-format.md has the same table).
EVENT_KINDS: dict[str, str] = {
    "link_lost": "no message from the vehicle for the link's timeout",
    "link_up": "the vehicle is heard (first time, or regained after a loss)",
    "vehicle_changed": "another vehicle, the same id from a new address, or a reboot",
    "arm_requested": "an arm request was made (operator, --arm, mapped button)",
    "arm_refused": "the arm was refused, with the vehicle's words",
    "armed": "the vehicle's heartbeat shows it armed",
    "vehicle_disarmed": "the heartbeat shows it disarmed, not at our request",
    "failsafe": "a failsafe started",
    "failsafe_end": "the failsafe is over",
    "estop": "e-stop (its source)",
    "estop_confirmed": "the heartbeat shows the vehicle disarmed after the e-stop",
    "command_result": "the vehicle's answer to a command (arm, disarm, mode)",
    "notice": "a refusal or note of the safety authority (said when it changes)",
    "statustext": "the vehicle's own text (at most 20 rows a second)",
}
DETAIL_CHARS = 500


class EventLog(Protocol):
    def note_event(self, kind: str, detail: str) -> None: ...


def describe(kind: str, payload: Any) -> str:
    """A core event's payload in words, for one event row."""
    if isinstance(payload, VehicleState):
        words = f"vehicle system {payload.system_id} ({payload.autopilot})"
        words += f", mode {payload.mode or '?'}, {'armed' if payload.armed else 'disarmed'}"
        return words
    if kind == "link_lost" and isinstance(payload, int | float):
        return f"no message from the vehicle for {float(payload):.1f} s"
    if isinstance(payload, tuple) and len(payload) == 2 and isinstance(payload[0], str):
        name, result = payload  # command_result: (command name, CommandResult)
        return f"{name}: {getattr(result, 'text', result)}"
    text = getattr(payload, "text", None)
    return str(text if text is not None else payload)


class SessionEvents:
    """Core listener writing the vehicle's story into the current session log (if any).

    `current_log()` returns the log to write to, or None (no log running): the listener stays
    registered for the core's life while logs start and stop."""

    def __init__(
        self,
        current_log: Callable[[], EventLog | None],
        text_budget: LineBudget | None = None,
    ) -> None:
        self._current_log = current_log
        self._texts = text_budget or LineBudget()

    def __call__(self, kind: str, payload: Any) -> None:
        if kind not in EVENT_KINDS:
            return
        log = self._current_log()
        if log is None:
            return
        if kind == "statustext":
            held = self._texts.held_back()
            if held:
                log.note_event("statustext", more_messages(held))
            if not self._texts.admit():
                return
        log.note_event(kind, printable(describe(kind, payload), DETAIL_CHARS))
