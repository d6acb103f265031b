"""`motion-cockpit bridge` as a user runs it: a subprocess, real UDP on loopback."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega

from app.core.engine import free_udp_port
from app.core.sim.vehicle import SimVehicle
from tests.core.vehicle_double import VehicleDouble

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def bridge(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "app", "bridge", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


class LineReader:
    """Collects a subprocess's stdout lines on a thread so the test can wait for one."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if rx.search(line):
                    return line
            time.sleep(0.05)
        return None


def wait_until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.slow
def test_demo_flies_the_builtin_vehicle():
    proc = bridge("--source", "demo", "--engage", "--arm", "--duration", "14")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    status = [line for line in out.splitlines() if line.startswith("[")]
    assert len(status) >= 10  # one status line a second
    assert any("ENGAGED" in line and "ARMED" in line for line in status), out
    altitudes = [
        float(m.group(1)) for m in map(re.compile(r"alt\s+(-?[\d.]+) m").search, status) if m
    ]
    assert max(altitudes) > 2.0, out  # the demo pilot takes off
    assert re.search(r"p50 [\d.]+ ms p99 [\d.]+ ms", out)


def test_external_vehicle_estop_signals_and_clean_exit():
    port = free_udp_port()
    vehicle = SimVehicle(f"udpin:127.0.0.1:{port}").start()
    try:
        proc = bridge(
            "--source", "demo", "--mavlink", f"udpout:127.0.0.1:{port}", "--engage", "--arm"
        )
        reader = LineReader(proc.stdout)
        try:
            assert wait_until(lambda: vehicle.state().armed, 20.0), "\n".join(reader.lines)
            assert vehicle.counters.manual_control > 0
            assert vehicle.counters.last_sender == (255, 190)
            proc.send_signal(signal.SIGUSR1)
            assert wait_until(lambda: not vehicle.state().armed, 2.0)
            assert reader.wait_for(r"-> ESTOP", 3.0), "\n".join(reader.lines)
            proc.send_signal(signal.SIGUSR2)
            assert reader.wait_for(r"ESTOP -> DISENGAGED", 3.0), "\n".join(reader.lines)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=10) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        vehicle.stop()


def test_bad_argument_is_one_clear_line():
    proc = bridge("--rate-cap", "0")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode != 0
    assert "--rate-cap" in err and "from 0.1 to 1000 Hz" in err


def test_port_in_use_is_reported():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        proc = bridge("--source", "demo", "--mavlink", f"udpin:127.0.0.1:{port}")
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert str(port) in lines[0]


def test_udpin_port_shared_by_another_program_is_refused():
    # pymavlink (a second bridge, sim-vehicle, MAVProxy) binds udpin with SO_REUSEADDR, so the
    # operating system alone lets a second program in; the bridge must refuse it itself.
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        other.bind(("127.0.0.1", 0))
        port = other.getsockname()[1]
        proc = bridge(
            "--source", "demo", "--mavlink", f"udpin:127.0.0.1:{port}", "--connect-timeout", "3"
        )
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert f"port {port} is already in use by another program" in lines[0]


def test_signing_key_file_problems_are_one_line(tmp_path):
    missing = tmp_path / "nokey"
    proc = bridge("--mavlink", "udpout:127.0.0.1:14999", "--signing-key", str(missing))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "signing key file" in lines[0] and str(missing) in lines[0], err
    proc = bridge("--signing-key", str(missing))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "needs --mavlink" in err


def test_demo_asks_a_px4_vehicle_for_stabilized_before_arming():
    proc = bridge("--source", "demo", "--engage", "--arm", "--duration", "6")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    lines = out.splitlines()
    ask = next(
        (i for i, line in enumerate(lines) if "demo pilot flies a manual-throttle circuit" in line),
        None,
    )
    assert ask is not None and "asking the vehicle for STABILIZED" in lines[ask], out
    accepted = next((i for i, line in enumerate(lines) if "mode STABILIZED accepted" in line), None)
    arming = next((i for i, line in enumerate(lines) if "arming accepted" in line), None)
    assert accepted is not None and arming is not None, out
    assert ask < arming


class ArduPilotDouble(VehicleDouble):
    """An ArduCopter-like peer on loopback: heartbeats, acks every COMMAND_LONG (ACCEPTED, to
    the sender), arms when told, and records the commands in order."""

    def __init__(self) -> None:
        super().__init__(
            dialect=ardupilotmega,
            heartbeat_period=0.2,
            autopilot=ardupilotmega.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode=ardupilotmega.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status=ardupilotmega.MAV_STATE_STANDBY,
            answer=ArduPilotDouble._answer,
            poll_s=0.02,
        )

    @property
    def commands(self) -> list[tuple[int, float, float]]:
        return [(m.command, m.param1, m.param2) for m in self.of_type("COMMAND_LONG")]

    def _answer(self, msg) -> None:
        m = self.m
        if msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            # The next heartbeat shows it.
            if msg.param1 == 1.0:
                self.base_mode |= m.MAV_MODE_FLAG_SAFETY_ARMED
            else:
                self.base_mode &= ~m.MAV_MODE_FLAG_SAFETY_ARMED
        ack = self.mav.command_ack_encode(
            msg.command, m.MAV_RESULT_ACCEPTED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self.send(ack)


def test_demo_asks_an_ardupilot_vehicle_for_stabilize_before_arming():
    vehicle = ArduPilotDouble()
    try:
        proc = bridge(
            "--source",
            "demo",
            "--mavlink",
            f"udpout:127.0.0.1:{vehicle.port}",
            "--engage",
            "--arm",
            "--duration",
            "5",
        )
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert "asking the vehicle for STABILIZE" in out and "mode STABILIZE accepted" in out, out
        m = vehicle.m
        kinds = [c for c, _p1, _p2 in vehicle.commands]
        assert m.MAV_CMD_DO_SET_MODE in kinds and m.MAV_CMD_COMPONENT_ARM_DISARM in kinds, kinds
        mode_at = kinds.index(m.MAV_CMD_DO_SET_MODE)
        assert vehicle.commands[mode_at][2] == 0.0  # ArduCopter STABILIZE = custom mode 0
        assert mode_at < kinds.index(m.MAV_CMD_COMPONENT_ARM_DISARM)
    finally:
        vehicle.close()


def test_unreachable_vehicle_fails_after_timeout():
    port = free_udp_port()  # nobody listens there
    proc = bridge(
        "--source",
        "demo",
        "--mavlink",
        f"udpout:127.0.0.1:{port}",
        "--connect-timeout",
        "1.5",
        "--quiet",
    )
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 3
    assert "no heartbeat" in err and str(port) in err


def test_log_then_analyze_then_replay(tmp_path):
    proc = bridge(
        "--source", "demo", "--engage", "--duration", "4", "--log", str(tmp_path), "--quiet"
    )
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    logs = sorted(tmp_path.glob("session-*.csv"))
    assert len(logs) == 1, list(tmp_path.iterdir())
    assert logs[0].with_suffix(".json").exists()  # the metadata sidecar
    analyzed = subprocess.run(
        [sys.executable, "-m", "app", "analyze", str(logs[0]), "--json"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert analyzed.returncode == 0, analyzed.stderr
    import json

    result = json.loads(analyzed.stdout)
    assert result["frames"] > 100
    assert result["duration_s"] > 2.0
    # The logged raw values fly the built-in vehicle again through the current profiles.
    replay = bridge("--source", f"log:{logs[0]}", "--duration", "3")
    out, err = replay.communicate(timeout=60)
    assert replay.returncode == 0, err
    assert re.search(r"device log:.*profile .*: .*roll", out), out


# ---------------------------------------------------------------- issue 12: signals, no vehicle
def start_flying_bridge(*extra: str) -> tuple[subprocess.Popen, LineReader]:
    proc = bridge("--source", "demo", "--engage", "--arm", *extra)
    reader = LineReader(proc.stdout)
    assert reader.wait_for(r"-> ENGAGED", 30.0), "\n".join(reader.lines)
    return proc, reader


@pytest.mark.parametrize("burst", [200, 20_000])
def test_a_bouncing_estop_switch_is_one_estop_and_the_bridge_still_exits_0(burst):
    """Case 6: a burst of SIGUSR1 (a bouncing switch wired to `kill -USR1`) is one e-stop; the
    bridge keeps running (status lines go on), and SIGTERM still exits 0 — no deadlock, no
    RecursionError traceback."""
    proc, reader = start_flying_bridge()
    try:
        for _ in range(burst):
            os.kill(proc.pid, signal.SIGUSR1)
        assert reader.wait_for(r"-> ESTOP", 10.0), "\n".join(reader.lines)
        seen = len(reader.lines)
        # Alive after the burst: two fresh status lines.
        assert wait_until(
            lambda: sum(line.startswith("[") for line in reader.lines[seen:]) >= 2, 10.0
        ), "\n".join(reader.lines)
        assert reader.wait_for(r"ESTOP.*vehicle disarmed \(seen in its heartbeat\)", 10.0), (
            "\n".join(reader.lines)
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        err = proc.stderr.read()
        assert "Traceback" not in err and "RecursionError" not in err, err
        assert sum("-> ESTOP" in line for line in reader.lines) == 1, "\n".join(reader.lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigint_sigint_sigterm_in_quick_succession_exits_0():
    """Case 6: an impatient operator's Ctrl-C, Ctrl-C, then SIGTERM within 0.1 s — the last one
    may land while the bridge is already shutting down — still exit 0 (the old one: -15)."""
    proc, _reader = start_flying_bridge()
    try:
        for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM):
            proc.send_signal(sig)
            time.sleep(0.045)  # the spacing under test, not a synchronisation
        assert proc.wait(timeout=15) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_no_vehicle_heartbeat_no_stick_datagram():
    """Case 10: `--engage --arm` towards a port where nothing answers: nothing but our GCS
    heartbeat goes out (the old bridge engaged and streamed throttle for 10 s), exit 3."""
    from pymavlink.dialects.v20 import common as mav2

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        silent.settimeout(0.1)
        port = silent.getsockname()[1]
        proc = bridge(
            "--source", "demo", "--mavlink", f"udpout:127.0.0.1:{port}",
            "--engage", "--arm", "--connect-timeout", "3",
        )  # fmt: skip
        kinds: set[str] = set()
        parser = mav2.MAVLink(None)
        while proc.poll() is None:
            try:
                data = silent.recv(4096)
            except TimeoutError:
                continue
            kinds.update(msg.get_type() for msg in parser.parse_buffer(data) or [])
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 3, err
    assert "HEARTBEAT" in kinds, kinds
    assert "MANUAL_CONTROL" not in kinds and "COMMAND_LONG" not in kinds, kinds
    assert "ENGAGED" not in out.replace("DISENGAGED", "")


def test_status_line_shows_the_radio_budget_on_serial():
    from types import SimpleNamespace

    from app.commands.bridge import _status_line
    from app.core.control.safety import ControlStatus
    from app.core.link import LinkStats
    from app.core.types import SafetyState, VehicleState

    def line(stats):
        snap = SimpleNamespace(
            link=stats,
            vehicle=VehicleState(),
            frame=None,
            safety_reason="",
            safety_state=SafetyState.DISENGAGED,
            control=ControlStatus(),
        )
        return _status_line(SimpleNamespace(snapshot=lambda: snap), time.monotonic())

    serial = LinkStats(bytes_per_s=2206.0, budget_bytes_per_s=2880.0)
    assert "radio 2206/2880 B/s" in line(serial)
    assert "radio" not in line(LinkStats(bytes_per_s=1100.0))


@pytest.mark.parametrize(
    ("autopilot", "manual_mode"), [("px4", "STABILIZED"), ("ardupilot", "STABILIZE")]
)
def test_demo_asks_the_built_in_vehicle_for_its_manual_throttle_mode_before_arming(
    autopilot, manual_mode
):
    """Issue 14: with `--source demo` and no `--mode`, the bridge asks the vehicle (here the
    built-in one speaking as PX4, then as ArduPilot, started in PX4's default Position mode)
    for its manual-throttle mode before it arms, so the demo circuit climbs as designed."""
    from app.core.sim.vehicle import POSCTL, SimParams, SimVehicle

    vehicle = SimVehicle(
        "udpin:127.0.0.1:0", autopilot=autopilot, params=SimParams(start_mode=POSCTL)
    ).start()
    try:
        port = vehicle.address[1]
        proc = bridge(
            "--source", "demo", "--mavlink", f"udpout:127.0.0.1:{port}",
            "--engage", "--arm", "--duration", "10",
        )  # fmt: skip
        top = 0.0
        while proc.poll() is None:
            top = max(top, -vehicle.state().down)
            time.sleep(0.05)  # sampling the altitude, not synchronising
        out, err = proc.communicate(timeout=30)
    finally:
        vehicle.stop()
    assert proc.returncode == 0, err
    assert f"asking the vehicle for {manual_mode}" in out, out
    lines = out.splitlines()
    asked = next(i for i, line in enumerate(lines) if f"mode {manual_mode} accepted" in line)
    armed = next(i for i, line in enumerate(lines) if "arming accepted" in line)
    assert asked < armed, out
    assert vehicle.counters.modes_set[0] == manual_mode
    assert top > 2.0, f"the demo circuit climbed only {top:.1f} m"


def test_target_system_0_is_refused_in_one_line():
    proc = bridge("--target-system", "0", "--duration", "1")
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    last = err.strip().splitlines()[-1]  # argparse's usage, then the one line that says why
    assert "--target-system: 0 is out of range" in last and "1 to 255" in last, err


def test_status_line_names_the_system_id_and_only_the_target_is_flown():
    """Issue 19.1/19.2: --target-system picks the vehicle among those heard on one port; the
    status line names it and counts the other one."""
    port = free_udp_port()
    proc = bridge(
        "--source", "demo", "--engage", "--mavlink", f"udpin:127.0.0.1:{port}",
        "--target-system", "7", "--duration", "4",
    )  # fmt: skip
    reader = LineReader(proc.stdout)
    doubles = []
    try:
        assert reader.wait_for(r"^bridge: device demo:stick", 20.0), reader.lines
        doubles = [
            VehicleDouble(("127.0.0.1", port), system_id=sid, heartbeat_period=0.2)
            for sid in (1, 7)
        ]
        assert reader.wait_for(r"ENGAGED .*\| sys 7 .*\(\+1 other heard, not flown\)", 15.0), (
            reader.lines
        )
        proc.wait(timeout=30)
        assert proc.returncode == 0
        one, seven = doubles
        assert seven.of_type("MANUAL_CONTROL") and one.of_type("MANUAL_CONTROL") == []
        assert all(msg.target == 7 for msg in seven.of_type("MANUAL_CONTROL"))
    finally:
        if proc.poll() is None:
            proc.kill()
        for double in doubles:
            double.close()
