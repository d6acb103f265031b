"""Two PX4 on one link (issue 18 / 19): both send their GCS link to 14550, as two vehicles
behind one ground-station port do; the bridge flies the one chosen with --target-system and
never sends a stick or a command to the other."""

from __future__ import annotations

import signal

from tests.sitl.autopilots import (
    PX4,
    Bridge,
    StickStream,
    running,
    tapped,
    target_of,
)

STICKS_AND_COMMANDS = (
    "MANUAL_CONTROL",
    "RC_CHANNELS_OVERRIDE",
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_MODE",
    "PARAM_SET",
)


def test_the_bridge_flies_the_target_system_and_never_the_other(pool):
    other = pool.fresh(PX4)  # -i 0: system 1, the one a bridge would stumble on first
    chosen = pool.second_px4()  # -i 1: system 2
    chosen.wait_ready()
    other.wait_ready()
    with tapped(other, chosen) as tap:
        bridge = Bridge(
            "--source", "evemu:-", "--mavlink", tap.url, "--target-system", "2",
            "--engage", "--arm", "--mode", "ALTCTL", stdin=True,
        )
        sticks = StickStream(bridge.proc.stdin)
        with running(bridge, tap=tap):
            chosen.observer.wait(lambda v: v.armed, 60.0, "system 2 armed by the bridge")
            sticks.set(throttle=0.85)
            chosen.observer.wait(lambda v: (v.alt_m or 0) > 3.0, 60.0, "system 2 above 3 m")
            sticks.set(throttle=0.6, roll=0.3)
            tap.wait_sent(
                lambda s: s.kind == "MANUAL_CONTROL" and s.msg.target == 2 and s.msg.y >= 250,
                5.0,
                "sticks for system 2",
            )
            bridge.wait_line(r"^\[.*sys 2 .*\(\+1 other heard, not flown\)", 5.0)
            bridge.signal(signal.SIGUSR1)
            chosen.observer.wait(lambda v: not v.armed, 3.0, "system 2 e-stopped")

            heard = {addr: sys_id for addr, sys_id in tap.vehicle_system.items()}
            assert sorted(heard.values()) == [1, 2], heard
            other_addr = next(addr for addr, sys_id in heard.items() if sys_id == 1)
            sent = tap.messages(STICKS_AND_COMMANDS)
            assert any(target_of(s.msg) == 2 for s in sent)
            addressed = [s for s in sent if target_of(s.msg) != 2]
            assert not addressed, f"{len(addressed)} addressed elsewhere: {addressed[0].msg}"
            delivered = [s for s in sent if s.to == other_addr]
            assert not delivered, f"{len(delivered)} sent to system 1's address: {delivered[0].msg}"
            v = other.observer.snapshot()
            assert not any(armed for _, armed in v.armed_changes), "system 1 was armed"
            assert abs(v.alt_m) < 0.5
