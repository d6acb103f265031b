"""Vehicle commands (COMMAND_LONG): handles the caller can wait on, retries until the vehicle
answers, ack matching, and the result in words ("arming denied: throttle not at zero").

The CommandQueue knows nothing of sockets: the link gives it a `send` callable and the vehicle's
recent STATUSTEXTs; it runs on the link's threads (acks on receive, retries on the timer)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.link.telemetry import statustext_detail
from app.core.types import StatusText

log = logging.getLogger(__name__)

FORCE_DISARM_MAGIC = 21196  # param2 of MAV_CMD_COMPONENT_ARM_DISARM: disarm even in the air
ACK_TEXT_GRACE_NS = 200_000_000  # after an ack, wait this long for the STATUSTEXT explaining it

RESULT_WORDS = {
    mavlink2.MAV_RESULT_ACCEPTED: "accepted",
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
    mavlink2.MAV_RESULT_DENIED: "denied",
    mavlink2.MAV_RESULT_UNSUPPORTED: "not supported",
    mavlink2.MAV_RESULT_FAILED: "failed",
    mavlink2.MAV_RESULT_IN_PROGRESS: "in progress",
    6: "cancelled",  # MAV_RESULT_CANCELLED, newer than this pymavlink
}


@dataclass(frozen=True, slots=True)
class CommandResult:
    """Outcome of a vehicle command, in words ("arming denied: throttle not at zero").

    `result` is the MAV_RESULT of the ack, None when none came (or not yet: `pending`)."""

    ok: bool
    text: str
    result: int | None = None
    pending: bool = False


class CommandHandle:
    """A command in flight; `wait(timeout)` blocks the caller (never the link) for the answer."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._done = threading.Event()
        self._result: CommandResult | None = None

    @property
    def done(self) -> bool:
        return self._done.is_set()

    @property
    def result(self) -> CommandResult | None:
        return self._result

    def wait(self, timeout: float | None = None) -> CommandResult:
        if self._done.wait(timeout):
            assert self._result is not None
            return self._result
        return CommandResult(False, f"{self.name}: still waiting for the vehicle", pending=True)

    def _resolve(self, result: CommandResult) -> bool:
        if self._done.is_set():
            return False
        self._result = result
        self._done.set()
        return True


@dataclass(slots=True)
class PendingCommand:
    name: str  # "arm", "disarm", "force_disarm", "set_mode"
    verb: str  # "arming", "mode LAND", ...
    command: int
    params: tuple[float, ...]
    handle: CommandHandle
    attempts_left: int
    interval_ns: int
    t_first_ns: int
    next_send_ns: int
    attempts: int = 0
    ack_result: int | None = None
    t_ack_ns: int = 0
    until_disarmed: bool = False
    refusal: int | None = None  # until_disarmed: the last non-accepting answer (DENIED...)
    refusals: int = 0


# send(command id, confirmation, 7 params) -> written
Sender = Callable[[int, int, tuple[float, ...]], bool]


class CommandQueue:
    """At most one command in flight per MAV_CMD id; a newer request replaces the older."""

    def __init__(
        self,
        *,
        send: Sender,
        emit: Callable[[str, Any], None],
        statustexts: Callable[[], tuple[StatusText, ...]],
        target_system: Callable[[], int],
        retry_ns: int,
        attempts: int,
    ) -> None:
        self._send = send
        self._emit = emit
        self._statustexts = statustexts
        self._target_system = target_system
        self._retry_ns = retry_ns
        self._attempts = attempts
        self._lock = threading.Lock()
        self._commands: dict[int, PendingCommand] = {}

    def start(
        self,
        name: str,
        verb: str,
        command: int,
        params: tuple[float, ...],
        *,
        connected: bool,
        interval_ns: int | None = None,
        attempts: int | None = None,
        until_disarmed: bool = False,
        reuse: bool = False,
    ) -> CommandHandle:
        """Send a command now and retry it. `reuse`: while the same request is in flight, send
        one more datagram and return its handle instead of replacing it."""
        now = time.monotonic_ns()
        if reuse and connected:
            with self._lock:
                current = self._commands.get(command)
                if current is not None and current.name == name:
                    confirmation = min(current.attempts, 255)
                    current.attempts += 1  # an extra send: the retry schedule stays as it is
                else:
                    current = None
            if current is not None:
                self._send(command, confirmation, current.params)
                return current.handle
        handle = CommandHandle(name)
        cmd = PendingCommand(
            name=name,
            verb=verb,
            command=command,
            params=params + (0.0,) * (7 - len(params)),
            handle=handle,
            attempts_left=attempts or self._attempts,
            interval_ns=interval_ns or self._retry_ns,
            t_first_ns=now,
            next_send_ns=now,
            until_disarmed=until_disarmed,
        )
        with self._lock:
            old = self._commands.get(command)
            self._commands[command] = cmd
        if old is not None:
            self.finish(
                old, CommandResult(False, f"{old.verb}: replaced by a newer {name} request")
            )
        if not connected:
            self.finish(cmd, CommandResult(False, f"{verb}: link not started"))
            return handle
        self._transmit(cmd, now)
        return handle

    def resolved(self, name: str, result: CommandResult) -> CommandHandle:
        """A handle answered at once (the request could not be sent), reported like the rest."""
        handle = CommandHandle(name)
        handle._resolve(result)
        self._emit("command_result", (name, result))
        return handle

    def _transmit(self, cmd: PendingCommand, now: int) -> None:
        confirmation = min(cmd.attempts, 255)
        cmd.attempts += 1
        cmd.attempts_left -= 1
        cmd.next_send_ns = now + cmd.interval_ns
        self._send(cmd.command, confirmation, cmd.params)

    def on_ack(self, command: int, result: int, now: int) -> None:
        with self._lock:
            cmd = self._commands.get(command)
            if cmd is None:
                return
            if result == mavlink2.MAV_RESULT_IN_PROGRESS:
                cmd.next_send_ns = now + 10 * cmd.interval_ns  # it is working on it: stop nagging
                return
            if cmd.until_disarmed and result != mavlink2.MAV_RESULT_ACCEPTED:
                # Force disarm keeps going until accepted or disarmed; the answer is said once
                # per change ("denied by the vehicle: <its words>").
                cmd.refusals += 1
                changed = cmd.refusal != result
                cmd.refusal = result
            else:
                changed = None
                cmd.ack_result = result
                cmd.t_ack_ns = now
        if changed is not None:
            if changed:
                self._emit("command_refused", (cmd.name, self._refusal_result(cmd)))
            return
        if self._statustext_since(cmd.t_first_ns) is not None:
            self._finish_acked(cmd)

    def on_statustext(self) -> None:
        """A STATUSTEXT arrived: acked commands waiting for their explanation finish now."""
        with self._lock:
            waiting = [c for c in self._commands.values() if c.ack_result is not None]
        for cmd in waiting:
            self._finish_acked(cmd)

    def on_disarmed(self, now: int) -> None:
        """The vehicle's heartbeat says disarmed: a force disarm has done its job."""
        with self._lock:
            cmd = self._commands.get(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM)
        if cmd is not None and cmd.until_disarmed and now > cmd.t_first_ns:
            self.finish(
                cmd,
                CommandResult(
                    True, "force disarm: vehicle reports disarmed", mavlink2.MAV_RESULT_ACCEPTED
                ),
            )

    def service(self, now: int) -> None:
        """Timer tick: resend what is due, finish acked ones after the grace, give up on silence."""
        with self._lock:
            commands = list(self._commands.values())
        for cmd in commands:
            if cmd.ack_result is not None:
                if now - cmd.t_ack_ns >= ACK_TEXT_GRACE_NS:
                    self._finish_acked(cmd)
                continue
            if now < cmd.next_send_ns:
                continue
            if cmd.attempts_left > 0:
                self._transmit(cmd, now)
                continue
            if cmd.refusal is not None:  # answered, just not yes: say so, not "no answer"
                self.finish(cmd, self._refusal_result(cmd))
                continue
            last = self._statustext_since(cmd.t_first_ns)
            text = (
                f"{cmd.verb}: no answer from system {self._target_system()} "
                f"after {cmd.attempts} tries"
            )
            if last is not None:
                text += f" (vehicle said: {last.text})"
            self.finish(cmd, CommandResult(False, text))

    def _refusal_result(self, cmd: PendingCommand) -> CommandResult:
        word = RESULT_WORDS.get(cmd.refusal, f"answered {cmd.refusal}")
        if cmd.refusal in (mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_FAILED):
            word = f"{word} by the vehicle"
        text = f"{cmd.verb} {word} ({cmd.refusals} of {cmd.attempts} tries answered so)"
        said = self._statustext_since(cmd.t_first_ns)
        if said is not None:
            text += f": {statustext_detail(said.text)}"
        return CommandResult(False, text, cmd.refusal)

    def cancel(self, name: str, text: str) -> bool:
        """End the command `name` in flight now (no more sends). True if there was one."""
        with self._lock:
            found = [c for c in self._commands.values() if c.name == name]
        for cmd in found:
            self.finish(cmd, CommandResult(False, text))
        return bool(found)

    def fail_all(self, why: str) -> None:
        with self._lock:
            commands = list(self._commands.values())
            self._commands.clear()
        for cmd in commands:
            self.finish(cmd, CommandResult(False, f"{cmd.verb}: {why}"))

    def _statustext_since(self, t_ns: int) -> StatusText | None:
        texts = self._statustexts()
        return texts[-1] if texts and texts[-1].t_ns >= t_ns else None

    def _finish_acked(self, cmd: PendingCommand) -> None:
        result = cmd.ack_result
        assert result is not None
        word = RESULT_WORDS.get(result, f"answered {result}")
        text = f"{cmd.verb} {word}"
        said = self._statustext_since(cmd.t_first_ns)
        if said is not None:
            text += f": {statustext_detail(said.text)}"
        self.finish(cmd, CommandResult(result == mavlink2.MAV_RESULT_ACCEPTED, text, result))

    def finish(self, cmd: PendingCommand, result: CommandResult) -> None:
        with self._lock:
            if self._commands.get(cmd.command) is cmd:
                del self._commands[cmd.command]
        if cmd.handle._resolve(result):
            (log.info if result.ok else log.warning)("%s", result.text)
            self._emit("command_result", (cmd.name, result))
