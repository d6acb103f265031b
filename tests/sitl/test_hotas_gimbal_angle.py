"""Gimbal angle mode (issue 22) against real ArduCopter SITL with its servo gimbal
(`run-arducopter -g`: MNT1_TYPE 1, pitch -90..+20° by default): the X52's rotary as
gimbal_pitch in a profile with `"gimbal_mode": "angle"` sends GIMBAL_MANAGER_SET_PITCHYAW angles,
and the mount goes to them, as its own GIMBAL_DEVICE_ATTITUDE_STATUS shows (asked with
MAV_CMD_SET_MESSAGE_INTERVAL on an observer link). Instance 2 (ours), its own process with -g;
always stopped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

import pytest
from pymavlink import mavutil

from app.core.processing.profiles import load_profile, profile_to_dict
from app.core.sim.gimbal import pitch_yaw_from_quaternion
from tests.sitl.autopilots import ARDUCOPTER_INSTANCE, SITL_DIR, wait_until
from tests.sitl.hotas import ABS_RX, X52, X52_PROFILE

INSTANCE = ARDUCOPTER_INSTANCE
GCS_PORT = 14550 + 10 * INSTANCE
OBSERVER_PORT = 14700 + INSTANCE


class MountWatch:
    """The observer link: GIMBAL_DEVICE_ATTITUDE_STATUS at 10 Hz, its pitch kept."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{OBSERVER_PORT}", source_system=250, dialect="ardupilotmega"
        )
        self.pitch: float | None = None
        self.t_pitch = 0.0
        self._stop = threading.Event()
        self._asked = 0.0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT" and self.pitch is None:
                if time.monotonic() - self._asked > 1.0:
                    self._asked = time.monotonic()
                    self.conn.mav.command_long_send(
                        INSTANCE + 1, 1, 511, 0, 285, 100_000, 0, 0, 0, 0, 0
                    )
            elif msg.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS":
                self.pitch = pitch_yaw_from_quaternion(msg.q)[0]
                self.t_pitch = time.monotonic()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2)
        self.conn.close()


@pytest.fixture
def arducopter_gimbal(tmp_path):
    proc = subprocess.Popen(
        [str(SITL_DIR / "run-arducopter"), "-I", str(INSTANCE), "-w", str(tmp_path / "ac"), "-g",
         "--", "--serial1", f"udpclient:127.0.0.1:{OBSERVER_PORT}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    try:
        yield proc
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        except ProcessLookupError:
            pass


def test_a_rotary_in_angle_mode_points_the_arducopter_servo_mount(arducopter_gimbal, tmp_path):
    doc = profile_to_dict(load_profile(X52_PROFILE))
    doc["axes"]["ABS_RX"]["role"] = "gimbal_pitch"
    del doc["button_axes"]["gimbal_pitch"]
    doc["rc_channels"].pop("aux1", None)
    doc.update(gimbal_mode="angle", gimbal_pitch_deg=[-80, 0])
    path = tmp_path / "x52-angle.json"
    path.write_text(json.dumps(doc))
    watch = MountWatch()
    x52 = X52(f"udpin:127.0.0.1:{GCS_PORT}", path)
    x52.start()
    try:
        x52.engage()
        wait_until(lambda: watch.pitch is not None, 60.0, "GIMBAL_DEVICE_ATTITUDE_STATUS")
        for target_raw, angle in ((255, 0.0), (0, -80.0), (128, -40.0)):
            x52.move(ABS_RX, target_raw)
            t0 = time.monotonic()
            wait_until(
                lambda angle=angle, t0=t0: watch.t_pitch > t0 and abs(watch.pitch - angle) < 3.0,
                20.0,
                lambda angle=angle: f"the mount at {angle}° (now {watch.pitch})",
            )
            print(f"rotary {target_raw}: mount at {watch.pitch:.1f}° "
                  f"({time.monotonic() - t0:.2f} s)")
    finally:
        x52.stop()
        watch.close()
