"""Hostile GUI settings files: limits, one named problem, the file kept byte-identical.

The settings reader (app/settings.py) never raises: a settings file with 200,000 nested `[`, a
5,000-digit integer, a lone surrogate, a FIFO or an oversized file gives the defaults and one
problem naming the file; `save_settings` then refuses to replace it (SettingsError), and the GUI
still starts with such a file. Plus hypothesis fuzzing: defaults or valid settings, never
another exception, within a time bound.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.settings import (
    MAX_SETTINGS_BYTES,
    GuiSettings,
    SettingsError,
    load_settings,
    save_settings,
)

REPO = Path(__file__).resolve().parents[2]


def _make(path: Path, kind: str) -> Path:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "deep":
        path.write_text("[" * 200_000)
    elif kind == "digits":
        path.write_text('{"rate_cap_hz": 1' + "0" * 5000 + "}")
    elif kind == "surrogate":
        path.write_text('{"mavlink": "udpout:\\ud800"}')
    elif kind == "big":
        path.write_text('{"mavlink": "' + "x" * (MAX_SETTINGS_BYTES + 1) + '"}')
    elif kind == "infinity":
        path.write_text('{"keepalive_hz": Infinity}')
    return path


KINDS = ["fifo", "deep", "digits", "surrogate", "big", "infinity"]


@pytest.mark.parametrize("kind", KINDS)
def test_bad_settings_file_gives_defaults_one_problem_and_is_kept(tmp_path, kind):
    path = _make(tmp_path / "settings.json", kind)
    before = None if kind == "fifo" else path.read_bytes()
    start = time.monotonic()
    loaded, problems = load_settings(path)
    assert time.monotonic() - start < 5.0
    assert loaded == GuiSettings()
    assert len(problems) == 1 and problems[0].startswith(f"{path}: ")
    assert "\n" not in problems[0] and len(problems[0]) < 300
    with pytest.raises(SettingsError, match="kept"):
        save_settings(GuiSettings(mavlink="udpout:127.0.0.1:14550"), path)
    if kind == "fifo":
        assert path.is_fifo()
    else:
        assert path.read_bytes() == before


def test_a_field_problem_still_saves(tmp_path):
    """Only a file that is not a settings object is kept; a bad value is corrected on save."""
    path = tmp_path / "settings.json"
    path.write_text(json.dumps({"protocol": "smoke-signals", "mavlink": "udpout:1.2.3.4:5"}))
    loaded, problems = load_settings(path)
    assert loaded.mavlink == "udpout:1.2.3.4:5" and loaded.protocol == "manual-control"
    assert len(problems) == 1 and "protocol" in problems[0]
    save_settings(loaded, path)
    assert json.loads(path.read_text())["protocol"] == "manual-control"


def test_gui_starts_with_a_hostile_settings_file(tmp_path):
    path = _make(tmp_path / "settings.json", "deep")
    before = path.read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "app", "--demo", "--quit-after", "0.5", "--settings", str(path)],
        cwd=REPO,
        env=dict(os.environ, QT_QPA_PLATFORM="offscreen"),
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if str(path) in line]
    assert lines and lines[0].startswith("motion-cockpit: settings: ")
    assert "nested deeper than 8 levels" in lines[0]
    assert path.read_bytes() == before


_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**25), 10**25),
    st.floats(),
    st.text(max_size=20),
)
_json = st.recursive(
    _leaf,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=12,
)
_FIELDS = [f for f in GuiSettings.__dataclass_fields__]


@st.composite
def _wrong_settings(draw) -> bytes:
    doc = {}
    for name in draw(st.lists(st.sampled_from(_FIELDS), max_size=5)):
        doc[name] = draw(
            st.one_of(
                _json,
                st.sampled_from(["udp:127.0.0.1:0", "serial:/dev/null,9600", "udp:", "x" * 300]),
            )
        )
    return json.dumps(doc).encode()


FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _check(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "settings.json"
    path.write_bytes(data)
    start = time.monotonic()
    loaded, problems = load_settings(path)
    assert time.monotonic() - start < 5.0
    assert isinstance(loaded, GuiSettings)
    assert all(isinstance(p, str) and p.startswith(f"{path}: ") for p in problems)
    assert loaded.problems() == [] or problems  # what is kept is valid, or it was reported


@FUZZ
@given(data=st.binary(max_size=1000))
def test_fuzz_settings_bytes(tmp_path, data):
    _check(tmp_path, data)


@FUZZ
@given(data=_wrong_settings())
def test_fuzz_settings_structured_but_wrong(tmp_path, data):
    _check(tmp_path, data)
