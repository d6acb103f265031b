"""MAVProxy (the `MAVProxy` PyPI package, run headless) as a router between the built-in
vehicle, `motion-cockpit bridge` and a second ground station, as docs/sitl.md sets it up:

    vehicle --udpout--> mavproxy --master=udpin  --out=udpout--> bridge (udpin)
                                                 --out=udpout--> second GCS (pymavlink socket)

The bridge flies through it, the e-stop (SIGUSR1) disarms through it, and the second GCS's own
commands and acks confuse neither."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conformance_peer import RawGcs, free_udp_port, of_type
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.sim.vehicle import SimVehicle

pytest.importorskip("MAVProxy", reason="MAVProxy is not installed (pip install '.[test]')")

REPO = Path(__file__).resolve().parents[2]
SECOND_GCS = (250, 190)


class Lines:
    """A subprocess's stdout lines, collected on a thread (so its pipe never fills)."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        return "\n".join(self.lines)


def start(cmd: list[str], cwd: Path) -> tuple[subprocess.Popen, Lines]:
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    return proc, Lines(proc.stdout)


def end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def acks_to(messages, who: tuple[int, int]):
    return [
        m for m in of_type(messages, "COMMAND_ACK") if (m.target_system, m.target_component) == who
    ]


def test_bridge_flies_and_estops_through_mavproxy_beside_a_second_gcs(tmp_path):
    to_mavproxy, to_bridge, to_second = free_udp_port(), free_udp_port(), free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{to_mavproxy}").start()
    second = RawGcs(bind_port=to_second, system_id=SECOND_GCS[0], component_id=SECOND_GCS[1])
    router, router_out = start(
        [
            sys.executable,
            "-m",
            "MAVProxy.mavproxy",
            f"--master=udpin:127.0.0.1:{to_mavproxy}",
            f"--out=udpout:127.0.0.1:{to_bridge}",
            f"--out=udpout:127.0.0.1:{to_second}",
            "--daemon",
            "--non-interactive",
            "--no-state",
        ],
        tmp_path,
    )
    bridge = None
    try:
        # The router is up when the vehicle's heartbeat reaches the second GCS through it.
        second.collect(20.0, until=lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1)
        assert second.target is not None, "nothing came through MAVProxy:\n" + router_out.text()
        second.heartbeat()

        bridge, bridge_out = start(
            [
                sys.executable,
                "-m",
                "app",
                "bridge",
                "--source",
                "demo",
                "--mavlink",
                f"udpin:127.0.0.1:{to_bridge}",
                "--engage",
                "--arm",
            ],
            REPO,
        )
        # The bridge flies through the router: the demo pilot's throttle lifts the vehicle.
        second.collect(30.0, until=lambda _m: vehicle.state().altitude > 1.0)
        state = vehicle.state()
        assert state.armed and state.altitude > 1.0, bridge_out.text()
        assert vehicle.counters.last_sender == (255, 190)  # the bridge's MANUAL_CONTROL

        # The second GCS's own commands get their own acks, and change nothing for the bridge.
        second.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # plain disarm in the air
        second.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        mine: list = []

        def both_answered(msg) -> bool:
            mine.extend(acks_to([msg], SECOND_GCS))
            return len(mine) >= 2

        got = second.collect(10.0, until=both_answered)
        got += second.collect(1.0, until=lambda m: m.get_type() == "AUTOPILOT_VERSION")
        results = {m.command: m.result for m in mine}
        assert results == {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: mavlink.MAV_RESULT_DENIED,
            mavlink.MAV_CMD_REQUEST_MESSAGE: mavlink.MAV_RESULT_ACCEPTED,
        }
        assert of_type(got, "AUTOPILOT_VERSION")
        assert vehicle.state().armed

        # E-stop through the router while the second GCS keeps sending its denied disarm.
        bridge.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + 5.0
        while vehicle.state().armed and time.monotonic() < deadline:
            second.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            second.collect(0.2)
        assert not vehicle.state().armed, bridge_out.text()
        assert acks_to(second.received, SECOND_GCS)  # it still gets answers to itself

        # The bridge took no one else's ack for its own: every result it reported is its own.
        bridge.send_signal(signal.SIGTERM)
        assert bridge.wait(timeout=15) == 0, bridge_out.text()
        text = bridge_out.text()
        assert re.search(r"-> ESTOP", text), text
        results = [line for line in text.splitlines() if "command_result" in line]
        assert not [line for line in results if "denied" in line.lower()], results
    finally:
        if bridge is not None:
            end(bridge)
        end(router)
        second.close()
        vehicle.stop()
    assert vehicle.counters.ftp_requests >= 1  # MAVProxy tried MAVFTP, got its NAK, moved on
    assert "Received" in router_out.text() and "parameters" in router_out.text()
