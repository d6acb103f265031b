"""The MAVLink connection string reader (`app.core.link.parse_connection`) under fuzzing.

Arbitrary text and connection-shaped-but-wrong strings give LinkError (one line naming the
string) or a (device, baud) result, never another exception, within a time bound.
"""

from __future__ import annotations

import time

from hypothesis import example, given, settings
from hypothesis import strategies as st

from app.core.link import LinkError, parse_connection

_PREFIXES = ["udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:", "/dev/ttyUSB0", ""]
_PARTS = st.one_of(
    st.text(max_size=12),
    st.sampled_from(["127.0.0.1", "::1", "", ":", ",", "²", "٣", "9" * 5000, "-1", "0", "65536"]),
)


@st.composite
def _connection_like(draw) -> str:
    prefix = draw(st.sampled_from(_PREFIXES))
    sep = draw(st.sampled_from([":", ",", ""]))
    return prefix + draw(_PARTS) + sep + draw(_PARTS)


def _check(text: str) -> None:
    start = time.monotonic()
    try:
        device, baud = parse_connection(text)
    except LinkError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(device, str) and isinstance(baud, int) and baud >= 0
    assert time.monotonic() - start < 2.0


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=40))
def test_fuzz_connection_text(text):
    _check(text)


@settings(max_examples=250, deadline=None)
@given(text=_connection_like())
@example(text="udpin:\n::0")  # found by this test: the host was echoed with its newline
def test_fuzz_connection_structured_but_wrong(text):
    _check(text)


def test_unicode_digits_and_huge_ports_are_link_errors():
    for text in (
        "udpin:127.0.0.1:²",
        "udp:host:" + "9" * 5000,
        "/dev/ttyUSB0,٣",
        "/dev/x," + "9" * 5000,
    ):
        try:
            parse_connection(text)
        except LinkError:
            continue
        raise AssertionError(f"{text[:30]!r} was accepted")
