"""Issue 19 case 8 through the bridge as a user runs it: a vehicle that writes escape sequences
and floods STATUSTEXT (~10 k chunks a second, a new id each, chunks that never end, plus complete
texts) cannot paint on the operator's terminal, cannot fill it (at most 20 of its lines a second,
the rest counted), and does not pull the stick send rate under the keepalive."""

from __future__ import annotations

import signal
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.core.vehicle_double import VehicleDouble
from tests.test_bridge import LineReader, bridge, wait_until

ATTACK = b"\x1b]0;pwned\x07\x1b[2J\x1b[31mDISARMED"
FLOOD_S = 4.0
CHUNKS_PER_10_MS = 90  # never-ending chunks (50 characters each, a new id each): 9 k/s
TEXTS_PER_10_MS = 10  # complete texts: 1 k/s


def _flood(vehicle: VehicleDouble, stop: threading.Event, sent: list[int]) -> None:
    m = vehicle.mav
    endless = [
        m.statustext_encode(mav.MAV_SEVERITY_INFO, b"\x1b[2J" + b"y" * 46, 1 + i, 0).pack(m)
        for i in range(9000)
    ]
    whole = [
        m.statustext_encode(mav.MAV_SEVERITY_WARNING, ATTACK + b" %d" % i, 0, 0).pack(m)
        for i in range(1000)
    ]
    i = j = 0
    next_t = time.monotonic()
    while not stop.is_set():
        for _ in range(CHUNKS_PER_10_MS):
            vehicle.sock.sendto(endless[i % len(endless)], vehicle.peer)
            i += 1
        for _ in range(TEXTS_PER_10_MS):
            vehicle.sock.sendto(whole[j % len(whole)], vehicle.peer)
            j += 1
        next_t += 0.01
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)  # pacing the flood, not a synchronisation
    sent.append(i + j)


@pytest.mark.slow
def test_vehicle_text_flood_is_escaped_counted_and_does_not_slow_the_sticks(capsys):
    vehicle = VehicleDouble()
    # Fixed 50 Hz: the stick stream's rate does not depend on how the demo sticks move, so the
    # rates before and during the flood compare.
    proc = bridge(
        "--source", "demo", "--engage", "--mavlink", f"udpout:127.0.0.1:{vehicle.port}",
        "--send-mode", "fixed", "--rate", "50",
    )  # fmt: skip
    reader = LineReader(proc.stdout)
    stop = threading.Event()
    sent: list[int] = []
    try:
        assert reader.wait_for(r"-> ENGAGED", 60.0), "\n".join(reader.lines)
        vehicle.send(vehicle.mav.statustext_encode(mav.MAV_SEVERITY_CRITICAL, ATTACK, 0, 0))
        assert reader.wait_for(r"statustext: .*DISARMED", 10.0), "\n".join(reader.lines)
        quiet_from = time.monotonic_ns()
        time.sleep(2.0)  # a window without the flood, to compare the send rate with
        flood_from = time.monotonic_ns()
        quiet_rate = len(vehicle.of_type("MANUAL_CONTROL", quiet_from, flood_from)) / 2.0
        lines_before = len(reader.lines)
        flooder = threading.Thread(target=_flood, args=(vehicle, stop, sent), daemon=True)
        flooder.start()
        time.sleep(FLOOD_S)  # the flood's length
        stop.set()
        flooder.join(5)
        flood_to = time.monotonic_ns()
        flood_s = (flood_to - flood_from) / 1e9
        flood_rate = len(vehicle.of_type("MANUAL_CONTROL", flood_from, flood_to)) / flood_s
        assert reader.wait_for(r"more messages", 5.0), "\n".join(reader.lines[-40:])
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0, proc.stderr.read()
        assert wait_until(lambda: not reader._thread.is_alive(), 5.0)
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        vehicle.close()
    flood_lines = reader.lines[lines_before:]
    texts = [line for line in flood_lines if "statustext:" in line and "more messages" not in line]
    more = [line for line in flood_lines if "more messages" in line]
    with capsys.disabled():
        print(
            f"\nflood: {sent[0] / flood_s:.0f} datagrams/s for {flood_s:.1f} s; MANUAL_CONTROL "
            f"{quiet_rate:.1f}/s before, {flood_rate:.1f}/s during; {len(texts)} text lines, "
            f"{len(more)} 'more messages' lines"
        )
    assert sent[0] / flood_s > 3000, "the flood itself did not reach its rate"
    # The operator's terminal: nothing the vehicle sent is obeyed, and at most 20 lines a second.
    assert not any("\x1b" in line or "\x07" in line for line in reader.lines)
    assert any("\\x1b[2J\\x1b[31mDISARMED" in line for line in reader.lines)
    assert len(texts) <= 20 * (flood_s + 2) + 5, len(texts)
    assert more and all("more messages" in line for line in more)
    # The control path: the stick stream keeps above half its 50 Hz (generous).
    assert flood_rate >= 25.0, (quiet_rate, flood_rate)
