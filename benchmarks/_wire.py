"""The two processes on the far ends of the latency benchmark's wires.

`writer`: plays the kernel. It writes real 24-byte `struct input_event` records (one ABS_X
report plus its SYN_REPORT per `os.write`, as evdev delivers a HID report) into an inherited pipe
fd on a schedule (ramps at a report rate, isolated steps after rest), and logs the
`time.monotonic_ns()` taken just before each write. With `--evemu-epoch-ns` it plays
`evemu-record` on the far end of an ssh pipe instead: the same reports as `E:` text lines.

`vehicle`: plays the drone. It listens on a loopback UDP port, answers every new peer with a
MAVLink HEARTBEAT as a quadrotor (system 1, component 1) and again once a second, stamps every
datagram with `time.monotonic_ns()` the moment `recvfrom` returns, and only after it is told to
stop decodes them (MANUAL_CONTROL x/y/z/r) and hands the records back on stdout.

Both run as separate processes so that neither competes with the app for its GIL, as the kernel
and a real vehicle do not. CLOCK_MONOTONIC is system-wide, so their stamps compare directly with
the app's. This module never imports `app` (a short start-up) and never retries or hides a
failed write: a benchmark that cannot write its input must stop and say so.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import socket
import struct
import sys
import time
from array import array

EVENT = struct.Struct("llHHi")  # struct input_event on 64-bit Linux: 24 bytes
EV_SYN, EV_ABS, SYN_REPORT, ABS_X = 0, 3, 0, 0
WRITE_RECORD_FIELDS = 4  # t_write_ns, value, direction, segment index
VEHICLE_RECORD_FIELDS = 6  # t_recv_ns, peer port, x, y, z, r
_HEARTBEAT_PERIOD_NS = 1_000_000_000


def report_bytes(value: int, code: int = ABS_X) -> bytes:
    """One HID report as the kernel hands it to a reader: the axis event, then SYN_REPORT."""
    now_us = time.time_ns() // 1000  # evdev stamps CLOCK_REALTIME by default
    sec, usec = divmod(now_us, 1_000_000)
    return EVENT.pack(sec, usec, EV_ABS, code, value) + EVENT.pack(sec, usec, EV_SYN, SYN_REPORT, 0)


def evemu_report_bytes(value: int, epoch_ns: int, code: int = ABS_X) -> bytes:
    """The same report as `evemu-record` prints it (`E:` lines, times since the recorder's
    start at `epoch_ns` on CLOCK_MONOTONIC), for the evemu-stream scenario."""
    sec, rem = divmod(max(0, time.monotonic_ns() - epoch_ns), 1_000_000_000)
    stamp = f"{sec}.{rem // 1000:06d}"
    return (
        f"E: {stamp} 0003 {code:04x} {value:04d}\t# EV_ABS / ABS_X {value}\n"
        f"E: {stamp} 0000 0000 0000\t# ------------ SYN_REPORT (0) ----------\n"
    ).encode()


def _sleep_until(due_ns: int) -> None:
    delay = due_ns - time.monotonic_ns()
    if delay > 0:
        time.sleep(delay / 1e9)


def play(fd: int, plan: dict, records: array, encode=report_bytes) -> int:
    """Write the plan's segments to `fd`; append (t, value, direction, segment) per write.
    Returns the final value. Segments: ramp (rate_hz, step, duration_s, lo, hi), steps (count,
    rest_ms [min, max], lo, hi, min_delta, seed), hold (duration_s). `encode(value)` gives the
    bytes of one report (kernel records by default)."""
    value = int(plan["start"])
    direction = 1
    monotonic_ns = time.monotonic_ns
    write = os.write
    for index, seg in enumerate(plan["segments"]):
        kind = seg["kind"]
        if kind == "hold":
            time.sleep(float(seg["duration_s"]))
        elif kind == "ramp":
            period = int(1e9 / float(seg["rate_hz"]))
            step = int(seg["step"])
            lo, hi = int(seg["lo"]), int(seg["hi"])
            count = int(float(seg["duration_s"]) * float(seg["rate_hz"]))
            due = monotonic_ns()
            for _ in range(count):
                nxt = value + direction * step
                if not lo <= nxt <= hi:
                    direction = -direction
                    nxt = value + direction * step
                value = nxt
                _sleep_until(due)
                data = encode(value)
                t = monotonic_ns()
                write(fd, data)
                records.extend((t, value, direction, index))
                due += period
                if t - due > period:  # overslept by more than a report: keep the rate, not a burst
                    due = t + period
        elif kind == "steps":
            rng = random.Random(int(seg.get("seed", 1)))
            lo, hi = int(seg["lo"]), int(seg["hi"])
            rest_lo, rest_hi = (float(x) / 1000.0 for x in seg["rest_ms"])
            min_delta = int(seg["min_delta"])
            for _ in range(int(seg["count"])):
                time.sleep(rng.uniform(rest_lo, rest_hi))
                target = value
                while abs(target - value) < min_delta:
                    target = rng.randint(lo, hi)
                step_dir = 1 if target > value else -1
                value = target
                data = encode(value)
                t = monotonic_ns()
                write(fd, data)
                records.extend((t, value, step_dir, index))
        else:
            raise ValueError(f"writer plan: segment {index}: unknown kind {kind!r}")
    return value


def run_writer(fd: int, plan_text: str, out_path: str, evemu_epoch_ns: int | None = None) -> int:
    plan = json.loads(plan_text)
    records = array("q")
    encode = report_bytes
    if evemu_epoch_ns is not None:

        def encode(value: int) -> bytes:
            return evemu_report_bytes(value, evemu_epoch_ns)

    try:
        play(fd, plan, records, encode)
    except OSError as exc:
        print(f"writer: write to pipe fd {fd} failed: {exc}", file=sys.stderr)
        return 1
    finally:
        with open(out_path, "wb") as out:
            records.tofile(out)
    return 0


def _heartbeat_bytes(mav: object, mavlink2: object) -> bytes:
    msg = mav.heartbeat_encode(  # type: ignore[attr-defined]
        mavlink2.MAV_TYPE_QUADROTOR,  # type: ignore[attr-defined]
        mavlink2.MAV_AUTOPILOT_PX4,  # type: ignore[attr-defined]
        mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,  # type: ignore[attr-defined]
        0,
        mavlink2.MAV_STATE_STANDBY,  # type: ignore[attr-defined]
    )
    return bytes(msg.pack(mav))


def run_vehicle() -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.setblocking(False)
    print(sock.getsockname()[1], flush=True)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    peers: set[tuple[str, int]] = set()
    raw: list[tuple[int, int, bytes]] = []
    poller = select.poll()
    poller.register(sock.fileno(), select.POLLIN)
    stdin_fd = sys.stdin.fileno()
    poller.register(stdin_fd, select.POLLIN | select.POLLHUP)
    next_hb = time.monotonic_ns() + _HEARTBEAT_PERIOD_NS
    monotonic_ns = time.monotonic_ns
    running = True
    while running:
        timeout_ms = max(0, (next_hb - monotonic_ns()) // 1_000_000)
        for fd, _mask in poller.poll(timeout_ms):
            if fd == stdin_fd:
                running = False  # any line or EOF: stop
                continue
            while True:
                try:
                    data, addr = sock.recvfrom(2048)
                except BlockingIOError:
                    break
                t = monotonic_ns()
                raw.append((t, addr[1], data))
                if addr not in peers:
                    peers.add(addr)
                    try:
                        sock.sendto(_heartbeat_bytes(mav, mavlink2), addr)
                    except OSError as exc:
                        print(f"vehicle: heartbeat to {addr} failed: {exc}", file=sys.stderr)
        if monotonic_ns() >= next_hb:
            next_hb += _HEARTBEAT_PERIOD_NS
            beat = _heartbeat_bytes(mav, mavlink2)
            for addr in list(peers):
                try:
                    sock.sendto(beat, addr)
                except OSError:
                    peers.discard(addr)  # that link has closed its socket
    sock.close()
    out = array("q")
    parser = mavlink2.MAVLink(None)
    for t, port, data in raw:
        try:
            messages = parser.parse_buffer(data) or []
        except mavlink2.MAVError as exc:
            print(f"vehicle: undecodable datagram from port {port}: {exc}", file=sys.stderr)
            continue
        for msg in messages:
            if msg.get_type() == "MANUAL_CONTROL":
                out.extend((t, port, msg.x, msg.y, msg.z, msg.r))
    sys.stdout.flush()
    sys.stdout.buffer.write(out.tobytes())
    sys.stdout.buffer.flush()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="role", required=True)
    w = sub.add_parser("writer")
    w.add_argument("--fd", type=int, required=True)
    w.add_argument("--plan", required=True, help="JSON plan")
    w.add_argument("--out", required=True, help="file for the write log (int64 records)")
    w.add_argument(
        "--evemu-epoch-ns",
        type=int,
        help="write evemu-record text lines, times since this CLOCK_MONOTONIC instant",
    )
    sub.add_parser("vehicle")
    args = parser.parse_args(argv)
    if args.role == "writer":
        return run_writer(args.fd, args.plan, args.out, args.evemu_epoch_ns)
    return run_vehicle()


if __name__ == "__main__":
    sys.exit(main())
