"""CPU cost of the headless control path: % of one core used by `motion-cockpit bridge`.

Issue 24's figures. Each scenario starts the real bridge as a subprocess, lets it settle, then
reads the process's user + system CPU time from /proc over a window:
- `rest`: `--source demo`, not engaged (the demo pilot moves, nothing is flown);
- `demo`: `--source demo --engage --arm` flying the demo circuit, built-in vehicle in-process;
- `demo_core_only`: the same, with the built-in vehicle in its own process (`sim-vehicle`), so
  the figure is the core's own threads (input loop, pipeline, safety, link);
- `held_file`: an evemu recording that deflects the stick and then holds it still (no events
  for the rest of the window), engaged: the "steady hand" of issue 24;
- `held_stream`: the same recording piped into `--source evemu:-` but centred and silent, the
  case that spun the input thread at 100 % of a core before issue 24 (a centred stream past its
  stale deadline re-polled with a zero timeout).

Targets (issue 24): held still <= 5 %, flying the demo <= 20 %, core only <= 10 % flying.
Run: python benchmarks/cpu.py [--quick] [--json PATH]. Nothing here tunes the app.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.core.engine import free_udp_port
from app.core.input import evemu
from benchmarks import _harness as h

TICK = os.sysconf("SC_CLK_TCK")
TARGETS = {"rest": 5.0, "demo": 20.0, "demo_core_only": 10.0, "held_file": 5.0, "held_stream": 5.0}


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (all its threads), in seconds."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def held_recording(path: Path, hold_s: float, value: int) -> None:
    """A stick recording: at rest, then roll to `value` at 0.5 s, then nothing until `hold_s`
    (a last event that repeats the held value, so the file does not end inside the window)."""
    info = h.bench_device_info()
    text = evemu.format_description(evemu.device_from_info(info), ["benchmark: held stick"])
    rows = [text]

    def report(t: float, x: int) -> None:
        stamp = f"{int(t)}.{int((t % 1) * 1e6):06d}"
        rows.append(f"E: {stamp} 0003 0000 {x:04d}\n")
        rows.append(f"E: {stamp} 0003 0001 {h.CENTRE:04d}\n")
        rows.append(f"E: {stamp} 0003 0005 0128\n")
        rows.append(f"E: {stamp} 0003 0006 0000\n")
        rows.append(f"E: {stamp} 0000 0000 0000\n")

    report(0.0, h.CENTRE)
    report(0.5, value)
    report(hold_s, value)
    path.write_text("".join(rows))


def measure(
    argv: list[str],
    settle_s: float,
    window_s: float,
    *,
    stdin: Any = None,
    env: dict[str, str] | None = None,
) -> dict[str, Any]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "bridge", "--quiet", *argv],
        stdin=stdin,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
    )
    try:
        time.sleep(settle_s)  # a benchmark measures a window of wall time; no event to wait on
        if proc.poll() is not None:
            raise RuntimeError(f"bridge ended early: {proc.stderr.read().decode()[-400:]}")
        c0, t0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(window_s)
        c1, t1 = cpu_seconds(proc.pid), time.monotonic()
        alive = proc.poll() is None
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return {
        "cpu_pct": round(100.0 * (c1 - c0) / (t1 - t0), 2),
        "window_s": round(t1 - t0, 2),
        "alive_through_window": alive,
    }


def run(quick: bool) -> dict[str, Any]:
    settle, window = (2.0, 3.0) if quick else (4.0, 20.0)
    hold = settle + window + 30.0
    results: dict[str, Any] = {}
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        tmpdir = Path(tmp)
        env["XDG_CONFIG_HOME"] = str(tmpdir / "config")
        env["XDG_DATA_HOME"] = str(tmpdir / "data")
        profile = h.write_profile(h.bench_profile(), tmpdir)
        rec = tmpdir / "held.evemu"
        held_recording(rec, hold, value=h.CENTRE + 300)
        centred = tmpdir / "centred.evemu"
        held_recording(centred, hold, value=h.CENTRE)
        duration = ["--duration", str(hold)]
        results["rest"] = measure(["--source", "demo", *duration], settle, window, env=env)
        results["demo"] = measure(
            ["--source", "demo", "--engage", "--arm", *duration], settle, window, env=env
        )
        port = free_udp_port()
        vehicle = subprocess.Popen(
            [sys.executable, "-m", "app", "sim-vehicle", "--mavlink", f"udpin:127.0.0.1:{port}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        try:
            results["demo_core_only"] = measure(
                [
                    "--source",
                    "demo",
                    "--engage",
                    "--arm",
                    "--mavlink",
                    f"udpout:127.0.0.1:{port}",
                    *duration,
                ],
                settle,
                window,
                env=env,
            )
            results["demo_core_only"]["vehicle"] = "sim-vehicle in its own process"
        finally:
            vehicle.terminate()
            vehicle.wait(10)
        results["held_file"] = measure(
            ["--source", f"evemu:{rec}", "--profile", str(profile), "--engage", *duration],
            settle,
            window,
            env=env,
        )
        read_end, write_end = os.pipe()
        try:
            data = centred.read_bytes()
            first_report = data.index(b"0000 0000 0000\n") + len(b"0000 0000 0000\n")
            os.write(write_end, data[:first_report])  # header and one report, then silence
            results["held_stream"] = measure(
                ["--source", "evemu:-", "--profile", str(profile), *duration],
                settle,
                window,
                stdin=read_end,
                env=env,
            )
        finally:
            os.close(read_end)
            os.close(write_end)
    for name, result in results.items():
        result["target_pct"] = TARGETS[name]
        result["met"] = result["cpu_pct"] <= TARGETS[name]
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short windows (the test suite)")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args()
    results = run(args.quick)
    print(f"{'scenario':<16} {'cpu % of a core':>16} {'target':>8}  met")
    for name, r in results.items():
        print(f"{name:<16} {r['cpu_pct']:>16.2f} {r['target_pct']:>8.1f}  {r['met']}")
    out = h.write_json(
        {"benchmark": "cpu", "machine": h.machine_info(), "quick": args.quick, "results": results},
        args.json,
        "cpu",
    )
    print(f"json: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
