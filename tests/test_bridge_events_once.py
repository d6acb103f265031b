"""`motion-cockpit bridge` tells each link loss and each device loss once.

The bridge prints the core's events on stdout ("bridge: link_lost: ..."); the core also logs
the same happenings as warnings, which reached stderr through Python's last-resort handler, so
a pilot watching the terminal read "link lost" and "input device lost" twice (and a device
loss a third time as "control device ... lost"). Here a real bridge flies the built-in vehicle
running in its own process: a recording ends (device lost), then the vehicle is frozen with
SIGSTOP (link lost), and every line the bridge wrote on both streams is counted."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

from app.core.engine import free_udp_port
from app.core.input import demo, evemu
from tests.test_bridge import REPO, bridge
from tests.test_bridge import LineReader as _LineReader

WAITING = "################################\n#      Waiting for events      #\n"


def _recording(path, seconds: float = 1.0) -> None:
    """A short recording of the demo stick held centred: it ends after `seconds`."""
    lines = [evemu.format_description(evemu.device_from_info(demo.DEMO_STICK)), WAITING]
    steps = int(seconds / 0.05)
    for i in range(steps):
        t = i * 0.05
        lines.append(f"E: {t:.6f} 0003 0000 0511\nE: {t:.6f} 0000 0000 0000\n")
    path.write_text("".join(lines))


class LineReader(_LineReader):
    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


def _sim_vehicle(port: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "app", "sim-vehicle", "--mavlink", f"udpin:127.0.0.1:{port}"],
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _said(lines: list[str], pattern: str) -> list[str]:
    """The lines (not the once-a-second status lines) that match `pattern`."""
    rx = re.compile(pattern, re.IGNORECASE)
    return [line for line in lines if not line.startswith("[") and rx.search(line)]


def test_a_lost_device_and_a_lost_link_are_each_told_once(tmp_path):
    rec = tmp_path / "rec.evemu"
    _recording(rec)
    port = free_udp_port()
    vehicle = _sim_vehicle(port)
    proc = None
    try:
        proc = bridge("--source", f"evemu:{rec}", "--mavlink", f"udpout:127.0.0.1:{port}")
        reader, errors = LineReader(proc.stdout), LineReader(proc.stderr)
        assert reader.wait_for(r"link_up", 30.0), "\n".join(reader.lines)
        assert reader.wait_for(r"device lost", 30.0), "\n".join(reader.lines)
        os.kill(vehicle.pid, signal.SIGSTOP)  # the vehicle falls silent, mid-flight as it were
        assert reader.wait_for(r"link.lost", 30.0), "\n".join(reader.lines)
        # Whatever else would tell the same losses is written by then (the same thread, just
        # before or after the event); give a late duplicate a generous moment to show anyway.
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0, "\n".join(errors.lines)
    finally:
        os.kill(vehicle.pid, signal.SIGCONT)
        vehicle.terminate()
        vehicle.wait(timeout=10)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
    for stream in (reader, errors):
        stream.join(10.0)  # both pipes read to their end
    everything = reader.lines + errors.lines
    link_lost = _said(everything, r"link.lost")
    assert len(link_lost) == 1, everything
    assert re.search(r"for \d+\.\d s", link_lost[0]), link_lost  # how long it was silent
    device_lost = _said(everything, r"evemu:rec\.evemu.*lost|lost.*evemu:rec\.evemu")
    assert len(device_lost) == 1, everything
    # The one line says which device and why: the recording's end.
    assert demo.DEMO_STICK.identity.name in device_lost[0], device_lost
    assert "recording ended" in device_lost[0], device_lost


def test_only_the_warnings_the_bridge_prints_as_events_are_left_out_and_only_while_it_prints():
    import logging

    from app.commands import bridge as bridge_command

    def record(name: str, msg: str, *args) -> logging.LogRecord:
        return logging.LogRecord(name, logging.WARNING, __file__, 1, msg, args, None)

    told = [
        record(
            "app.core.link.mavlink_link", "link lost: no message from system %d for %.1f s", 1, 1.5
        ),
        record("app.core.link.mavlink_link", "vehicle changed: %s", "system 1 -> 2"),
        record("app.core.input.loop", "input device lost: %s (%s): %s", "a", "b", "c"),
        record("app.core.control.safety", "control device %s %s (state %s)", "a", "lost", "x"),
        record("app.core.control.safety", "e-stop: vehicle disarmed (seen in its heartbeat)"),
    ]
    untold = [
        record("app.core.link.mavlink_link", "%s", "serial port gone"),
        record("app.core.input.loop", "hotplug check failed: %s", "EIO"),
        record("app.core.control.safety", "disengage (%s) ignored: e-stop latched", "x"),
    ]

    def passed(records: list[logging.LogRecord]) -> list[bool]:
        return [bool(logging.getLogger(r.name).filter(r)) for r in records]

    with bridge_command.events_told_once(printing=True):
        assert passed(told) == [False] * len(told)
        assert passed(untold) == [True] * len(untold)
    assert passed(told) == [True] * len(told)  # the bridge's filters go with it
    with bridge_command.events_told_once(printing=False):  # --quiet: the log is the only word
        assert passed(told) == [True] * len(told)
