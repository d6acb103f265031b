"""`motion-cockpit bridge` flies the real PX4 and ArduCopter (issue 18): each scenario against
both autopilots, observed on the autopilot's own observer link and on a tap of the wire.

Tests run grouped by autopilot (the module-scoped `kind` fixture) and in file order, so one
running autopilot serves the next test whenever it was left landed, disarmed and ready.
"""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from tests.sitl.autopilots import (
    ARDUCOPTER,
    PX4,
    Bridge,
    StickStream,
    is_arm_request,
    is_force_disarm,
    running,
    sticks_centred,
    sticks_neutral,
    tapped,
    wait_until,
    wrap_deg,
)

# Altitude-hold modes for the stick-stream scenarios: throttle centred holds the height, so a
# failsafe's mid-stick throttle never drops the vehicle.
HOLD_MODE = {PX4: "ALTCTL", ARDUCOPTER: "ALT_HOLD"}
MODES = {PX4: ("ALTCTL", "POSCTL"), ARDUCOPTER: ("LOITER", "ALT_HOLD")}
ARM_S = 60.0  # bridge start → armed, on a ready vehicle (readiness waits, mode ack, 0.5 s sticks)
CLIMB_S = 60.0
LANDED_S = 90.0  # LAND from a few metres (PX4 0.7 m/s, ArduCopter 0.5 m/s), then auto-disarm
BTN_BASE = 0x126  # the Logitech profile's engage button
# The link-loss rule (docs/safety.md): lost after 1.5 s without any message from a vehicle that
# streams telemetry, 3.5 s from one that only sends heartbeats.
LINK_LOST_STREAMING_S = 1.5
LINK_LOST_HEARTBEAT_ONLY_S = 3.5
LINK_LOST_MARGIN_S = 0.75  # the bridge's 50 ms main loop and a loaded machine
TELEMETRY = {"ATTITUDE", "SYS_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD"}


def stick_bridge(tap, *extra: str) -> tuple[Bridge, StickStream]:
    bridge = Bridge("--source", "evemu:-", "--mavlink", tap.url, *extra, stdin=True)
    return bridge, StickStream(bridge.proc.stdin)


def take_off(ap, sticks: StickStream) -> None:
    """Armed by the bridge (--arm), then full climb to above 3 m."""
    obs = ap.observer
    obs.wait(lambda v: v.armed, ARM_S, f"{ap.label} armed by the bridge")
    sticks.set(throttle=0.85)
    obs.wait(lambda v: (v.alt_m or 0) > 3.0, CLIMB_S, f"{ap.label} above 3 m")


# ---------------------------------------------------------------------------------------------
def test_mode_names_are_accepted_and_shown_in_the_status_line(pool, kind):
    ap = pool.ready(kind)
    with tapped(ap) as tap:
        for mode in MODES[kind]:
            bridge = Bridge("--source", "demo", "--mavlink", tap.url, "--mode", mode)
            with running(bridge, tap=tap):
                t_ok, _ = bridge.wait_line(rf"mode {mode} accepted", 30.0)
                wanted = ap.mode_number(mode)
                ap.observer.wait(
                    lambda v, wanted=wanted: v.custom_mode == wanted, 10.0, f"heartbeat in {mode}"
                )
                bridge.wait_line(
                    rf"^\[.*\| sys {ap.system_id} {mode} (ARMED|disarmed)", 5.0, since=t_ok
                )
            assert bridge.proc.returncode == 0, bridge.tail()


def test_an_unknown_mode_fails_before_connecting_and_lists_the_modes(tmp_path):
    from app.core.engine import free_udp_port

    started = time.monotonic()
    bridge = Bridge(
        "--source",
        "demo",
        "--mavlink",
        f"udpin:127.0.0.1:{free_udp_port()}",
        "--mode",
        "SPORTY",
        "--connect-timeout",
        "30",
    )
    try:
        code = bridge.proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        code = None
    bridge.stop()
    assert code is not None, (
        "still running after 15 s, waiting for a vehicle: the mode name was not checked "
        f"before connecting\n{bridge.output()}"
    )
    assert code == 2, bridge.output()
    assert time.monotonic() - started < 15
    err = "\n".join(bridge.errors)
    assert "SPORTY" in err, bridge.output()
    for name in ("POSCTL", "ALTCTL", "LOITER", "ALT_HOLD"):
        assert name in err, bridge.output()


def test_device_loss_in_flight_centres_lands_and_is_not_rearmed(pool, kind):
    ap = pool.ready(kind)
    obs = ap.observer
    with tapped(ap) as tap:
        bridge, sticks = stick_bridge(tap, "--engage", "--arm", "--mode", HOLD_MODE[kind])
        with running(bridge, tap=tap):
            take_off(ap, sticks)
            sticks.set(throttle=0.5, roll=0.4, yaw=0.3)  # holding height, deflected
            tap.wait_sent(
                lambda s: s.kind == "MANUAL_CONTROL" and s.msg.y >= 300 and s.msg.r >= 150,
                5.0,
                "deflected sticks on the wire",
            )
            t_lost = sticks.close()  # the recording ends while deflected
            first = tap.wait_sent(
                lambda s: s.kind == "MANUAL_CONTROL" and sticks_centred(s.msg),
                2.0,
                "a centred MANUAL_CONTROL after the device loss",
                since=t_lost,
            )
            assert first.t - t_lost < 0.100, f"centred {1000 * (first.t - t_lost):.0f} ms after"
            later = [
                s for s in tap.messages("MANUAL_CONTROL", since=first.t)
                if not sticks_centred(s.msg)
            ]
            assert not later, f"deflected sticks after the failsafe: {later[0].msg}"
            obs.wait(lambda v: ap.in_land_mode(v.custom_mode), 10.0, "the land failsafe")
            obs.wait(lambda v: not v.armed, LANDED_S, "landed and disarmed by itself")
            t_disarmed = time.monotonic()
            # Not re-armed in the 10 s that follow: the heartbeat stays disarmed, and the
            # bridge asks nothing of the kind.
            wait_until(
                lambda: obs.snapshot().armed or time.monotonic() - t_disarmed >= 10.0,
                12.0,
                "10 s watched",
            )
            rearmed = [t for t, armed in obs.snapshot().armed_changes if armed and t > t_disarmed]
            assert not rearmed, "re-armed after the failsafe landing"
            arms = [s for s in tap.messages(("COMMAND_LONG", "COMMAND_INT"), t_lost)
                    if is_arm_request(s.msg)]
            assert not arms, f"arm requested after the device loss: {arms[0].msg}"
            assert obs.snapshot().alt_m < 1.0


@pytest.mark.parametrize("kind", [ARDUCOPTER], indirect=True)
def test_rc_override_flies_arducopter_with_our_pwm(pool, kind):
    ap = pool.ready(kind)
    obs = ap.observer
    with tapped(ap) as tap:
        bridge, sticks = stick_bridge(
            tap, "--protocol", "rc-override", "--engage", "--arm", "--mode", "ALT_HOLD"
        )
        with running(bridge, tap=tap):
            take_off(ap, sticks)
            sticks.set(throttle=0.6, roll=0.3)
            sticks.wait_settled()
            tap.wait_sent(
                lambda s: s.kind == "RC_CHANNELS_OVERRIDE" and s.msg.chan1_raw >= 1600,
                5.0,
                "RC override with roll deflected",
            )

            def ours() -> tuple[int, ...]:  # the newest override on the wire (filters settle)
                m = tap.messages("RC_CHANNELS_OVERRIDE")[-1].msg
                return (m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw)

            def shows_ours(v):
                return len(v.rc_channels) >= 4 and all(
                    abs(a - b) <= 2 for a, b in zip(v.rc_channels[:4], ours(), strict=True)
                )

            try:
                obs.wait(shows_ours, 5.0, "RC_CHANNELS showing our PWM")
            except AssertionError as exc:
                rc = obs.snapshot().rc_channels[:4]
                raise AssertionError(f"{exc}: ours {ours()}, the vehicle's {rc}") from None
            assert ours()[0] >= 1600 and ours()[2] > 1500  # rolled right, climbing throttle
            assert not tap.messages("MANUAL_CONTROL")
            sticks.close()  # land failsafe: leaves it landed and disarmed for the next test
            obs.wait(lambda v: not v.armed, LANDED_S, "landed and disarmed by itself")


def test_estop_in_the_air_disarms_within_2_s_and_no_stick_follows(pool, kind):
    ap = pool.ready(kind)
    obs = ap.observer
    with tapped(ap) as tap:
        bridge, sticks = stick_bridge(tap, "--engage", "--arm", "--mode", HOLD_MODE[kind])
        with running(bridge, tap=tap):
            take_off(ap, sticks)
            sticks.set(throttle=0.6, roll=0.3)
            tap.wait_sent(
                lambda s: s.kind == "MANUAL_CONTROL" and s.msg.y >= 250, 5.0, "roll on the wire"
            )
            t_signal = time.monotonic()
            bridge.signal(signal.SIGUSR1)
            obs.wait(lambda v: not v.armed, 2.0, "heartbeat disarmed within 2 s of SIGUSR1")
            force = tap.wait_sent(lambda s: is_force_disarm(s.msg), 1.0, "a force disarm",
                                  since=t_signal)
            after = [
                s for s in tap.messages("MANUAL_CONTROL", since=force.t)
                if not sticks_neutral(s.msg)
            ]
            assert not after, f"{len(after)} MANUAL_CONTROL with sticks after the e-stop"
            # It falls; let it come to rest so the next test may reuse it.
            obs.wait(lambda v: (v.alt_m or 0) < 0.5, 30.0, "on the ground")


def test_started_one_second_after_the_autopilot_arms_once_ready_climbs_and_turns(pool, kind):
    """`--source demo --engage --arm`, the issue's case, against both. The demo pilot holds the
    throttle at zero until the vehicle says armed, then flies its circuit on the vehicle's own
    telemetry. ArduCopter is ready only 20-40 s after start, past the bridge's default 30 s arm
    bound, so it is given the time with `--arm-timeout`."""
    ap = pool.fresh(kind)
    obs = ap.observer
    with tapped(ap) as tap:
        # One second after the autopilot's start (its first heartbeat may come later).
        wait_until(lambda: time.monotonic() >= ap.t_started + 1.0, 2.0, "1 s after start")
        extra = () if kind == PX4 else ("--arm-timeout", "150")
        bridge = Bridge("--source", "demo", "--mavlink", tap.url, "--engage", "--arm", *extra)
        with running(bridge, tap=tap):
            obs.wait(lambda v: v.armed, 45.0 if kind == PX4 else 150.0, f"{ap.label} armed")
            snap = obs.snapshot()
            heading0 = snap.heading_deg
            commands = tap.messages(("COMMAND_LONG", "COMMAND_INT"))
            arms = [s for s in commands if is_arm_request(s.msg)]
            assert arms, "armed, but the bridge sent no arm request"
            # The product waited for the vehicle's readiness: no arm before its pre-arm bit.
            assert snap.t_prearm_ok is not None
            assert arms[0].t >= snap.t_prearm_ok - 1.0, (
                f"arm sent {snap.t_prearm_ok - arms[0].t:.1f} s before the vehicle was ready"
            )
            obs.wait(lambda v: (v.alt_m or 0) > 3.0, CLIMB_S, "climbs above 3 m")
            obs.wait(
                lambda v: abs(wrap_deg(v.heading_deg - heading0)) >= 10.0, 60.0, "turns >= 10°"
            )
            armed = [t for t, is_armed in obs.snapshot().armed_changes if is_armed]
            assert len(armed) == 1, obs.snapshot().armed_changes


def test_autopilot_killed_while_engaged_link_lost_in_time_restart_not_flown(pool, kind):
    ap = pool.fresh(kind)
    with tapped(ap) as tap:
        bridge, sticks = stick_bridge(tap, "--engage")
        with running(bridge, tap=tap):
            bridge.wait_line(r"-> ENGAGED", 30.0)
            tap.wait_sent(lambda s: s.kind == "MANUAL_CONTROL", 5.0, "sticks on the wire")
            # What the vehicle sends the bridge decides the documented link-loss time:
            # telemetry streams (PX4 always; ArduCopter only when asked) or heartbeats only.
            wait_until(lambda: tap.vehicle_types.get("HEARTBEAT", 0) >= 2, 5.0, "2 heartbeats")
            kinds = set(tap.vehicle_types)
            streaming = bool(kinds & TELEMETRY)
            limit = LINK_LOST_STREAMING_S if streaming else LINK_LOST_HEARTBEAT_ONLY_S
            sticks.set(roll=0.3, throttle=0.3)  # the pilot holds the sticks through it all
            ap.kill()
            t_last = tap.last_vehicle_time()
            t_lost, _ = bridge.wait_line(r"link_lost", limit + 5.0, since=t_last)
            assert t_lost - t_last <= limit + LINK_LOST_MARGIN_S, (
                f"link lost {t_lost - t_last:.2f} s after the last message (documented {limit} s "
                f"for a vehicle sending {sorted(kinds)})"
            )
            # Restarted: same instance, same system id.
            ap.start()
            t_back = ap.t_first_heartbeat
            bridge.wait_line(r"link_up", 15.0, since=t_back - 2.0)
            t_watch = time.monotonic()
            wait_until(lambda: time.monotonic() - t_watch >= 5.0, 6.0, "5 s watched")
            flown = [
                s for s in tap.messages(("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"), t_back)
                if s.kind != "MANUAL_CONTROL" or not sticks_neutral(s.msg)
            ]
            assert not flown, f"{len(flown)} stick messages to the restarted vehicle: {flown[:1]}"
            assert not ap.observer.snapshot().armed
            # Engaged anew (the neutral check first): the sticks flow again.
            sticks.set(roll=0.0, throttle=0.0)
            sticks.wait_settled()
            t_engage = time.monotonic()
            sticks.press(BTN_BASE)
            bridge.wait_line(r"-> ENGAGED", 10.0, since=t_engage)
            sticks.set(roll=0.3)
            tap.wait_sent(
                lambda s: s.kind == "MANUAL_CONTROL" and s.msg.y >= 250,
                5.0,
                "sticks flow after engaging anew",
                since=t_engage,
            )
        pool.stop_all()  # a restarted autopilot is not left for another module

