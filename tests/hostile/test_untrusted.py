"""The shared reader rules (app/core/untrusted.py): linear time on adversarial JSON, regular
files only, and only UntrustedInputError (or a value) from any text."""

from __future__ import annotations

import json
import os
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core import untrusted as U

ADVERSARIAL = {
    "open brackets": "[" * 1_000_000,
    "closed pairs": "[]" * 500_000,
    "escaped quotes": '"' + '\\"' * 500_000,  # each quote would restart a naive string scan
    "escaped quotes, lone backslash at the end": '"' + '\\"' * 500_000 + "\\",
    "many small strings": '["a",' + '"a",' * 250_000 + '"a"]',
    "a long number": "1" * 1_000_000,
    "a long float": "0." + "1" * 1_000_000,
}


@pytest.mark.parametrize("name", sorted(ADVERSARIAL))
def test_adversarial_json_is_linear(name):
    text = ADVERSARIAL[name]
    start = time.monotonic()
    try:
        U.loads_json(text, max_depth=16)
    except U.UntrustedInputError:
        pass
    assert time.monotonic() - start < 5.0  # ~0.1 s when linear; minutes when quadratic


def test_depth_limit_names_the_line():
    with pytest.raises(U.UntrustedInputError) as info:
        U.loads_json('{\n"a":\n[[[[', max_depth=3)
    assert info.value.line == 3 and "nested deeper than 3 levels" in str(info.value)
    assert U.loads_json('["[[[[", {"]": "{{{{"}]', max_depth=2) == ["[[[[", {"]": "{{{{"}]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[1e400]", "too large"),
        ("[-1e400]", "too large"),
        ("[NaN]", "NaN is not a number JSON allows"),
        ("[Infinity]", "Infinity is not a number"),
        ("[" + "9" * 21 + "]", "integer of 21 digits"),
        ('["\\udc80"]', "lone surrogate"),
        ('{"\\ud800": 1}', "lone surrogate"),
        ("[1,]", "invalid JSON"),
    ],
)
def test_values_json_does_not_allow(text, message):
    with pytest.raises(U.UntrustedInputError, match=message):
        U.loads_json(text)


def test_valid_surrogate_pairs_and_big_ints_within_the_limit_are_fine():
    assert U.loads_json('["\\ud83d\\ude00", 99999999999999999999]') == ["😀", 10**20 - 1]


def test_only_regular_files(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(U.UntrustedInputError, match="FIFO"):
        U.read_json_file(fifo, max_bytes=100)
    with pytest.raises(U.UntrustedInputError, match="character device"):
        U.read_json_file("/dev/zero", max_bytes=100)
    with pytest.raises(U.UntrustedInputError, match="is a directory"):
        U.read_json_file(tmp_path, max_bytes=100)
    big = tmp_path / "big.json"
    big.write_text("[" + "0," * 100 + "0]")
    with pytest.raises(U.UntrustedInputError, match="larger than the limit of 100 bytes"):
        U.read_json_file(big, max_bytes=100)
    with pytest.raises(FileNotFoundError):
        U.read_json_file(tmp_path / "missing.json", max_bytes=100)
    assert not U.is_regular_file(fifo) and U.is_regular_file(big)
    assert not U.is_regular_file("x" * 5000)  # ENAMETOOLONG is "no"


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=300))
def test_fuzz_bytes(data):
    try:
        value = U.loads_json(U.decode_utf8(data))
    except U.UntrustedInputError:
        return
    json.dumps(value, allow_nan=False)  # what it returns is plain, finite, printable JSON


@settings(max_examples=200, deadline=None)
@given(text=st.text(alphabet='[]{}",:\\0123456789.eE+-nulltrefaINinfy \n', max_size=200))
def test_fuzz_json_shaped_text(text):
    try:
        value = U.loads_json(text, max_depth=8)
    except U.UntrustedInputError:
        return
    json.dumps(value, allow_nan=False)
