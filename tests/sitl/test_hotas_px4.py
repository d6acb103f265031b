"""Issue 22 against real PX4 SITL (SIH quad): what PX4 makes of MANUAL_CONTROL's aux1-aux6,
and a profile button mapped to `hold` switching it to AUTO.LOITER.

The X52 (tests/fixtures/saitek-x52-hotas.evemu's layout) is driven through the whole path:
an evdev device (the fake of tests/core/evdev_fakes.py) → its shipped profile (aux1 = ABS_RX,
aux2 = ABS_THROTTLE, aux3 = ABS_RY), plus a button → `hold` in the hold test → CockpitCore →
the tap (tests/sitl/autopilots.py) → PX4's GCS link. What PX4 shows is read on its own side: its
MANUAL_CONTROL stream (asked with MAV_CMD_SET_MESSAGE_INTERVAL on the observer link) and its
uORB topic `manual_control_setpoint` through PX4's own `listener` command. PX4 reports no
RC_CHANNELS at all without an RC receiver (`input_rc` is never published), so aux values are
not there (docs/sitl.md, "aux1-aux6 on PX4").
"""

from __future__ import annotations

import time

import pytest

from tests.sitl.autopilots import PX4, running, tapped, wait_until
from tests.sitl.hotas import ABS_RX, ABS_RY, ABS_Z, BTN_TRIGGER, X52, X52_PROFILE, wire_steady
from tests.sitl.hotas import x52_profile as _x52_profile

MAV_CMD_SET_MESSAGE_INTERVAL = 511
MANUAL_CONTROL_ID = 69
ARM_S = 60.0
CLIMB_S = 60.0
LANDED_S = 90.0


def hold_profile(tmp_path):
    """The shipped X52 profile with the trigger mapped to `hold`."""
    return _x52_profile(tmp_path, {"BTN_TRIGGER": {"action": "hold"}})


def sent_aux(tap, since: float) -> dict[str, int] | None:
    msgs = tap.messages("MANUAL_CONTROL", since)
    if not msgs:
        return None
    m = msgs[-1].msg
    return {f"aux{i}": getattr(m, f"aux{i}") for i in range(1, 7)} | {
        "enabled_extensions": m.enabled_extensions
    }


def test_px4_reports_the_aux_values_we_send_in_its_manual_control_and_uorb(pool, tmp_path):
    ap = pool.ready(PX4)
    obs = ap.observer
    with tapped(ap) as tap:
        x52 = X52(tap.url, X52_PROFILE).start()
        with running(tap=tap):
            try:
                x52.engage()
                t0 = time.monotonic()
                # aux1 (ABS_RX) to full, aux2 (the slider) at its low end, aux3 (ABS_RY) at 3/4.
                x52.move(ABS_RX, 255)
                x52.move(ABS_RY, 191)
                # 191 of 0..255 around 127.5, no dead zone, linear: 0.498. The filters settle.
                aux3 = round((191 - 127.5) / 127.5 * 1000)
                sent = wait_until(
                    lambda: (a := sent_aux(tap, t0)) and a["aux1"] == 1000
                    and a["aux3"] == aux3 and a,
                    10.0, lambda: f"aux1 1000, aux3 {aux3} on the wire ({sent_aux(tap, t0)})",
                )
                assert sent["aux2"] == -1000, sent
                # aux1-3 valid: enabled_extensions bits 2, 3, 4; aux4-6 not sent.
                assert sent["enabled_extensions"] == 0b11100, sent
                obs.send_command(MAV_CMD_SET_MESSAGE_INTERVAL, MANUAL_CONTROL_ID, 100_000)
                try:
                    echo = obs.wait(
                        lambda v: v.t_manual_control > t0
                        and v.manual_control.get("aux1") == 1000
                        and abs(v.manual_control.get("aux3", 0) - sent["aux3"]) <= 1
                        and v.manual_control,
                        15.0, "PX4's MANUAL_CONTROL with our aux1 and aux3",
                    )
                except AssertionError as exc:
                    raise AssertionError(
                        f"{exc}; its last MANUAL_CONTROL: {obs.snapshot().manual_control}"
                    ) from None
                assert echo["aux2"] == -1000
                assert (echo["aux4"], echo["aux5"], echo["aux6"]) == (0, 0, 0)
                # PX4's uORB topic as its modules see it: aux in -1..1.
                topic = ap.px4_listener("manual_control_setpoint")
                assert float(topic["aux1"]) == pytest.approx(1.0, abs=1e-3), topic
                assert float(topic["aux2"]) == pytest.approx(-1.0, abs=1e-3), topic
                assert float(topic["aux3"]) == pytest.approx(sent["aux3"] / 1000, abs=2e-3)
                assert topic["data_source"] != "0", topic  # MAVLink, not RC
                # Moved back: PX4's echo follows.
                t1 = time.monotonic()
                x52.move(ABS_RX, 0)
                obs.wait(
                    lambda v: v.t_manual_control > t1 and v.manual_control.get("aux1") == -1000,
                    15.0, "PX4's MANUAL_CONTROL with aux1 back at -1000",
                )
                print(f"PX4 MANUAL_CONTROL echo: {echo}; manual_control_setpoint: {topic}")
            finally:
                x52.stop()


# PX4 SIH losing its own simulated sensors in flight (seen once in CI, 0.3 s after the arm:
# "BARO #0 failed:  TIMEOUT!", then "Preflight Fail: No valid data from Baro 0 / Compass 0",
# "Failsafe activated", STABILIZED, "Switching to Hold is currently not available").
SIH_SENSORS_LOST = r"failed: +TIMEOUT|No valid data from"


def test_a_button_mapped_to_hold_switches_px4_to_auto_loiter(pool, tmp_path):
    """Flown again once, on a fresh PX4, only when PX4 itself said its simulated sensors
    stopped: such a flight says nothing of the hold button. Any other failure stands."""
    ap = pool.ready(PX4)
    t_start = time.monotonic()
    try:
        _hold_flight(ap, tmp_path)
    except AssertionError:
        said = ap.observer.text_since(t_start, SIH_SENSORS_LOST)
        if said is None:
            raise
        print(f"PX4 said {said!r} (its simulator, not our link): flying again on a fresh PX4")
        ap = pool.fresh(PX4)
        ap.wait_ready()
        _hold_flight(ap, tmp_path)


def _hold_flight(ap, tmp_path) -> None:
    obs = ap.observer
    loiter = ap.mode_number("AUTO.LOITER")
    with tapped(ap) as tap:
        x52 = X52(tap.url, hold_profile(tmp_path)).start()
        with running(tap=tap):
            try:
                x52.engage()
                core = x52.core
                obs.wait(lambda v: v.prearm_ok, 60.0, "PX4 ready to arm")
                result = core.arm()
                assert result.status != "refused", result
                obs.wait(lambda v: v.armed, ARM_S, "PX4 armed through the authority")
                # POSCTL: throttle above centre climbs; then centred, it holds the height.
                x52.move(ABS_Z, 230)
                # Heights from the local frame: PX4 SIH's relative_alt jumps by ~1.5 m now and
                # then in flight (VehicleView.local_alt_m); one such jump once passed "above 3 m"
                # at 1.7 m and once failed the hold below (4.76 -> 3.23 m in 3 s).
                obs.wait(lambda v: (v.local_alt_m or 0) > 3.0, CLIMB_S, "PX4 above 3 m")
                x52.move(ABS_Z, 128)
                # PX4 takes a stick change of more than COM_RC_STICK_OV (30 %) within its
                # window for the pilot taking over and leaves AUTO.LOITER at once ("Pilot took
                # over using sticks": measured when the hold came 0.2 s after the throttle
                # came back to centre): the throttle must have rested a moment first.
                wait_until(lambda: wire_steady(tap, 2.0), 15.0,
                           "the sticks unchanged on the wire for 2 s")
                assert obs.snapshot().custom_mode != loiter
                t_press = time.monotonic()
                x52.press(BTN_TRIGGER)
                obs.wait(
                    lambda v: v.custom_mode == loiter, 10.0, "PX4's heartbeat in AUTO.LOITER"
                )
                t_loiter = time.monotonic()
                asked = [m for m in tap.messages("COMMAND_LONG", t_press) if m.msg.command == 176]
                assert asked, "no DO_SET_MODE after the press"
                alt = obs.snapshot().local_alt_m
                # It holds there with our sticks unchanged (no "pilot took over").
                heights = []
                obs.wait(
                    lambda v: heights.append(v.local_alt_m) or v.t_heartbeat > t_loiter + 3.0,
                    10.0, "three more seconds heard",
                )
                v = obs.snapshot()
                assert v.custom_mode == loiter, f"left AUTO.LOITER: {v.texts[-4:]}"
                assert alt is not None and alt > 2.0, alt
                drift = max(abs(h - alt) for h in heights if h is not None)
                assert drift < 1.0, f"left its height by {drift:.2f} m: {heights[::10]}"
                print(f"hold pressed → AUTO.LOITER in {t_loiter - t_press:.2f} s at {alt:.2f} m "
                      f"(±{drift:.2f}); "
                      f"DO_SET_MODE sent {len(asked)}x; the vehicle said {tap.vehicle_said[-4:]}")
                core.land()
                obs.wait(lambda v: not v.armed, LANDED_S, "PX4 landed and disarmed itself")
            finally:
                x52.stop()


def test_hold_on_the_ground_disarmed_is_what_px4_answers(pool, tmp_path):
    """Before arming: the same button asks AUTO.LOITER; PX4's answer (ack and heartbeat) is
    said, whatever it is, and the authority lets the request out (it is not ours to refuse)."""
    ap = pool.ready(PX4)
    obs = ap.observer
    loiter = ap.mode_number("AUTO.LOITER")
    with tapped(ap) as tap:
        x52 = X52(tap.url, hold_profile(tmp_path)).start()
        with running(tap=tap):
            try:
                x52.engage()
                t_press = time.monotonic()
                x52.press(BTN_TRIGGER)
                tap.wait_sent(
                    lambda s: s.kind == "COMMAND_LONG" and s.msg.command == 176, 5.0,
                    "the DO_SET_MODE the button asked for", since=t_press,
                )
                said = wait_until(
                    lambda: [t for t in x52.results if "LOITER" in t.upper() or "hold" in t],
                    10.0, lambda: f"the answer to the hold request ({x52.results})",
                )
                v = obs.wait(
                    lambda v: v.t_heartbeat > t_press + 1.5 and v, 10.0, "heartbeats after it"
                )
                print(f"hold on the ground: {said}; heartbeat mode {v.custom_mode:#x}")
                assert v.custom_mode == loiter, (said, hex(v.custom_mode))
                assert not v.armed
            finally:
                x52.stop()
