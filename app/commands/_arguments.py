"""Argument types the subcommands share (a private module: app.cli registers no command here).

One argparse type per kind of number, each finite and within a stated range that its message
names, so `--rate inf`, `--rate-cap 1e-300` or `--duration nan` is one clear usage line (exit 2)
instead of a traceback or a command that never ends:

| type | range | used for |
|---|---|---|
| `rate_hz` | 0.1 .. 1000 Hz | send rates, rate caps |
| `rate_hz_or_off` | 0 .. 1000 Hz | keepalive (0 = off) |
| `seconds` | above 0 .. 1,000,000 s (11.5 days) | durations, timeouts |
| `seconds_or_zero` | 0 .. 1,000,000 s | where 0 means "no limit", "quiet" or "at once" |
| `short_seconds` | 0.05 .. 60 s | stale-device and RC-loss timeouts, rest time |
| `fraction` | above 0 .. 1 | normalised bands |
| `mavlink_id` / `component_id` | 1 .. 255 / 0 .. 255 | MAVLink system and component ids |
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

MAX_SECONDS = 1_000_000.0
MAX_RATE_HZ = 1000.0


def _shown(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _num(value: float) -> str:
    return f"{value:,.0f}" if value >= 1e5 and value.is_integer() else f"{value:g}"


def _range_text(lo: float, hi: float, lo_open: bool, unit: str) -> str:
    suffix = f" {unit}" if unit else ""
    if lo_open:
        return f"a number greater than {_num(lo)} and at most {_num(hi)}{suffix}"
    return f"a number from {_num(lo)} to {_num(hi)}{suffix}"


def finite_number(
    lo: float, hi: float, *, lo_open: bool = False, unit: str = "", name: str = "number"
) -> Callable[[str], float]:
    """An argparse type: a finite float in lo..hi (lo exclusive when `lo_open`)."""
    span = _range_text(lo, hi, lo_open, unit)

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{_shown(text)} is not a number; give {span}"
            ) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{_shown(text)} is not a finite number; give {span}")
        too_low = value <= lo if lo_open else value < lo
        if too_low or value > hi:
            raise argparse.ArgumentTypeError(f"{_shown(text)} is out of range; give {span}")
        return value

    parse.__name__ = name  # argparse names the type by it in some messages
    return parse


def finite_int(lo: int, hi: int, *, name: str = "integer") -> Callable[[str], int]:
    """An argparse type: a whole number in lo..hi."""

    def parse(text: str) -> int:
        stripped = text.strip()
        if len(stripped) > 20:
            raise argparse.ArgumentTypeError(
                f"{_shown(text)} is out of range; give a whole number from {lo} to {hi}"
            )
        try:
            value = int(stripped, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{_shown(text)} is not a whole number; give one from {lo} to {hi}"
            ) from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(
                f"{text} is out of range; give a whole number from {lo} to {hi}"
            )
        return value

    parse.__name__ = name
    return parse


MIN_RATE_HZ = 0.1  # slower is no control; and 1/rate must stay a sane interval
rate_hz = finite_number(MIN_RATE_HZ, MAX_RATE_HZ, unit="Hz", name="rate")
rate_hz_or_off = finite_number(0.0, MAX_RATE_HZ, unit="Hz", name="rate")
seconds = finite_number(0.0, MAX_SECONDS, lo_open=True, unit="s", name="seconds")
seconds_or_zero = finite_number(0.0, MAX_SECONDS, unit="s", name="seconds")
short_seconds = finite_number(0.05, 60.0, unit="s", name="seconds")
fraction = finite_number(0.0, 1.0, lo_open=True, name="fraction")


def stale_seconds(text: str) -> float:
    """--stale-after: 0 switches the stale check off, else 0.05..60 s (a shorter threshold would
    call every gap of a live stream a stall)."""
    try:
        if float(text) == 0.0:
            return 0.0
    except ValueError:
        pass  # short_seconds says what is wrong with it
    try:
        return short_seconds(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (or 0 to switch the stale check off)") from None


mavlink_id = finite_int(1, 255, name="system id")
component_id = finite_int(0, 255, name="component id")
# A positive finite number with no tighter range of its own (kept for options added elsewhere).
positive_float = finite_number(0.0, 1e9, lo_open=True, name="positive number")
