"""Issue 22 against real ArduCopter SITL: a profile button mapped to `mode LOITER` and one
mapped to `land` change the vehicle's mode, as its own HEARTBEAT custom_mode shows, in a real
flight: the X52 (fake evdev, shipped profile + the two buttons) through CockpitCore and the tap
to ArduCopter's SERIAL0.

LOITER needs a position: the test waits on the vehicle's own reports — GPS_RAW_INT with a 3D fix
and EKF_STATUS_REPORT saying it has an absolute horizontal position, then SYS_STATUS's pre-arm
bit — never on sleeps. (Disarmed, ArduCopter ignores the mode's checks — `set_mode` lets any
mode in while the motors are off — so LOITER is asked on the ground and flown: armed in
LOITER, climbed, then LAND, and it disarms itself on the ground.)
"""

from __future__ import annotations

import time

from tests.sitl.autopilots import ARDUCOPTER, running, tapped, wait_until
from tests.sitl.hotas import ABS_Z, BTN_THUMB, BTN_TRIGGER, X52, wire_steady, x52_profile

GPS_FIX_3D = 3
EKF_POS_HORIZ_ABS = 16  # EKF_STATUS_FLAGS: absolute horizontal position
ARM_S = 60.0
CLIMB_S = 60.0
LANDED_S = 120.0  # LAND from 3 m at 0.5 m/s, then ArduCopter's landing detection and disarm


def test_buttons_for_mode_loiter_and_land_change_the_arducopter_mode_in_flight(pool, tmp_path):
    ap = pool.ready(ARDUCOPTER)
    obs = ap.observer
    loiter, land = ap.mode_number("LOITER"), ap.mode_number("LAND")
    profile = x52_profile(
        tmp_path,
        {"BTN_TRIGGER": {"action": "mode", "mode": "LOITER"}, "BTN_THUMB": {"action": "land"}},
    )
    obs.wait(
        lambda v: v.gps_fix >= GPS_FIX_3D and v.ekf_flags & EKF_POS_HORIZ_ABS and v.prearm_ok,
        120.0,
        "ArduCopter with a 3D GPS fix, an EKF absolute position and its pre-arm bit",
    )
    with tapped(ap) as tap:
        x52 = X52(tap.url, profile).start()
        with running(tap=tap):
            try:
                x52.engage()
                core = x52.core
                before = obs.snapshot().custom_mode
                assert before != loiter
                t_press = time.monotonic()
                x52.press(BTN_TRIGGER)
                obs.wait(lambda v: v.custom_mode == loiter, 10.0, "the heartbeat in LOITER")
                t_loiter = time.monotonic()
                wait_until(
                    lambda: any("LOITER" in r and "accepted" in r for r in x52.results), 5.0,
                    lambda: f"the answer said ({x52.results})",
                )
                # Armed in LOITER through the authority (throttle at zero), then up.
                result = core.arm()
                assert result.status != "refused", result
                obs.wait(lambda v: v.armed, ARM_S, "ArduCopter armed through the authority")
                x52.move(ABS_Z, 230)
                obs.wait(lambda v: (v.alt_m or 0) > 3.0, CLIMB_S, "ArduCopter above 3 m")
                x52.move(ABS_Z, 128)  # centred: LOITER holds the height
                assert obs.snapshot().custom_mode == loiter
                wait_until(lambda: wire_steady(tap, 1.0), 15.0, "the sticks at rest on the wire")
                t_land = time.monotonic()
                x52.press(BTN_THUMB)
                obs.wait(lambda v: v.custom_mode == land, 10.0, "the heartbeat in LAND")
                t_landing = time.monotonic()
                obs.wait(lambda v: not v.armed, LANDED_S, "ArduCopter landed and disarmed")
                v = obs.snapshot()
                assert abs(v.alt_m or 0) < 1.0
                print(
                    f"ArduCopter: mode {before} -> LOITER {t_loiter - t_press:.2f} s after the "
                    f"press; LAND {t_landing - t_land:.2f} s after its press; disarmed "
                    f"{time.monotonic() - t_landing:.1f} s later; results {x52.results}"
                )
            finally:
                x52.stop()
