"""Cost of the per-sample control path: microseconds per axis sample, and where a core saturates.

Measures the app's own objects, in this process, with `time.perf_counter_ns()` around each call:
- `Pipeline.process` on batches of one axis event and of four (stick X/Y/twist/throttle), for
  profiles with no filter, EMA, 1€, and the shipped Logitech Extreme 3D Pro profile (calibration,
  dead zones, spike rejection, 1€);
- four devices with four axes each, batches interleaved, as four devices at 1 kHz would arrive;
- the rest of the input thread's work per report: `InputLoop.run_once` reading one report from a
  real pipe through `EvdevSource` (poll, read, decode, batch cut), and `SafetyArbiter.filter` +
  `MavlinkLink.submit` sending MANUAL_CONTROL to a loopback UDP socket (rate cap out of the way).
Saturation = samples per second one core sustains in a tight loop (no per-call timer).

Run: python benchmarks/pipeline.py [--quick] [--json PATH]. Nothing here tunes the app.
"""

from __future__ import annotations

import argparse
import gc
import os
import random
import socket
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.core import xdg
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import FilterConfig, load_profile
from app.core.types import (
    EV_ABS,
    AxisInfo,
    ControlFrame,
    DeviceIdentity,
    DeviceInfo,
    DeviceKind,
    InputBatch,
    InputEvent,
)
from benchmarks import _harness as h

AXES4 = (h.ABS_X, h.ABS_Y, h.ABS_RZ, h.ABS_THROTTLE)
FILTERS: dict[str, FilterConfig] = {
    "none": FilterConfig(),
    "ema": FilterConfig(type="ema", cutoff_hz=10.0),
    "one_euro": FilterConfig(type="one_euro", min_cutoff=2.0, beta=5.0, d_cutoff=1.0),
}
TARGET_US = 20.0
FOUR_DEVICE_BATCH_RATE = 4 * 1000  # four devices, 1 kHz each, one batch (4 axes) per report


def extreme_3d_pro() -> tuple[DeviceInfo, Any]:
    """The shipped Logitech profile and a DeviceInfo with that stick's ranges (devices.json)."""
    profile = load_profile(xdg.shipped_profiles_dir() / "logitech-extreme-3d-pro.json")
    axes = {
        0x00: AxisInfo(0x00, "ABS_X", 0, 1023, 3, 63, 512),
        0x01: AxisInfo(0x01, "ABS_Y", 0, 1023, 3, 63, 512),
        0x05: AxisInfo(0x05, "ABS_RZ", 0, 255, 0, 15, 128),
        0x06: AxisInfo(0x06, "ABS_THROTTLE", 0, 255, 0, 15, 0),
        0x10: AxisInfo(0x10, "ABS_HAT0X", -1, 1, 0, 0, 0),
        0x11: AxisInfo(0x11, "ABS_HAT0Y", -1, 1, 0, 0, 0),
    }
    identity = DeviceIdentity("Logitech Logitech Extreme 3D Pro", 0x046D, 0xC215)
    info = DeviceInfo("/dev/input/bench1", identity, axes, (), DeviceKind.STICK)
    return info, profile


def make_batches(
    device_ids: list[str], info: DeviceInfo, n: int, axes: tuple[int, ...], seed: int
) -> list[InputBatch]:
    """`n` batches, devices in turn, 1 ms apart per device; each axis random-walks a few counts
    per report (a moving stick: no spikes held, every filter does real work)."""
    rng = random.Random(seed)
    values = {(d, c): info.axes[c].value for d in device_ids for c in axes}
    t = 1_000_000_000
    period = 1_000_000 // len(device_ids)
    out = []
    for i in range(n):
        dev = device_ids[i % len(device_ids)]
        t += period
        events = []
        for code in axes:
            axis = info.axes[code]
            v = values[(dev, code)] + rng.randint(-4, 4)
            v = min(max(v, axis.min), axis.max)
            values[(dev, code)] = v
            events.append(InputEvent(EV_ABS, code, v, t))
        out.append(InputBatch(dev, events, t))
    return out


def time_calls(fn: Any, items: list[Any], warmup: int) -> list[int]:
    """Per-call wall time (ns) of fn(item); GC off while timing (it would add ms spikes that are
    the collector's, reported separately by `saturation`)."""
    for item in items[:warmup]:
        fn(item)
    clock = time.perf_counter_ns
    out = []
    gc.disable()
    try:
        for item in items[warmup:]:
            t0 = clock()
            fn(item)
            out.append(clock() - t0)
    finally:
        gc.enable()
    return out


def saturation(fn: Any, items: list[Any], samples_per_item: int) -> float:
    """Samples per second one core sustains calling fn over items (GC on, as in the app)."""
    t0 = time.perf_counter_ns()
    for item in items:
        fn(item)
    elapsed = time.perf_counter_ns() - t0
    return len(items) * samples_per_item / (elapsed / 1e9)


def pipeline_rows(n: int) -> list[dict[str, Any]]:
    info = h.bench_device_info()
    rows = []
    cases: list[tuple[str, DeviceInfo, Any]] = [
        (name, info, h.bench_profile(f, name)) for name, f in FILTERS.items()
    ]
    shipped_info, shipped = extreme_3d_pro()
    cases.append(("shipped Extreme 3D Pro", shipped_info, shipped))
    for name, dev_info, profile in cases:
        for axes in ((h.ABS_X,), AXES4):
            pipe = Pipeline()
            pipe.attach("dev", dev_info, profile)
            batches = make_batches(["dev"], dev_info, n, axes, seed=len(axes))
            calls = time_calls(pipe.process, batches, warmup=min(500, n // 10))
            rate = saturation(pipe.process, make_batches(["dev"], dev_info, n, axes, 9), len(axes))
            per = h.summary_us(calls)
            rows.append(
                {
                    "case": name,
                    "axes_per_batch": len(axes),
                    "per_batch": per,
                    "per_sample_p50_us": per["p50_us"] / len(axes),
                    "per_sample_p99_us": per["p99_us"] / len(axes),
                    "saturation_samples_per_s": rate,
                }
            )
    return rows


def four_devices(n: int) -> dict[str, Any]:
    """Four shipped-profile sticks, four axes each, batches interleaved as they would arrive."""
    info, profile = extreme_3d_pro()
    ids = [f"stick{i}" for i in range(4)]
    pipe = Pipeline()
    for dev in ids:
        pipe.attach(dev, info, profile)
    calls = time_calls(pipe.process, make_batches(ids, info, n, AXES4, 3), warmup=min(500, n // 10))
    per = h.summary_us(calls)
    rate = saturation(pipe.process, make_batches(ids, info, n, AXES4, 4), len(AXES4))
    return {
        "per_batch": per,
        "saturation_samples_per_s": rate,
        "core_fraction_at_4x1kHz": FOUR_DEVICE_BATCH_RATE * per["mean_us"] / 1e6,
        "core_fraction_at_4x1kHz_from_saturation": FOUR_DEVICE_BATCH_RATE * 4 / rate,
    }


def input_read(n: int) -> dict[str, Any]:
    """`InputLoop.run_once` for one report already in a real pipe: poll + read + decode + cut."""
    from app.core.input.evdev_source import EvdevSource
    from app.core.input.loop import InputLoop

    info = h.bench_device_info()
    device = h.PipeInputDevice(info)
    got: list[InputBatch] = []
    loop = InputLoop(got.append, lambda event: None)
    loop.add_source(EvdevSource(device, info=info, device_id="bench"))
    loop.run_once(0.0)  # registers the source ("added")
    reports = [h.report_bytes(h.CENTRE + (i % 200) - 100) for i in range(n)]
    clock = time.perf_counter_ns
    out = []
    gc.disable()
    try:
        for data in reports:
            os.write(device.writer_fd, data)
            t0 = clock()
            loop.run_once(0.0)
            out.append(clock() - t0)
    finally:
        gc.enable()
        loop.close()
    if len(got) < n * 0.99:
        raise RuntimeError(f"input loop delivered {len(got)} of {n} reports")
    return h.summary_us(out)


def safety_and_send(n: int) -> dict[str, Any]:
    """`SafetyArbiter.filter(frame, link.submit)` with a real link to a loopback UDP socket."""
    from app.core.control.safety import SafetyArbiter, SafetyConfig
    from app.core.link import MavlinkLink, SendPolicy
    from app.core.types import SafetyState

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sink.setblocking(False)
    port = sink.getsockname()[1]

    class NoActions:
        def stop_sending(self) -> None:
            """Nothing to stop in this measurement."""

        def force_disarm(self) -> None:
            """No vehicle here."""

        def set_mode(self, name: str) -> None:
            """No vehicle here."""

        def park_motion(self) -> None:
            """No platform here."""

    # Rate cap far above the call rate: every submit is an immediate send on this thread.
    link = MavlinkLink(
        f"udpout:127.0.0.1:{port}", policy=SendPolicy(rate_cap_hz=1e7, keepalive_hz=0.0)
    )
    link.start()
    # No vehicle here to send a heartbeat: this measures the arbiter + link send path only.
    safety = SafetyArbiter(SafetyConfig(hold_s=0.0, require_vehicle=False), NoActions())
    frames = [
        ControlFrame(((i % 200) - 100) / 1000.0, 0.0, 0.0, 0.0, 0, time.monotonic_ns(), i + 1)
        for i in range(n)
    ]
    safety.filter(ControlFrame(0.0, 0.0, 0.0, 0.0, 0, 0, 0))
    safety.request_engage()
    if safety.state is not SafetyState.ENGAGED:
        raise RuntimeError(f"safety did not engage for the measurement: {safety.reason}")
    drained = 0

    def one(frame: ControlFrame) -> None:
        safety.filter(frame, link.submit)

    try:
        calls = time_calls(one, frames, warmup=min(200, n // 10))
        sent = link.stats().frames_sent
        while True:
            try:
                sink.recv(2048)
                drained += 1
            except BlockingIOError:
                break
    finally:
        link.close()
        sink.close()
    res = h.summary_us(calls)
    res["frames_sent"] = sent
    # The sink is drained only at the end (not to disturb the timing): past its socket buffer
    # the kernel drops datagrams, so this can be below frames_sent.
    res["datagrams_received"] = drained
    return res


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer samples (smoke test)")
    parser.add_argument("--json", type=Path, help="output file (default benchmarks/results/)")
    args = parser.parse_args(argv)
    n = 3000 if args.quick else 50_000
    started = time.monotonic()
    machine = h.machine_info()
    rows = pipeline_rows(n)
    four = four_devices(n)
    read = input_read(min(n, 20_000))
    send = safety_and_send(min(n, 20_000))
    worst = max(r["per_sample_p50_us"] for r in rows)
    data = {
        "benchmark": "pipeline",
        "quick": args.quick,
        "machine": machine,
        "wall_time_s": time.monotonic() - started,
        "samples_per_case": n,
        "pipeline": rows,
        "four_devices_4_axes": four,
        "input_read_per_report": read,
        "safety_and_send_per_frame": send,
        "targets": [
            {
                "target": "per axis sample p50, worst case above",
                "bound": f"< {TARGET_US:g} µs",
                "measured": worst,
                "met": worst < TARGET_US,
            },
            {
                "target": "four devices × 4 axes at 1 kHz: share of one core",
                "bound": "small fraction (< 0.25)",
                "measured": four["core_fraction_at_4x1kHz"],
                "met": four["core_fraction_at_4x1kHz"] < 0.25,
            },
        ],
    }
    path = h.write_json(data, args.json, "pipeline")
    table = [
        [
            r["case"],
            r["axes_per_batch"],
            h.fmt(r["per_batch"]["p50_us"], 2),
            h.fmt(r["per_batch"]["p99_us"], 2),
            h.fmt(r["per_sample_p50_us"], 2),
            h.fmt(r["per_sample_p99_us"], 2),
            f"{r['saturation_samples_per_s'] / 1000:.0f}k",
        ]
        for r in rows
    ]
    h.print_table(
        "Pipeline.process (µs)",
        ["profile", "axes", "batch p50", "batch p99", "sample p50", "sample p99", "saturation/s"],
        table,
    )
    print(
        f"\nfour devices × 4 axes: batch p50 {h.fmt(four['per_batch']['p50_us'], 2)} µs, "
        f"p99 {h.fmt(four['per_batch']['p99_us'], 2)} µs; at 4 × 1 kHz that is "
        f"{four['core_fraction_at_4x1kHz']:.1%} of one core "
        f"({four['core_fraction_at_4x1kHz_from_saturation']:.1%} from the tight-loop rate)"
    )
    print(
        f"input loop, one report from a pipe: p50 {h.fmt(read['p50_us'], 2)} µs, "
        f"p99 {h.fmt(read['p99_us'], 2)} µs"
    )
    print(
        f"safety + MAVLink encode + sendto per frame: p50 {h.fmt(send['p50_us'], 2)} µs, "
        f"p99 {h.fmt(send['p99_us'], 2)} µs ({send['frames_sent']} frames sent)"
    )
    verdict = {True: "met", False: "MISSED"}
    h.print_table(
        "Targets",
        ["target", "bound", "measured", "result"],
        [
            [t["target"], t["bound"], h.fmt(t["measured"]), verdict[t["met"]]]
            for t in data["targets"]
        ],
    )
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
