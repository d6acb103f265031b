"""Vehicle text is data: what a vehicle (or anything on the link) says is shown, never obeyed.

`printable(text)` is the one function every printer of a vehicle's words goes through (the
bridge's lines, the session log's event rows, the window's message line and vehicle panel): it
keeps ordinary text and writes every control character as a visible escape, so
``"\\x1b[2J\\x1b[31mDISARMED"`` prints as the 17 characters ``\\x1b[2J\\x1b[31mDISARMED`` and a
terminal never clears or repaints. Bidirectional overrides and other invisible format
characters (which can make text read backwards or hide part of it) are escaped too.

`LineBudget` lets at most `per_s` vehicle text lines a second through (20 by default) and counts
the rest, so a flood of STATUSTEXT cannot fill the terminal or the window: the next line after a
held-back stretch is preceded by "312 more messages".

Pure and thread-safe; imports nothing from the app (a base module every layer may use).
"""

from __future__ import annotations

import threading
import time
import unicodedata
from collections.abc import Callable

MAX_TEXT_CHARS = 1000  # one vehicle text, after escaping (a STATUSTEXT is at most 50 × chunks)
LINES_PER_S = 20

# C0 controls, DEL, C1 controls; plus the format characters (Cf: bidi overrides, zero-width
# joiners, ...), line / paragraph separators (Zl, Zp), surrogates and private use are unsafe.
_UNSAFE_CATEGORIES = frozenset({"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"})
_cache: dict[str, str] = {}


def _escape(ch: str) -> str:
    shown = _cache.get(ch)
    if shown is None:
        code = ord(ch)
        if unicodedata.category(ch) not in _UNSAFE_CATEGORIES:
            shown = ch
        elif code <= 0xFF:
            shown = f"\\x{code:02x}"
        elif code <= 0xFFFF:
            shown = f"\\u{code:04x}"
        else:
            shown = f"\\U{code:08x}"
        if len(_cache) < 4096:
            _cache[ch] = shown
    return shown


def printable(text: object, limit: int = MAX_TEXT_CHARS) -> str:
    """`text` with every control / invisible format character shown as an escape (``\\x1b``,
    ``\\u202e``), cut to `limit` characters ("…" marks the cut). Idempotent: the result contains
    no control character, so printing it can only show characters. Spaces stay; tabs, newlines
    and carriage returns are escaped too (one vehicle text is one line)."""
    s = text if isinstance(text, str) else str(text)
    # The common case, nothing to escape, is one C call (space counts as printable).
    shown = s if s.isprintable() else "".join(_escape(ch) for ch in s)
    if len(shown) > limit:
        shown = shown[: max(0, limit - 1)] + "…"
    return shown


def more_messages(count: int) -> str:
    """What stands for `count` vehicle texts that were held back."""
    return f"{count} more message{'s' if count != 1 else ''}"


class LineBudget:
    """At most `per_s` lines in each second; the rest are counted, not shown.

    `admit()` is called once per line: True means show it. `held_back()` returns (and resets) the
    number of lines refused since the last call, once their second is over, so the caller can say
    "N more messages" before the next line it shows (or on its own, from a timer)."""

    def __init__(
        self, per_s: int = LINES_PER_S, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if per_s < 1:
            raise ValueError("a line budget needs at least 1 line a second")
        self.per_s = per_s
        self._clock = clock
        self._lock = threading.Lock()
        self._window_start = float("-inf")
        self._in_window = 0
        self._held = 0  # refused in the current second
        self._ready = 0  # refused in seconds that are over, not yet reported
        self.held_total = 0

    def _roll(self, now: float) -> None:
        if now - self._window_start >= 1.0:
            self._window_start = now
            self._in_window = 0
            self._ready += self._held
            self._held = 0

    def admit(self) -> bool:
        now = self._clock()
        with self._lock:
            self._roll(now)
            if self._in_window < self.per_s:
                self._in_window += 1
                return True
            self._held += 1
            self.held_total += 1
            return False

    def held_back(self) -> int:
        """Lines refused in a second that is over (0 while it lasts); resets the count."""
        now = self._clock()
        with self._lock:
            if now - self._window_start >= 1.0:
                self._ready += self._held
                self._held = 0
            held, self._ready = self._ready, 0
            return held
