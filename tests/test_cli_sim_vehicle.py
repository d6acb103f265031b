"""`motion-cockpit sim-vehicle` as a user runs it: a subprocess on a loopback port."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def run_cli(*args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "app", "sim-vehicle", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_sim_vehicle_command_serves_a_quadrotor_and_stops_on_time():
    port = free_port()
    proc = run_cli("--mavlink", f"udpin:127.0.0.1:{port}", "--duration", "3")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.2)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    beat = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)
    found = None
    try:
        deadline = time.monotonic() + 10
        while found is None and time.monotonic() < deadline:
            sock.sendto(beat.pack(mav), ("127.0.0.1", port))
            try:
                data = sock.recv(4096)
            except TimeoutError:
                continue
            for msg in mav.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    found = msg
        assert found is not None, "no heartbeat from the simulated vehicle"
        assert found.type == mavlink.MAV_TYPE_QUADROTOR
        assert found.autopilot == mavlink.MAV_AUTOPILOT_PX4
        out, err = proc.communicate(timeout=15)
    finally:
        sock.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f"udpout:127.0.0.1:{port}" in out  # tells the user how to connect
    assert "stopped" in out


def test_bad_connection_string_is_a_clear_error():
    proc = run_cli("--mavlink", "udpin:localhost")
    _out, err = proc.communicate(timeout=15)
    assert proc.returncode == 2
    assert "expected udpin:HOST:PORT" in err
    assert "Traceback" not in err


def test_udpout_vehicle_tells_the_client_to_listen_and_speaks_ardupilot_on_request():
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.2)
    port = listener.getsockname()[1]
    proc = run_cli(
        "--mavlink", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--duration", "3"
    )
    mav = mavlink.MAVLink(None)
    found = None
    try:
        deadline = time.monotonic() + 10
        while found is None and time.monotonic() < deadline:
            try:
                data = listener.recv(4096)
            except TimeoutError:
                continue
            for msg in mav.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    found = msg
        assert found is not None, "no heartbeat pushed to the listening client"
        assert found.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        out, err = proc.communicate(timeout=15)
    finally:
        listener.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f"connect with --mavlink udpin:127.0.0.1:{port}" in out  # not "udpout:" again
