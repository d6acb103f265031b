"""Issue 19 case 8, vehicle text is data: `app.core.text.printable` shows control characters
and escape sequences instead of passing them to a terminal or a widget; `LineBudget` lets 20
lines a second through and counts the rest; the STATUSTEXT reassembly is bounded."""

from __future__ import annotations

import time
import unicodedata

from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav

from app.core.link.telemetry import MAX_CHUNKS, MAX_OPEN_TEXTS, StatusTextAssembler
from app.core.text import LineBudget, more_messages, printable

ATTACK = "\x1b]0;pwned\x07\x1b[2J\x1b[31mDISARMED"


def test_escape_sequences_are_shown_not_obeyed():
    shown = printable(ATTACK)
    assert shown == "\\x1b]0;pwned\\x07\\x1b[2J\\x1b[31mDISARMED"
    assert "\x1b" not in shown and "\x07" not in shown


def test_c1_controls_newlines_and_bidi_overrides_are_escaped():
    assert printable("a\nb\rc\td") == "a\\x0ab\\x0dc\\x09d"
    assert printable("\x9b2J") == "\\x9b2J"  # the 8-bit CSI some terminals obey
    assert printable("abc\u202edef") == "abc\\u202edef"  # right-to-left override
    assert printable("zero\u200bwidth") == "zero\\u200bwidth"


def test_ordinary_text_is_unchanged():
    for text in ("PreArm: Gyros inconsistent", "Höhe 12 m · ok", "日本語", "a  b"):
        assert printable(text) == text


def test_long_text_is_cut_with_a_mark():
    shown = printable("x" * 5000, limit=100)
    assert len(shown) == 100 and shown.endswith("…")


@given(st.text())
def test_printable_never_leaves_a_control_character_and_is_idempotent(text):
    shown = printable(text, limit=10_000)
    # Only letters, marks, digits, punctuation, symbols and spaces are left.
    assert all(ch.isprintable() or unicodedata.category(ch) == "Zs" for ch in shown), shown
    assert printable(shown, limit=10_000) == shown


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_line_budget_lets_20_a_second_through_and_counts_the_rest():
    clock = FakeClock()
    budget = LineBudget(clock=clock)
    admitted = sum(budget.admit() for _ in range(332))
    assert admitted == 20
    assert budget.held_back() == 0  # the second is not over yet
    clock.t += 1.0
    assert budget.held_back() == 312
    assert more_messages(312) == "312 more messages"
    assert budget.held_back() == 0  # said once
    assert budget.admit()  # a new second
    assert budget.held_total == 312


def test_line_budget_reports_a_held_stretch_even_when_the_next_line_starts_a_new_second():
    clock = FakeClock()
    budget = LineBudget(per_s=2, clock=clock)
    assert [budget.admit() for _ in range(5)] == [True, True, False, False, False]
    clock.t += 1.5
    assert budget.admit()  # the next line comes first ...
    assert budget.held_back() == 3  # ... and the count of the last second is still there


class Chunk:
    """A decoded STATUSTEXT as the link hands it to the assembler."""

    def __init__(self, text: str, text_id: int, seq: int, system: int = 1) -> None:
        self.text = text
        self.id = text_id
        self.chunk_seq = seq
        self.severity = mav.MAV_SEVERITY_WARNING
        self._system = system

    def get_srcSystem(self) -> int:
        return self._system

    def get_srcComponent(self) -> int:
        return 1


def test_assembled_text_comes_out_escaped():
    asm = StatusTextAssembler()
    text = ATTACK + " " * (50 - len(ATTACK))
    assert asm.add(Chunk(text, 5, 0), 1) is None
    whole = asm.add(Chunk("tail", 5, 1), 2)
    assert whole is not None and "\x1b" not in whole.text and whole.text.startswith("\\x1b]0;")
    single = asm.add(Chunk(ATTACK, 0, 0), 3)
    assert single is not None and single.text == printable(ATTACK)


def test_a_flood_of_never_ending_texts_with_a_new_id_each_is_bounded():
    asm = StatusTextAssembler()
    t0 = time.perf_counter()
    out = [asm.add(Chunk("y" * 50, text_id, 0), text_id) for text_id in range(1, 10_001)]
    per_chunk_us = (time.perf_counter() - t0) / 10_000 * 1e6
    assert all(entry is None for entry in out)  # never ended: nothing to show yet
    assert len(asm._open) <= MAX_OPEN_TEXTS
    assert asm.dropped == 10_000 - MAX_OPEN_TEXTS
    assert len(asm.expire(10_000 + 2_000_000_000)) <= MAX_OPEN_TEXTS
    assert per_chunk_us < 500  # generous: ~5-20 µs here; the point is it does not grow


def test_one_text_that_never_ends_is_released_every_max_chunks():
    asm = StatusTextAssembler()
    out = [asm.add(Chunk("z" * 50, 7, seq % 256), seq) for seq in range(10 * MAX_CHUNKS)]
    released = [entry for entry in out if entry is not None]
    assert len(released) == 10
    assert all(len(entry.text) == 50 * MAX_CHUNKS for entry in released)
    assert len(asm._open) <= 1
