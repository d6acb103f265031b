"""Playback of a recorded session log in the cockpit's bars and plots (play / pause / seek).

A plain model over `app.core.logs.analysis.read_log` columns: position in seconds, the control
values at that position and the window of samples before it, all by numpy indexing. The GUI
timer drives it; it never touches the live core and never reads the file after `open`.
No Qt here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.core.logs.analysis import LogData, LogReadError, read_log
from app.core.types import ROLES


class PlaybackError(Exception):
    """The log cannot be played back; the message names the file and why."""


@dataclass
class LogPlayback:
    data: LogData
    position_s: float = 0.0
    playing: bool = False
    _anchor_wall: float = 0.0
    _anchor_pos: float = 0.0

    @classmethod
    def open(cls, path: Path) -> LogPlayback:
        try:
            data = read_log(Path(path))
        except LogReadError as exc:
            raise PlaybackError(f"cannot play back: {exc}") from exc
        if data.frames == 0:
            raise PlaybackError(
                f"cannot play back {path}: it holds no frame rows (nothing was flown while it "
                "was logging)"
            )
        return cls(data)

    @property
    def path(self) -> Path:
        return self.data.path

    @property
    def warnings(self) -> list[str]:
        return self.data.warnings

    @property
    def start_s(self) -> float:
        return float(self.data.t_s[0])

    @property
    def duration_s(self) -> float:
        return float(self.data.t_s[-1] - self.data.t_s[0])

    def set_playing(self, playing: bool, now_s: float) -> None:
        if playing and self.position_s >= self.duration_s:
            self.position_s = 0.0  # play again from the start
        self.playing = playing
        self._anchor_wall, self._anchor_pos = now_s, self.position_s

    def seek(self, position_s: float, now_s: float) -> None:
        self.position_s = min(max(0.0, position_s), self.duration_s)
        self._anchor_wall, self._anchor_pos = now_s, self.position_s

    def advance(self, now_s: float) -> None:
        """Move the position on by wall time while playing; stops at the end."""
        if not self.playing:
            return
        position = self._anchor_pos + (now_s - self._anchor_wall)
        if position >= self.duration_s:
            position = self.duration_s
            self.playing = False
        self.position_s = position

    def _index(self) -> int:
        t = self.start_s + self.position_s
        return max(0, int(np.searchsorted(self.data.t_s, t, side="right")) - 1)

    def values_at_position(self) -> dict[str, float]:
        """Final control values (as sent) per role at the current position; absent roles are 0."""
        i = self._index()
        out: dict[str, float] = {}
        for role in ROLES:
            value = float(self.data.column(f"{role}_final")[i])
            out[role] = 0.0 if np.isnan(value) else value
        return out

    def roles_present(self) -> frozenset[str]:
        return frozenset(
            role for role in ROLES if not np.all(np.isnan(self.data.column(f"{role}_final")))
        )

    def safety_at_position(self) -> str:
        states = self.data.text.get("safety")
        return states[self._index()] if states else ""

    def window(self, role: str, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t relative to the position, normalised input, final output) of the last `seconds`."""
        t = self.data.t_s
        end_t = self.start_s + self.position_s
        lo = int(np.searchsorted(t, end_t - seconds, side="left"))
        hi = int(np.searchsorted(t, end_t, side="right"))
        x = t[lo:hi] - end_t
        raw = np.nan_to_num(self.data.column(f"{role}_norm")[lo:hi])
        final = np.nan_to_num(self.data.column(f"{role}_final")[lo:hi])
        return x, raw, final
