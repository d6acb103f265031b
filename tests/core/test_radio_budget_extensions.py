"""The serial radio budget counts MANUAL_CONTROL's extension bytes (issue 22): aux1-6 with
enabled_extensions (and buttons2) make each datagram up to 17 bytes longer than the plain
four-axis one the automatic rate cap was first fitted to; the link refits the cap when such a
frame first goes out, so a 57600-baud line stays within its budget with every aux moving."""

from __future__ import annotations

import os
import select
import threading
import time

import pytest

from app.core.link import MavlinkLink
from app.core.types import AUX_ROLES, ControlFrame

BUDGET_57600 = 0.5 * 57600 / 10


def frame(seq: int, *, aux: bool = True, buttons: int = 0) -> ControlFrame:
    wave = ((seq % 200) - 100) / 100
    values = {role: wave for role in AUX_ROLES} if aux else {}
    return ControlFrame(
        wave, 0.0, 0.0, (seq % 100) / 100, buttons, time.monotonic_ns(), seq, aux=values
    )


class PtyReader:
    """The far end of a pty pair: counts bytes with their arrival times."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.arrivals: list[tuple[int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            readable, _, _ = select.select([self.fd], [], [], 0.05)
            if readable:
                try:
                    data = os.read(self.fd, 65536)
                except OSError:
                    return
                self.arrivals.append((time.monotonic_ns(), len(data)))

    def bytes_between(self, t0: int, t1: int) -> int:
        return sum(n for t, n in list(self.arrivals) if t0 <= t < t1)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1)


@pytest.fixture
def serial():
    """Started links on the slave ends of pty pairs (57600 baud), each drained by a reader."""
    opened = []

    def make(**kwargs) -> MavlinkLink:
        master, slave = os.openpty()
        reader = PtyReader(master)
        link = MavlinkLink(f"{os.ttyname(slave)},57600", **kwargs).start()
        opened.append((link, reader, master, slave))
        return link

    yield make
    for link, reader, master, slave in opened:
        link.close()
        reader.close()
        os.close(master)
        os.close(slave)


def test_extension_fields_refit_the_automatic_cap_to_the_bigger_datagram(serial):
    link = serial()
    plain_cap = link.policy.rate_cap_hz
    plain_bytes = link.budget_frame_bytes
    link.submit(frame(1, aux=False, buttons=0xFFFF_FFFF))
    assert link.policy.rate_cap_hz == plain_cap  # buttons2 was counted from the start
    link.submit(frame(2))
    # All six aux at full: x..target (11) + buttons2, enabled_extensions, s, t, aux1-6 (19).
    assert link.budget_frame_bytes == plain_bytes + 17
    assert link.policy.rate_cap_hz < plain_cap
    assert link.policy.rate_cap_hz * link.budget_frame_bytes == pytest.approx(
        plain_cap * plain_bytes, rel=1e-6
    )
    assert link.policy.keepalive_hz <= link.policy.rate_cap_hz / 2


def test_only_aux1_counts_fewer_bytes_than_all_six(serial):
    one = serial()
    six = serial()
    base = one.budget_frame_bytes
    f = frame(3)
    one.submit(ControlFrame(0.0, 0.0, 0.0, 0.0, 0, 0, 1, aux={"aux1": 0.5}))
    six.submit(f)
    assert base < one.budget_frame_bytes < six.budget_frame_bytes


def test_explicit_rate_cap_is_not_refitted(serial):
    from app.core.link import SendPolicy

    link = serial(policy=SendPolicy(rate_cap_hz=200.0))
    link.submit(frame(1))
    assert link.policy.rate_cap_hz == 200.0


def test_serial_57600_with_all_aux_moving_stays_within_its_budget():
    master, slave = os.openpty()
    reader = PtyReader(master)
    link = MavlinkLink(f"{os.ttyname(slave)},57600").start()
    try:
        start = time.monotonic_ns()
        window = (start + 500_000_000, start + 2_500_000_000)
        seq = 0
        while time.monotonic_ns() < window[1]:
            seq += 1
            link.submit(frame(seq))
            time.sleep(0.0025)
        used = reader.bytes_between(*window) / 2.0
        assert used <= BUDGET_57600, f"{used:.0f} B/s on 57600 baud, budget {BUDGET_57600:.0f}"
        assert used >= 0.4 * BUDGET_57600  # the sticks still get most of what they may use
        assert link.stats().bytes_per_s <= BUDGET_57600
    finally:
        link.close()
        reader.close()
        os.close(master)
        os.close(slave)


def test_rc_override_channels_above_8_refit_the_cap(serial):
    """RC override: the map grows channels 9-18 when a profile maps aux roles there (the engine
    applies it at attach); the first frame on channel 12 is a longer datagram and is counted."""
    from app.core.link.payload import RcChannelMap

    link = serial(protocol="rc-override")
    plain_cap, plain_bytes = link.policy.rate_cap_hz, link.budget_frame_bytes
    link.rc_map = RcChannelMap().with_extra({"aux2": 12})
    link.submit(ControlFrame(0.0, 0.0, 0.0, 0.0, 0, time.monotonic_ns(), 1, aux={"aux2": 1.0}))
    assert link.budget_frame_bytes == plain_bytes + 8  # ch9..ch12 now on the wire, 2 bytes each
    assert link.policy.rate_cap_hz < plain_cap
