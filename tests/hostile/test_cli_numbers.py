"""Numbers that are not numbers on the command line (issue 13 case 6).

`--rate inf`, `--rate-cap 1e-300`, `--keepalive inf`, `--stale-after inf` / `1e300`,
`sim-vehicle --duration -1` / `nan`, and a deeply nested `--motion-config` each give one clear
line naming the option and its range, and a non-zero exit: never a traceback, never a command
that runs forever. Every numeric option of every command goes through one argparse type per
kind of number (app/commands/_arguments.py); a hypothesis test fuzzes those types.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.cli import build_parser, main
from app.commands import _arguments as A
from app.core.motion.config import MotionConfigError, load_motion_config

REPO = Path(__file__).resolve().parents[2]

BAD = [
    (["bridge", "--rate", "inf"], "--rate", "from 0.1 to 1000 Hz"),
    (["bridge", "--rate-cap", "1e-300"], "--rate-cap", "from 0.1 to 1000 Hz"),
    (["bridge", "--rate-cap", "1e300"], "--rate-cap", "from 0.1 to 1000 Hz"),
    (["bridge", "--keepalive", "inf"], "--keepalive", "from 0 to 1000 Hz"),
    (["bridge", "--stale-after", "inf"], "--stale-after", "from 0.05 to 60 s"),
    (["bridge", "--stale-after", "1e300"], "--stale-after", "from 0.05 to 60 s"),
    (["bridge", "--stale-after", "0.01"], "--stale-after", "or 0 to switch the stale check off"),
    (["bridge", "--duration", "nan"], "--duration", "not a finite number"),
    (["bridge", "--connect-timeout=-inf"], "--connect-timeout", "not a finite number"),
    (["bridge", "--system-id", "1" * 5000], "--system-id", "whole number from 1 to 255"),
    (["bridge", "--system-id", "0"], "--system-id", "whole number from 1 to 255"),
    (["bridge", "--component-id", "256"], "--component-id", "whole number from 0 to 255"),
    (["sim-vehicle", "--duration=-1"], "--duration", "from 0 to 1,000,000 s"),
    (["sim-vehicle", "--duration", "nan"], "--duration", "not a finite number"),
    (["sim-vehicle", "--rc-loss", "inf"], "--rc-loss", "from 0.05 to 60 s"),
    (["sim-vehicle", "--status-every=-5"], "--status-every", "from 0 to"),
    (["sim-vehicle", "--gcs-system-id", "x"], "--gcs-system-id", "not a whole number"),
    (["calibrate", "--rest", "inf"], "--rest", "from 0.05 to 60 s"),
    (["record", "dev", "-o", "x", "--duration", "nan"], "--duration", "not a finite number"),
    (["analyze", "x.csv", "--rest-band", "inf"], "--rest-band", "at most 1"),
    (["analyze", "x.csv", "--rest-min", "1e309"], "--rest-min", "not a finite number"),
    (["--quit-after", "inf"], "--quit-after", "not a finite number"),
]


@pytest.mark.parametrize(
    ("argv", "option", "range_text"), BAD, ids=[" ".join(b[0])[:40] for b in BAD]
)
def test_bad_number_is_one_usage_line(argv, option, range_text, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [line for line in err.splitlines() if "error:" in line]
    assert f"argument {option}" in line and range_text in line, line
    assert len(line) < 200  # a 5000-digit value is not echoed whole


def _numeric_actions(parser: argparse.ArgumentParser, path: str = ""):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _numeric_actions(sub, f"{path} {name}".strip())
        elif action.type in (float, int):
            yield f"{path} {action.option_strings}"


def test_no_option_takes_a_bare_float_or_int():
    """Every numeric option of every command uses a type from _arguments (finite, ranged)."""
    assert list(_numeric_actions(build_parser())) == []


def test_good_values_still_parse():
    parser = build_parser()
    args = parser.parse_args(
        ["bridge", "--rate", "25", "--rate-cap", "1000", "--keepalive", "0", "--stale-after",
         "0.5", "--duration", "3", "--system-id", "255", "--component-id", "0"]
    )  # fmt: skip
    assert (args.rate, args.rate_cap, args.keepalive, args.stale_after) == (25, 1000, 0, 0.5)
    assert (args.system_id, args.component_id) == (255, 0)
    assert parser.parse_args(["bridge", "--stale-after", "0"]).stale_after == 0.0  # check off
    args = parser.parse_args(["sim-vehicle", "--duration", "0", "--status-every", "0"])
    assert args.duration == 0.0


def _deep_config(tmp_path: Path) -> Path:
    path = tmp_path / "deep-motion.json"
    path.write_text('{"limits": ' + "[" * 100_000 + "]" * 100_000 + "}")
    return path


def test_deep_motion_config_is_the_readers_own_error(tmp_path):
    path = _deep_config(tmp_path)
    with pytest.raises(MotionConfigError) as info:
        load_motion_config(path)
    assert info.value.problems == [f"{path}: line 1: nested deeper than 16 levels"]


def test_bridge_with_deep_motion_config_says_so_and_exits(tmp_path):
    path = _deep_config(tmp_path)
    before = path.read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "app", "bridge", "--source", "demo", "--duration", "5",
         "--motion-out", "udp:127.0.0.1:9", "--motion-config", str(path)],
        cwd=REPO, env=dict(os.environ), capture_output=True, text=True, timeout=90,
    )  # fmt: skip
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert "nested deeper than 16 levels" in proc.stderr
    assert str(path) in proc.stderr
    assert path.read_bytes() == before


TYPES = {
    "rate_hz": (A.rate_hz, 0.0, 1000.0, True),
    "rate_hz_or_off": (A.rate_hz_or_off, 0.0, 1000.0, False),
    "seconds": (A.seconds, 0.0, A.MAX_SECONDS, True),
    "seconds_or_zero": (A.seconds_or_zero, 0.0, A.MAX_SECONDS, False),
    "short_seconds": (A.short_seconds, 0.05, 60.0, False),
    "fraction": (A.fraction, 0.0, 1.0, True),
}


@settings(max_examples=200, deadline=None)
@given(
    kind=st.sampled_from(sorted(TYPES)),
    text=st.one_of(
        st.text(max_size=30),
        st.floats().map(repr),
        st.integers().map(str),
        st.sampled_from(["inf", "-inf", "nan", "1e-300", "1e300", "1_0", " 5 ", "0x10"]),
    ),
)
def test_fuzz_number_types(kind, text):
    parse, lo, hi, lo_open = TYPES[kind]
    try:
        value = parse(text)
    except argparse.ArgumentTypeError as exc:
        assert len(str(exc)) < 200
        return
    assert math.isfinite(value)
    assert (value > lo if lo_open else value >= lo) and value <= hi


@settings(max_examples=150, deadline=None)
@given(text=st.one_of(st.text(max_size=30), st.integers().map(str)))
def test_fuzz_id_types(text):
    try:
        value = A.mavlink_id(text)
    except argparse.ArgumentTypeError:
        return
    assert 1 <= value <= 255
