"""`motion-cockpit calibrate` driven like a pilot at a terminal: the device is a live evemu
stream into a FIFO (what `evemu-record | ...` gives), the answers go to its stdin."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from app.core.input import evemu
from app.core.input.demo import DEMO_PEDALS
from app.core.processing.profiles import load_profile
from app.core.types import EV_ABS, EV_SYN, SYN_REPORT

TREE = Path(__file__).resolve().parents[1]
ABS_X, ABS_Y, ABS_RUDDER = 0, 1, 7


class Pilot:
    def __init__(self, proc: subprocess.Popen, fifo: Path) -> None:
        self.proc = proc
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        self.fp = open(fifo, "w")  # noqa: SIM115 - blocks until the command opens it
        self.rec = evemu.EvemuWriter(self.fp, evemu.device_from_info(DEMO_PEDALS))
        self.fp.flush()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float = 15.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines):
                return
            time.sleep(0.02)
        raise AssertionError(f"no {text!r} in:\n" + "\n".join(self.lines))

    def move(self, **axes: int) -> None:
        codes = {"x": ABS_X, "y": ABS_Y, "rudder": ABS_RUDDER}
        t = time.monotonic_ns()
        for name, value in axes.items():
            self.rec.write_event(t, EV_ABS, codes[name], value)
        self.rec.write_event(t, EV_SYN, SYN_REPORT, 0)
        self.fp.flush()
        time.sleep(0.01)

    def enter(self) -> None:
        self.proc.stdin.write("\n")
        self.proc.stdin.flush()


def test_pedals_calibrated_alone_in_the_terminal(tmp_path):
    fifo = tmp_path / "pedals.evemu"
    os.mkfifo(fifo)
    out = tmp_path / "pedals.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "app",
            "calibrate",
            f"evemu:{fifo}",
            "-o",
            str(out),
            "--rest",
            "0.5",
            "--name",
            "My pedals",
        ],
        cwd=TREE,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        pilot = Pilot(proc, fifo)
        pilot.move(rudder=509, x=0, y=0)  # where the pedals are when the stream starts
        pilot.wait_for("1. Move every axis")
        for v in (509, 200, 30, 5, 300, 700, 1000, 1018, 509):  # rudder stop to stop
            pilot.move(rudder=v)
        for v in (0, 400, 900, 1010, 500, 0):  # both toe brakes
            pilot.move(x=v, y=v)
        time.sleep(0.3)
        pilot.enter()
        pilot.wait_for("2. Let go")
        pilot.enter()
        for v in (508, 510, 509, 511, 509):  # a little noise at rest
            pilot.move(rudder=v)
        steps = [
            ("RIGHT rudder pedal", {"rudder": 1000}, {"rudder": 509}),
            ("LEFT toe brake", {"x": 1000}, {"x": 0}),
            ("RIGHT toe brake", {"y": 1000}, {"y": 0}),
        ]
        for prompt, press, release in steps:
            pilot.wait_for(prompt)
            pilot.move(**press)
            pilot.wait_for("Let go, then press Enter", timeout=10)
            pilot.move(**release)
            pilot.lines.clear()
            pilot.enter()
        pilot.wait_for("Saved")
        pilot.fp.close()
        assert proc.wait(timeout=10) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    profile = load_profile(out)
    assert profile.name == "My pedals"
    assert "1209:0003" in profile.match.usb
    roles = {code: cfg.role for code, cfg in profile.axes.items()}
    assert roles[ABS_RUDDER] == "yaw"
    assert roles[ABS_X] == "toe_brake_left" and roles[ABS_Y] == "toe_brake_right"
    rudder = profile.axes[ABS_RUDDER].calibration
    assert (rudder.min, rudder.max) == (5, 1018)  # the captured range, not the device's
    assert abs(rudder.centre - 509) <= 2
    assert not profile.axes[ABS_RUDDER].invert


def test_bad_source_is_one_clear_line():
    proc = subprocess.run(
        [sys.executable, "-m", "app", "calibrate", "evemu:/nonexistent/rec.evemu"],
        cwd=TREE,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "/nonexistent/rec.evemu" in proc.stderr
