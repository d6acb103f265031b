"""What the GUI costs: refresh time, whole-app CPU with 1 kHz input, peak memory, start-up time.

- demo: the real main window (offscreen Qt) on its default core flying the scripted demo pilot
  (stick, throttle, pedals) against the built-in simulated vehicle, engaged and armed, so every
  instrument, the plot, the device list, the vehicle and link panels change each frame. The
  window's own 60 Hz timer calls a wrapper that times its `refresh()` plus the repaint it causes.
- 1 kHz input: the same window on a core reading a benchmark stick that a writer process moves at
  1 kHz (real `struct input_event` records through a pipe), sending to a vehicle process, so the
  CPU figure is this process's alone: `resource.getrusage(RUSAGE_SELF)` over the run ÷ wall time
  (all threads: GUI, input, link), and the GUI thread's own share (`time.thread_time`).
- peak RSS: `ru_maxrss` of this process after both runs, and of the start-up child.
- start-up: `python -m app --demo --screenshot FILE --quit-after 0` as a child process with a
  throw-away settings file and XDG dirs: wall time to exit (first frame rendered and saved), its
  peak RSS, and the app's own "window up in" figure.

Run: python benchmarks/gui.py [--quick] [--json PATH].
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np

from benchmarks import _harness as h

REFRESH_BUDGET_MS = 1000.0 / 60.0
# Runs argv[1:], prints its output, then one JSON line: wall time and the child's peak RSS.
_LAUNCHER = """
import json, os, resource, subprocess, sys, time
t0 = time.monotonic()
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True)
wall = time.monotonic() - t0
sys.stdout.write(proc.stdout)
sys.stderr.write(proc.stderr)
usage = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"wall_s": wall, "maxrss_kb": usage.ru_maxrss}))
sys.exit(proc.returncode)
"""
DEFAULT_POLICY = {"send_mode": "on-change", "rate_cap_hz": 250.0, "keepalive_hz": 50.0}


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measure_window(session: h.WindowSession, seconds: float) -> dict[str, Any]:
    """Run the Qt event loop for `seconds`; refresh times, refresh rate, CPU shares, the
    frame-time histogram and the intervals between the 60 Hz ticks."""
    session.refresh_ns.clear()
    session.frames.clear()
    count0 = session.window.refresh_count
    cpu0, gui0, t0 = _cpu_s(), time.thread_time(), time.monotonic()
    session.run_until(lambda: time.monotonic() - t0 >= seconds)
    wall = time.monotonic() - t0
    cpu, gui = _cpu_s() - cpu0, time.thread_time() - gui0
    refreshes = session.window.refresh_count - count0
    times = np.asarray(session.refresh_ns, dtype=np.float64) / 1e6
    frames = np.asarray(session.frames, dtype=np.float64).reshape(-1, 3)
    python_ms = frames[:, 1] / 1e6
    ticks_ms = np.diff(frames[:, 0]) / 1e6 if frames.shape[0] > 1 else np.empty(0)

    def stats(a: np.ndarray) -> dict[str, float | None]:
        return {
            "p50": float(np.percentile(a, 50)) if a.size else None,
            "p99": float(np.percentile(a, 99)) if a.size else None,
            "max": float(a.max()) if a.size else None,
            "mean": float(a.mean()) if a.size else None,
        }

    return {
        "seconds": wall,
        "refreshes": refreshes,
        "refresh_hz": refreshes / wall,
        "refresh_ms": stats(times),
        "refresh_python_ms": stats(python_ms),
        "frames_over_16_7_ms": int((times > REFRESH_BUDGET_MS).sum()),
        "frames_over_8_ms": int((times > 8.0).sum()),
        "histogram": h.frame_histogram(times),
        # time from one tick's start to the next: a frame shown late shows here too (work
        # between frames: other timers, queued signals, the input thread holding the GIL)
        "tick_interval_ms": stats(ticks_ms),
        "tick_intervals_over_25_ms": int((ticks_ms > 25.0).sum()),
        "process_cpu_pct": 100.0 * cpu / wall,
        "gui_thread_cpu_pct": 100.0 * gui / wall,
        "gui_thread_cpu_ms_per_refresh": 1000.0 * gui / refreshes if refreshes else None,
        "loadavg": list(os.getloadavg()),
    }


def _traced(session: h.WindowSession, seconds: float, trace: bool) -> dict[str, Any]:
    """measure_window, with a FrameTrace on (its own overhead is in these figures)."""
    if not trace:
        return measure_window(session, seconds)
    tracer = h.FrameTrace(session)
    tracer.wrap_refresh_sections()
    tracer.start()
    try:
        result = measure_window(session, seconds)
    finally:
        tracer.stop()
    result["trace"] = tracer.summary(REFRESH_BUDGET_MS)
    return result


def demo_run(seconds: float, trace: bool = False) -> dict[str, Any]:
    from app.core.types import SafetyState

    session = h.WindowSession(None, None, DEFAULT_POLICY, timed=True, demo=True)
    try:
        t_end = time.monotonic() + 10.0
        session.run_until(
            lambda: session.core.safety.state is SafetyState.ENGAGED or time.monotonic() > t_end
        )
        engaged = session.core.safety.state is SafetyState.ENGAGED
        result = _traced(session, seconds, trace)
        snap = session.core.snapshot()
        result.update(
            engaged=engaged,
            vehicle_armed=snap.vehicle.armed,
            devices=len(snap.devices),
            frames_sent=snap.link.frames_sent if snap.link else 0,
        )
    finally:
        session.close()
    return result


def input_1khz_run(seconds: float, trace: bool = False) -> dict[str, Any]:
    vehicle = h.UdpVehicle()
    try:
        with tempfile.TemporaryDirectory(prefix="mc-bench-") as tmp:
            profile_path = h.write_profile(h.bench_profile(), Path(tmp))
            session = h.WindowSession(vehicle.url, profile_path, DEFAULT_POLICY, timed=True)
            try:
                session.engage()
                plan = {
                    "start": h.CENTRE,
                    "segments": [
                        {
                            "kind": "ramp",
                            "rate_hz": 1000,
                            "step": 1,
                            "duration_s": seconds + 2.0,
                            "lo": 12,
                            "hi": 1011,
                        }
                    ],
                }
                assert session.device is not None
                writer = h.EventWriter(session.device, plan)
                t_warm = time.monotonic() + 0.5
                session.run_until(lambda: time.monotonic() >= t_warm)
                result = _traced(session, seconds, trace)
                stats = session.core.link.stats()
                writes = writer.wait()
                result.update(
                    reports_written=int(writes.shape[0]),
                    frames_sent=stats.frames_sent,
                    app_read_to_send_p99_ms=stats.latency_p99_ms,
                )
            finally:
                session.close()
    finally:
        datagrams = vehicle.stop()
    result["datagrams_received"] = int(datagrams.shape[0])
    return result


def startup(runs: int) -> dict[str, Any]:
    """`python -m app --demo --screenshot FILE --quit-after 0` in a clean environment."""
    walls, ups, rss = [], [], []
    for i in range(runs):
        with tempfile.TemporaryDirectory(prefix="mc-bench-start-") as tmp:
            env = {
                **os.environ,
                "QT_QPA_PLATFORM": "offscreen",
                "XDG_CONFIG_HOME": str(Path(tmp) / "config"),
                "XDG_DATA_HOME": str(Path(tmp) / "data"),
            }
            shot = Path(tmp) / f"first-frame-{i}.png"
            cmd = [
                sys.executable,
                "-m",
                "app",
                "--demo",
                "--screenshot",
                str(shot),
                "--quit-after",
                "0",
                "--settings",
                str(Path(tmp) / "settings.json"),
            ]
            # Through a small launcher: a child forked from this (large) process would inherit
            # its peak RSS in ru_maxrss; the launcher's own child starts from a small one.
            proc = subprocess.run(
                [sys.executable, "-c", _LAUNCHER, *cmd],
                cwd=h.REPO,
                env=env,
                capture_output=True,
                text=True,
                timeout=120,
            )
            err = proc.stderr
            lines = proc.stdout.splitlines()
            if proc.returncode != 0 or not shot.is_file() or not lines:
                raise RuntimeError(
                    f"start-up run failed (exit {proc.returncode}): {' '.join(cmd)}\n{err.strip()}"
                )
            launched = json.loads(lines[-1])
            out = "\n".join(lines[:-1])
            rss.append(launched["maxrss_kb"] / 1024.0)
            match = re.search(r"window up in ([0-9.]+) s", out)
            walls.append(launched["wall_s"])
            ups.append(float(match.group(1)) if match else None)
    return {
        "command": "python -m app --demo --screenshot FILE --quit-after 0",
        "runs": runs,
        "wall_to_exit_s": walls,
        "wall_to_exit_s_median": float(np.median(walls)),
        "app_window_up_s": ups,
        "peak_rss_mb": rss,
    }


def _proc_cpu_s(pid: int | str, tid: int | str | None = None) -> float | None:
    """utime + stime of a process (or one of its threads) from /proc, in seconds."""
    path = f"/proc/{pid}/stat" if tid is None else f"/proc/{pid}/task/{tid}/stat"
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_child(scenario: str, seconds: float, size: tuple[int, int], xvfb_pid: int) -> dict:
    """In a child on the X server (QT_QPA_PLATFORM=xcb): the window as the app runs it (its
    own 60 Hz timer and refresh, nothing timed) at `size`; % of a core of the whole process,
    of its GUI (main) thread and of the X server over `seconds`.

    demo: flying the scripted demo pilot against the built-in vehicle, engaged and armed.
    idle: no device, the built-in vehicle on the ground, disengaged: nothing moves."""
    from app.core.types import SafetyState

    session = h.WindowSession(None, None, DEFAULT_POLICY, demo=scenario == "demo", size=size)
    try:
        if scenario == "demo":
            t_end = time.monotonic() + 10.0
            session.run_until(
                lambda: session.core.safety.state is SafetyState.ENGAGED or time.monotonic() > t_end
            )
            # the demo script holds its sticks for its first seconds: measure it flying
            t_fly = time.monotonic() + 6.0
        else:
            t_fly = time.monotonic() + 2.0  # settle: first layout, first telemetry
        session.run_until(lambda: time.monotonic() >= t_fly)
        engaged = session.core.safety.state is SafetyState.ENGAGED
        pid = os.getpid()
        count0 = session.window.refresh_count
        x0 = _proc_cpu_s(xvfb_pid)
        cpu0, gui0, t0 = _cpu_s(), _proc_cpu_s(pid, pid), time.monotonic()
        session.run_until(lambda: time.monotonic() - t0 >= seconds)
        wall = time.monotonic() - t0
        cpu, gui, x1 = _cpu_s() - cpu0, _proc_cpu_s(pid, pid), _proc_cpu_s(xvfb_pid)
        refreshes = session.window.refresh_count - count0
        geometry = session.window.geometry()
    finally:
        session.close()
    return {
        "scenario": scenario,
        "seconds": wall,
        "window_size": [geometry.width(), geometry.height()],
        "engaged": engaged,
        "refresh_calls_hz": refreshes / wall,
        "process_cpu_pct": 100.0 * cpu / wall,
        "gui_thread_cpu_pct": (
            100.0 * (gui - gui0) / wall if gui is not None and gui0 is not None else None
        ),
        "other_threads_cpu_pct": (
            100.0 * (cpu - (gui - gui0)) / wall if gui is not None and gui0 is not None else None
        ),
        "x_server_cpu_pct": (
            100.0 * (x1 - x0) / wall if x0 is not None and x1 is not None else None
        ),
        "loadavg": list(os.getloadavg()),
    }


def _free_display() -> int:
    for n in range(90, 200):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return n
    raise RuntimeError("no free X display number in :90..:199")


def xvfb_cpu(scenarios: list[str], seconds: float, size: tuple[int, int]) -> dict[str, Any]:
    """Starts its own Xvfb at `size`, runs cpu_child for each scenario in a child process on
    it, stops it. {"error": why} when there is no Xvfb."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        return {"error": "Xvfb not found (apt-get install xvfb): X-server CPU runs skipped"}
    display = _free_display()
    server = subprocess.Popen(
        [xvfb, f":{display}", "-screen", "0", f"{size[0]}x{size[1]}x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    results: dict[str, Any] = {"size": list(size), "x_server": "Xvfb"}
    try:
        deadline = time.monotonic() + 10.0
        while not Path(f"/tmp/.X11-unix/X{display}").exists():
            if server.poll() is not None or time.monotonic() > deadline:
                return {"error": f"Xvfb :{display} did not start (exit {server.poll()})"}
            time.sleep(0.05)
        env = {**os.environ, "DISPLAY": f":{display}", "QT_QPA_PLATFORM": "xcb"}
        with tempfile.TemporaryDirectory(prefix="mc-bench-xvfb-") as tmp:
            for scenario in scenarios:
                out = Path(tmp) / f"{scenario}.json"
                cmd = [
                    sys.executable,
                    str(Path(__file__).resolve()),
                    "--child-cpu",
                    scenario,
                    "--seconds",
                    str(seconds),
                    "--size",
                    f"{size[0]}x{size[1]}",
                    "--xvfb-pid",
                    str(server.pid),
                    "--json",
                    str(out),
                ]
                proc = subprocess.run(
                    cmd, cwd=h.REPO, env=env, capture_output=True, text=True, timeout=seconds + 90
                )
                if proc.returncode != 0 or not out.is_file():
                    results[scenario] = {
                        "error": f"exit {proc.returncode}: {proc.stderr.strip()[-2000:]}"
                    }
                else:
                    results[scenario] = json.loads(out.read_text())
    finally:
        server.terminate()
        try:
            server.wait(timeout=5)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    return results


def _size(text: str) -> tuple[int, int]:
    try:
        w, hgt = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give WIDTHxHEIGHT, e.g. 1920x1080") from None
    return w, hgt


RUNS = ("demo", "1khz", "trace", "xvfb", "startup")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    parser.add_argument("--json", type=Path, help="output file (default benchmarks/results/)")
    parser.add_argument(
        "--switch-interval",
        type=float,
        metavar="S",
        help="GIL switch interval in seconds (default: what motion-cockpit sets)",
    )
    parser.add_argument(
        "--seconds", type=float, help="length of each timed run (default 60; --quick 1.5)"
    )
    parser.add_argument(
        "--trace-seconds", type=float, help="length of each traced run (default 15)"
    )
    parser.add_argument(
        "--only",
        help=f"comma-separated runs to do, of {','.join(RUNS)} (default: all)",
    )
    parser.add_argument(
        "--size", type=_size, default=(1920, 1080), help="X-server runs' screen and window"
    )
    parser.add_argument("--child-cpu", choices=("demo", "idle"), help=argparse.SUPPRESS)
    parser.add_argument("--xvfb-pid", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    switch_s = h.use_app_switch_interval(args.switch_interval)
    seconds = args.seconds if args.seconds else (1.5 if args.quick else 60.0)
    if args.child_cpu:
        result = cpu_child(args.child_cpu, seconds, args.size, args.xvfb_pid)
        args.json.write_text(json.dumps(result) + "\n", encoding="utf-8")
        return 0
    runs = set(RUNS) if not args.only else {r.strip() for r in args.only.split(",")}
    unknown = runs - set(RUNS)
    if unknown:
        parser.error(f"--only: unknown run(s) {', '.join(sorted(unknown))}; choose {RUNS}")
    trace_s = args.trace_seconds if args.trace_seconds else (1.5 if args.quick else 15.0)
    xvfb_s = seconds if args.seconds or args.quick else 30.0
    started = time.monotonic()
    machine = h.machine_info()
    if "trace" in runs or "xvfb" in runs:
        # hookable notify; untraced runs leave its hook unset (one Python call per event)
        h.tracing_application(["motion-cockpit-benchmark"])
    demo = demo_run(seconds) if "demo" in runs else None
    fast = input_1khz_run(seconds) if "1khz" in runs else None
    trace = (
        {"demo": demo_run(trace_s, trace=True), "input_1khz": input_1khz_run(trace_s, trace=True)}
        if "trace" in runs
        else None
    )
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    xvfb = xvfb_cpu(["demo", "idle"], xvfb_s, args.size) if "xvfb" in runs else None
    start = startup(1 if args.quick else 3) if "startup" in runs else None
    targets = []
    for name, r in (("demo", demo), ("1 kHz stick", fast)):
        if r is None:
            continue
        targets += [
            {
                "target": f"refresh + paint p99, {name}",
                "bound": "<= 8 ms (issue 23)",
                "measured": r["refresh_ms"]["p99"],
                "met": r["refresh_ms"]["p99"] is not None and r["refresh_ms"]["p99"] <= 8.0,
            },
            {
                "target": f"frames over {REFRESH_BUDGET_MS:.1f} ms, {name}",
                "bound": "0 (issue 23)",
                "measured": r["frames_over_16_7_ms"],
                "met": r["frames_over_16_7_ms"] == 0,
            },
        ]
    if xvfb is not None and "error" not in xvfb:
        for scenario, bound in (("demo", 15.0), ("idle", 3.0)):
            r = xvfb.get(scenario, {})
            pct = r.get("process_cpu_pct")
            targets.append(
                {
                    "target": f"window process CPU, {scenario}, {xvfb['size'][0]}x"
                    f"{xvfb['size'][1]} on Xvfb",
                    "bound": f"<= {bound:g} % of a core (issue 23)",
                    "measured": pct,
                    "met": pct is not None and pct <= bound,
                }
            )
    data = {
        "benchmark": "gui",
        "quick": args.quick,
        "machine": machine,
        "wall_time_s": time.monotonic() - started,
        "switch_interval_s": switch_s,
        "runs": sorted(runs),
        "demo": demo,
        "input_1khz": fast,
        "trace": trace,
        "xvfb": xvfb,
        "peak_rss_mb_this_process": rss_mb,
        "startup": start,
        "targets": targets,
    }
    path = h.write_json(data, args.json, "gui")
    rows = []
    for name, r in (("demo (3 devices, sim vehicle)", demo), ("1 kHz stick, UDP vehicle", fast)):
        if r is None:
            continue
        rows.append(
            [
                name,
                h.fmt(r["refresh_hz"], 1),
                h.fmt(r["refresh_ms"]["p50"], 2),
                h.fmt(r["refresh_ms"]["p99"], 2),
                h.fmt(r["refresh_ms"]["max"], 2),
                r["frames_over_16_7_ms"],
                h.fmt(r["tick_interval_ms"]["max"], 1),
                h.fmt(r["gui_thread_cpu_pct"], 1),
                h.fmt(r["process_cpu_pct"], 1),
                " ".join(f"{x:.2f}" for x in r["loadavg"]),
            ]
        )
    if rows:
        h.print_table(
            f"GUI refresh (window's refresh() + repaint) and CPU, {seconds:g} s each",
            [
                "run",
                "refresh Hz",
                "p50 ms",
                "p99 ms",
                "max ms",
                ">16.7",
                "max tick gap ms",
                "GUI thread %",
                "process %",
                "load",
            ],
            rows,
        )
    for name, r in (("demo", demo), ("1 kHz stick", fast)):
        if r is not None:
            bins = ", ".join(
                f"{b['from_ms']:g}-{'' if b['to_ms'] is None else format(b['to_ms'], 'g')}: "
                f"{b['count']}"
                for b in r["histogram"]
                if b["count"]
            )
            print(f"frame-time histogram, {name} (ms: frames): {bins}")
    if trace is not None:
        for name, r in trace.items():
            t = r["trace"]
            print(
                f"\ntrace, {name} ({t['frames']} frames, {t['over_budget']} over "
                f"{REFRESH_BUDGET_MS:.1f} ms, gc pauses {t['gc']['pauses']}, layout requests "
                f"a frame {h.fmt(t['layout_requests_per_frame'], 2)}):"
            )
            ranked = sorted(t["sections"].items(), key=lambda kv: -kv[1]["mean_ms"])
            for key, v in ranked[:14]:
                print(
                    f"  {key:48s} mean {v['mean_ms']:.3f}  p99 {v['p99_ms']:.3f}  "
                    f"max {v['max_ms']:.2f} ms"
                )
            for f in t["worst_frames"][:3]:
                print("  worst:", json.dumps(f))
            for e in t["slow_events_between_frames"][:3]:
                print("  between frames:", json.dumps(e))
    if xvfb is not None:
        if "error" in xvfb:
            print(f"\nX-server CPU: {xvfb['error']}")
        else:
            for scenario in ("demo", "idle"):
                r = xvfb.get(scenario, {})
                if "error" in r:
                    print(f"\nXvfb {scenario}: {r['error']}")
                    continue
                print(
                    f"\nXvfb {xvfb['size'][0]}x{xvfb['size'][1]} {scenario}: window process "
                    f"{h.fmt(r['process_cpu_pct'], 1)} % (GUI thread "
                    f"{h.fmt(r['gui_thread_cpu_pct'], 1)} %, other threads "
                    f"{h.fmt(r['other_threads_cpu_pct'], 1)} %), X server "
                    f"{h.fmt(r['x_server_cpu_pct'], 1)} %, load "
                    f"{' '.join(f'{x:.2f}' for x in r['loadavg'])}"
                )
    print(f"\npeak RSS of this process: {rss_mb:.0f} MB")
    if start is not None:
        print(
            f"start-up ({start['command']}): median {start['wall_to_exit_s_median']:.2f} s to "
            f"exit after the first frame; app says window up in {start['app_window_up_s']} s; "
            f"peak RSS {', '.join(f'{x:.0f}' for x in start['peak_rss_mb'])} MB"
        )
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
