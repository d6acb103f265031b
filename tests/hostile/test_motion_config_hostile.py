"""Hostile motion configuration files (`--motion-config`, the GUI's motion config setting).

The reader (app/core/motion/config.py, and the platform geometry files it names) keeps its
limits: a regular file of at most 1 MiB, JSON nested at most 16 deep, finite numbers, integers
of at most 20 digits, valid Unicode; it raises only MotionConfigError with
`FILE: FIELD: problem`, names the file once and leaves it byte-identical. Plus hypothesis
fuzzing of the reader and of `motion_config_from_dict`.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.core.motion.config import (
    MAX_CONFIG_BYTES,
    MotionConfig,
    MotionConfigError,
    load_motion_config,
    motion_config_from_dict,
)


def _make(path: Path, kind: str) -> Path:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "deep":
        path.write_text('{"limits": ' + "[" * 200_000)
    elif kind == "digits":
        path.write_text('{"rate_hz": 1' + "0" * 5000 + "}")
    elif kind == "surrogate":
        path.write_text('{"description": "\\udfff"}')
    elif kind == "big":
        path.write_text('{"description": "' + "x" * MAX_CONFIG_BYTES + '"}')
    elif kind == "nan":
        path.write_text('{"rate_hz": NaN}')
    elif kind == "overflow":
        path.write_text('{"rate_hz": 1e400}')
    return path


KINDS = ["fifo", "deep", "digits", "surrogate", "big", "nan", "overflow"]


@pytest.mark.parametrize("kind", KINDS)
def test_bad_motion_config_is_one_named_problem_and_kept(tmp_path, kind):
    path = _make(tmp_path / "motion.json", kind)
    before = None if kind == "fifo" else path.read_bytes()
    start = time.monotonic()
    with pytest.raises(MotionConfigError) as info:
        load_motion_config(path)
    assert time.monotonic() - start < 5.0
    (problem,) = info.value.problems
    assert problem.startswith(f"{path}: ") and len(problem) < 300
    if kind == "fifo":
        assert path.is_fifo()
    else:
        assert path.read_bytes() == before


@pytest.mark.parametrize("kind", ["fifo", "deep", "digits"])
def test_a_hostile_platform_file_is_named(tmp_path, kind):
    platform = _make(tmp_path / "rig.json", kind)
    config = tmp_path / "motion.json"
    config.write_text(json.dumps({"platform": "rig.json"}))
    with pytest.raises(MotionConfigError) as info:
        load_motion_config(config)
    assert any(p.startswith(f"{platform}: ") for p in info.value.problems)


_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**25), 10**25), st.floats(), st.text(max_size=10)
)
_json = st.recursive(
    _leaf,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=15,
)
_KEYS = [
    "platform", "preset", "rate_hz", "output", "limits", "washout", "telemetry_timeout_s",
    "resume_ramp_s", "park_timeout_s", "workspace_margin", "description",
]  # fmt: skip


@st.composite
def _wrong_configs(draw) -> dict:
    doc: dict = {}
    for key in draw(st.lists(st.sampled_from(_KEYS), max_size=5)):
        doc[key] = draw(
            st.one_of(
                _json,
                st.sampled_from(["stewart6_linear", "gentle", "moderate", "nope.json"]),
                st.dictionaries(
                    st.sampled_from(
                        ["format", "template", "bits", "linear_velocity_m_s", "surge", "kind"]
                    ),
                    _json,
                    max_size=3,
                ),
            )
        )
    return doc


FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _check_dict(doc) -> None:
    start = time.monotonic()
    try:
        result = motion_config_from_dict(doc, source="fuzz.json")
    except MotionConfigError as exc:
        assert exc.problems and all(isinstance(p, str) for p in exc.problems)
    else:
        assert isinstance(result, MotionConfig)
    assert time.monotonic() - start < 5.0


@FUZZ
@given(data=st.binary(max_size=800))
def test_fuzz_motion_config_bytes(tmp_path, data):
    path = tmp_path / "fuzz.json"
    path.write_bytes(data)
    try:
        load_motion_config(path)
    except MotionConfigError as exc:
        assert all(p.startswith(f"{path}") for p in exc.problems)


@settings(max_examples=250, deadline=None)
@given(doc=_wrong_configs())
def test_fuzz_motion_config_structured_but_wrong(doc):
    _check_dict(doc)
