"""The cockpit's alarm: E-STOP, FAILSAFE and LINK LOST flash the banner and sound a tone that
repeats until the operator acknowledges it (a click on the banner or the acknowledge key).

What raises it is read from the core's snapshot (`alarm_for`, a pure function), so the GUI never
decides safety. The sound: PySide6-Essentials has no QtMultimedia, so a short two-tone WAV is
generated with numpy + `wave` once into the cache dir and played by the system's sound server
client (`pw-play` for PipeWire, `paplay` for PulseAudio, `aplay` for bare ALSA), the first one on
PATH, in a subprocess that is never waited for: a missing or stuck player cannot block the GUI
thread, and one still playing is not started twice. With no player the banner still flashes and
the window says so once. This module runs on the GUI thread only; never on the control path.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import wave
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal

ALARMS = ("ESTOP", "FAILSAFE", "LINK LOST")
REPEAT_MS = 2000  # the tone again every 2 s until acknowledged
PLAYERS = ("pw-play", "paplay", "aplay")
TONE_FILE = "alarm.wav"
SAMPLE_RATE = 22050


def alarm_for(snapshot: Any) -> str:
    """ "" | "ESTOP" | "FAILSAFE" | "LINK LOST" for a core snapshot.

    The core's own verdict (`snapshot.control.alarm`) wins when the snapshot carries one;
    otherwise it is derived: the safety state ESTOP / FAILSAFE, or the vehicle link down while
    engaged or armed after it had been up (a heartbeat was seen), so a cold start is no alarm."""
    control = getattr(snapshot, "control", None)
    if control is not None and hasattr(control, "alarm"):
        return str(control.alarm or "")
    state = getattr(snapshot.safety_state, "value", snapshot.safety_state)
    if state in ("ESTOP", "FAILSAFE"):
        return str(state)
    vehicle = snapshot.vehicle
    if not vehicle.link_up and vehicle.t_heartbeat_ns > 0 and (state == "ENGAGED" or vehicle.armed):
        return "LINK LOST"
    return ""


def write_tone(path: Path) -> Path:
    """A 0.9 s two-tone alarm (880 / 660 Hz, three beeps), 16-bit mono WAV, soft edges so it
    does not click."""
    beep = int(0.22 * SAMPLE_RATE)
    gap = np.zeros(int(0.08 * SAMPLE_RATE))
    t = np.arange(beep) / SAMPLE_RATE
    edge = np.minimum(1.0, np.minimum(t, t[::-1]) / 0.01)
    parts = []
    for freq in (880.0, 660.0, 880.0):
        parts.extend([np.sin(2 * np.pi * freq * t) * edge * 0.6, gap])
    samples = (np.concatenate(parts) * 32767).astype("<i2")
    path.parent.mkdir(parents=True, exist_ok=True)
    with wave.open(str(path), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(SAMPLE_RATE)
        out.writeframes(samples.tobytes())
    return path


def tone_path() -> Path:
    """$XDG_CACHE_HOME/motion-cockpit/alarm.wav: generated, safe to delete."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "motion-cockpit" / TONE_FILE


class Player(Protocol):
    def available(self) -> bool: ...

    def play(self) -> None: ...

    def stop(self) -> None: ...


class SystemPlayer:
    """Plays the tone file with the first sound-server client found on PATH, fire and forget."""

    def __init__(self, players: tuple[str, ...] = PLAYERS, tone: Path | None = None) -> None:
        self._command: list[str] | None = None
        for name in players:
            found = shutil.which(name)
            if found:
                self._command = [found]
                break
        self._tone = tone
        self._process: subprocess.Popen | None = None
        self.error = ""

    def available(self) -> bool:
        return self._command is not None and not self.error

    def description(self) -> str:
        return Path(self._command[0]).name if self._command else "no sound player"

    def play(self) -> None:
        if not self.available():
            return
        if self._process is not None and self._process.poll() is None:
            return  # the last tone is still playing
        try:
            if self._tone is None or not self._tone.is_file():
                self._tone = write_tone(tone_path())
            assert self._command is not None
            self._process = subprocess.Popen(
                [*self._command, str(self._tone)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        except OSError as exc:
            self.error = f"alarm sound: {exc}"

    def stop(self) -> None:
        if self._process is not None and self._process.poll() is None:
            self._process.terminate()
        self._process = None


class AlarmController(QObject):
    """Raises, repeats and clears the alarm from each snapshot's `alarm_for`.

    `changed(alarm, acknowledged)` tells the banner what to show; `notice(text)` is said once
    (no sound player, or a player error) for the status bar."""

    changed = Signal(str, bool)
    notice = Signal(str)

    def __init__(
        self,
        player: Player,
        *,
        muted: bool = False,
        repeat_ms: int = REPEAT_MS,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self._player = player
        self.muted = muted
        self.alarm = ""
        self.acknowledged = False
        self.sounds = 0  # tones started (tests and the status line read it)
        self._told_no_player = False
        self._timer = QTimer(self)
        self._timer.setInterval(repeat_ms)
        self._timer.timeout.connect(self._sound)

    def update(self, alarm: str) -> None:
        """Feed `alarm_for(snapshot)` each tick; acts only when it changes."""
        if alarm == self.alarm:
            return
        self.alarm = alarm
        self.acknowledged = False
        if alarm:
            self._sound()
            self._timer.start()
        else:
            self._silence()
        self.changed.emit(self.alarm, self.acknowledged)

    def acknowledge(self) -> None:
        """The operator saw it: stop the tone and the flashing; the banner keeps the state."""
        if not self.alarm or self.acknowledged:
            return
        self.acknowledged = True
        self._silence()
        self.changed.emit(self.alarm, True)

    def set_muted(self, muted: bool) -> None:
        self.muted = muted
        if muted:
            self._player.stop()

    def repeating(self) -> bool:
        return self._timer.isActive()

    def _silence(self) -> None:
        self._timer.stop()
        self._player.stop()

    def _sound(self) -> None:
        if self.muted:
            return
        if not self._player.available():
            if not self._told_no_player:
                self._told_no_player = True
                error = getattr(self._player, "error", "")
                self.notice.emit(
                    error
                    or "alarm: no sound player found (pw-play, paplay or aplay); the banner "
                    "flashes only"
                )
            return
        self._player.play()
        self.sounds += 1
        error = getattr(self._player, "error", "")
        if error and not self._told_no_player:
            self._told_no_player = True
            self.notice.emit(f"{error}; the banner flashes only")
