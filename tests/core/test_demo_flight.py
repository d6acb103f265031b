"""The demo pilot flown on the vehicle's telemetry against the built-in vehicle's physics: a low
circuit (under 30 m, climb at most 3 m/s, descent at most 1.5 m/s, a gentle flare), throttle at
zero until the vehicle is armed, the same circuit whatever the vehicle's hover throttle
(issue 20 item 9)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from app.core.input import demo
from app.core.sim.model import SimParams, SimVehicleModel
from app.core.types import VehicleState

RATE = 125
TELEMETRY_HZ = 10  # GLOBAL_POSITION_INT from the built-in vehicle (PX4 / ArduCopter: faster)


@dataclass
class Sample:
    t: float
    armed: bool
    throttle: float
    alt: float
    climb: float
    phase: str


def fly(
    hover: float = 0.5,
    seconds: float = 80.0,
    arm_at: float | None = 3.0,
    disarm_at: float | None = None,
    telemetry_until: float = 1e9,
):
    """The pilot's pose each report goes to the model; the pilot sees the model only through a
    VehicleState refreshed at TELEMETRY_HZ (lagging, as over a link)."""
    model = SimVehicleModel(SimParams(hover_throttle=hover))
    seen = [VehicleState(link_up=True)]
    pilot = demo.DemoPilot(RATE, vehicle=lambda: seen[0])
    rows: list[Sample] = []
    arms = 0
    every = RATE // TELEMETRY_HZ
    for k in range(int(seconds * RATE)):
        t = k / RATE
        now = int(t * 1e9) + 1
        if k % every == 0 and t < telemetry_until:
            seen[0] = VehicleState(
                link_up=True,
                armed=model.armed,
                alt_m=-model.pos[2],
                vz=model.vel[2],
                climb=-model.vel[2],
                t_position_ns=now,
                t_heartbeat_ns=now,
            )
        pose = pilot.pose(k, now)
        if arm_at is not None and t >= arm_at and arms == 0:
            result, text = model.arm()
            assert result == 0, text  # accepted: the pilot's throttle was at zero
            arms += 1
        if disarm_at is not None and t >= disarm_at and model.armed:
            model.disarm(force=True)
        model.set_pilot_input(pose.pitch, pose.roll, pose.throttle, pose.rudder)
        model.step(1 / RATE)
        rows.append(
            Sample(t, model.armed, pose.throttle, -model.pos[2], -model.vel[2], pilot.phase)
        )
    return rows


@pytest.mark.parametrize("hover", [0.35, 0.5, 0.65])
def test_the_circuit_is_low_gentle_and_lands_whatever_the_hover_throttle(hover):
    rows = fly(hover)
    flown = [r for r in rows if r.armed]
    assert max(r.alt for r in rows) > 10.0  # it did fly a circuit
    assert max(r.alt for r in rows) < 30.0
    assert max(r.climb for r in rows) <= 3.0
    assert min(r.climb for r in rows) >= -1.5
    # The flare: the last metre down at a walking pace.
    last_metre = [r.climb for r in flown if r.alt < 1.0 and r.t > 40]
    assert last_metre and min(last_metre) > -0.8
    # Landed and disarmed by the vehicle (its land detector wants a closed throttle).
    landed = next(r for r in rows if r.t > 10 and not r.armed)
    assert landed.alt < 0.05 and landed.t < 75
    # It held the turns near cruise altitude.
    cruise = [r.alt for r in rows if 20.0 < r.t < 40.0]
    assert min(cruise) > 0.8 * demo.CRUISE_M and max(cruise) < 1.2 * demo.CRUISE_M


def test_throttle_is_zero_while_disarmed_before_and_after_the_flight():
    rows = fly(0.5, seconds=90.0)
    assert all(r.throttle == 0.0 for r in rows if not r.armed and r.t < 3.0)
    # After the vehicle disarmed itself on landing the pilot waits with the throttle closed
    # (nothing re-arms it here) and never takes off again.
    landed = next(r.t for r in rows if r.t > 10 and not r.armed)
    after = [r for r in rows if r.t > landed + 0.2]  # a telemetry period for it to see
    assert after and all(r.throttle == 0.0 and r.phase == "waiting" for r in after)
    assert max(r.alt for r in after) < 0.05


def test_never_armed_never_any_throttle():
    rows = fly(0.5, seconds=30.0, arm_at=None)
    assert all(r.throttle == 0.0 and r.phase == "waiting" for r in rows)


def test_disarmed_in_the_air_the_throttle_closes_at_once_and_the_next_arm_starts_over():
    rows = fly(0.5, seconds=40.0, disarm_at=25.0)
    after = [r for r in rows if r.t > 25.0 + 1.0 / TELEMETRY_HZ + 0.01]
    assert all(r.throttle == 0.0 for r in after)


def test_armed_late_the_circuit_starts_from_the_arm_not_mid_script():
    rows = fly(0.5, seconds=60.0, arm_at=30.0)
    assert all(r.throttle == 0.0 for r in rows if r.t < 30.0)
    # Half a circuit after the arm it is climbing or cruising, never cutting throttle up high.
    assert max(r.alt for r in rows if r.t < 45.0) > 5.0
    assert min(r.throttle for r in rows if 40.0 < r.t < 60.0 and r.alt > 2.0) > 0.3


def test_lost_telemetry_in_flight_holds_the_learned_hover():
    rows = fly(0.5, seconds=40.0, telemetry_until=25.0)
    at_loss = next(r for r in rows if r.t >= 25.0)
    assert at_loss.alt > 10.0
    blind = [r for r in rows if 26.5 < r.t < 40.0]
    assert all(abs(r.throttle - 0.5) < 0.03 for r in blind)  # the hover it learned, never cut
    assert all(-1.5 <= r.climb <= 3.0 for r in blind)
    assert min(r.alt for r in blind) > 5.0


def test_no_telemetry_on_the_ground_never_lifts_off():
    pilot = demo.DemoPilot(RATE, vehicle=lambda: VehicleState(link_up=True, armed=True))
    throttles = [pilot.pose(k, 1_000_000 + k * 8_000_000).throttle for k in range(20 * RATE)]
    assert max(throttles) <= demo.SPOOL_THROTTLE + 1e-9
    assert pilot.phase == "spool"


def test_without_a_vehicle_the_timed_script_is_flown_deterministically():
    a = demo.DemoPilot(RATE)
    b = demo.DemoPilot(RATE)
    poses = [a.pose(k, 0) for k in range(0, 60 * RATE, 50)]
    assert poses == [b.pose(k, 0) for k in range(0, 60 * RATE, 50)]
    assert a.phase == "scripted"
    assert max(p.throttle for p in poses) < 0.7


def test_through_the_engine_the_demo_waits_for_the_arm_then_takes_off():
    """The engine gives the demo pilot its link's VehicleState: engaged and disarmed, every
    frame has the throttle at zero; armed, the pilot spools up and the built-in vehicle climbs."""
    import threading
    import time

    from app.core.engine import CockpitCore, CoreConfig

    def wait_until(condition, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            time.sleep(0.01)
        return False

    core = CockpitCore(CoreConfig(sources=["demo"], auto_engage=True))
    started = time.monotonic()
    core.start()
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        assert wait_until(lambda: core.snapshot().safety_state.value == "ENGAGED", 10.0)
        seen = []
        # Engaged and disarmed past the script's take-off time (a timed script would have
        # opened the throttle by then).
        end = started + demo.LIFT_OFF_S + 2.0
        while time.monotonic() < end:
            frame = core.snapshot().frame
            if frame is not None:
                seen.append(frame.throttle)
            time.sleep(0.01)
        assert seen and max(seen) == 0.0 and not core.snapshot().vehicle.armed
        core.arm()
        assert wait_until(lambda: core.snapshot().vehicle.armed, 5.0)
        assert wait_until(lambda: core.snapshot().frame.throttle > 0.1, 5.0)
        assert wait_until(lambda: core.snapshot().vehicle.alt_m > 1.0, 15.0)
        assert core.snapshot().vehicle.alt_m < 30.0
    finally:
        stop.set()
        thread.join(timeout=5)
        core.stop()
