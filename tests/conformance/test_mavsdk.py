"""MAVSDK (the `mavsdk` PyPI package, its native 4.x asyncio API) flies the built-in vehicle the
way its examples fly PX4 SITL: discover, wait until healthy, arm, take off, fly with the
ManualControl plugin in altitude and position control, land, disarm."""

from __future__ import annotations

import asyncio
import contextlib
import socket

import pytest

pytest.importorskip("mavsdk", reason="MAVSDK is not installed (pip install '.[test]')")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from app.core.sim.vehicle import ALTCTL, POSCTL, SimParams, SimVehicle

STEP_TIMEOUT_S = 15.0  # per step; the machine is shared and loaded


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


async def first(stream, predicate, what: str):
    """The first value of an async MAVSDK subscription that satisfies predicate."""

    async def scan():
        async for value in stream:
            if predicate(value):
                return value
        return None

    try:
        return await asyncio.wait_for(scan(), STEP_TIMEOUT_S)
    except TimeoutError:
        pytest.fail(f"MAVSDK: timed out waiting for {what}")


class Sticks:
    """Sends MANUAL_CONTROL through MAVSDK at 20 Hz, as a joystick app would."""

    def __init__(self, manual: ManualControlAsync) -> None:
        self.manual = manual
        self.x = self.y = self.r = 0.0
        self.z = 0.5  # centred throttle: hold altitude
        self._task: asyncio.Task | None = None

    async def _run(self) -> None:
        while True:
            await self.manual.set_manual_control_input(self.x, self.y, self.z, self.r)
            await asyncio.sleep(0.05)

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run())

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task


async def fly(vehicle: SimVehicle, port: int) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=STEP_TIMEOUT_S)
        assert system is not None, "MAVSDK discovered no autopilot"
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        manual = ManualControlAsync(system)

        await first(telemetry.subscribe_health_all_ok(), bool, "health_all_ok")
        # Armable once its start-up checks pass (SYS_STATUS's pre-arm bit), as PX4 reports it.
        health = await first(telemetry.subscribe_health(), lambda h: h.is_armable, "is_armable")
        assert health.is_global_position_ok and health.is_home_position_ok

        await action.arm()
        await first(telemetry.subscribe_armed(), bool, "armed")
        await action.takeoff()
        await first(telemetry.subscribe_in_air(), bool, "in air")
        hover = await first(
            telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.0, "2 m up"
        )
        await first(
            telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, "HOLD after takeoff"
        )

        sticks = Sticks(manual)
        sticks.start()  # the plugin wants input flowing before it switches mode
        await asyncio.sleep(0.5)
        await manual.start_altitude_control()
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.ALTCTL, "ALTCTL")
        assert vehicle.state().mode == ALTCTL
        sticks.z = 0.9  # climb
        higher = await first(
            telemetry.subscribe_position(),
            lambda p: p.relative_altitude_m > hover.relative_altitude_m + 1.5,
            "a climb in altitude control",
        )
        sticks.z = 0.5
        await manual.start_position_control()
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.POSCTL, "POSCTL")
        assert vehicle.state().mode == POSCTL
        sticks.x = 0.6  # forward: north at yaw 0
        await first(
            telemetry.subscribe_position(),
            lambda p: p.latitude_deg > higher.latitude_deg + 3e-5,  # about 3 m north
            "forward flight in position control",
        )
        assert vehicle.counters.manual_control > 20
        assert vehicle.counters.manual_control_ignored == 0  # MAVSDK's sysid 245 is welcome
        await sticks.stop()

        await action.land()
        await first(telemetry.subscribe_in_air(), lambda flying: not flying, "landed")
        await action.disarm()
        await first(telemetry.subscribe_armed(), lambda armed: not armed, "disarmed")
        assert not vehicle.state().armed


def test_mavsdk_discovers_arms_takes_off_flies_manual_control_lands_disarms():
    port = free_port()
    # A brisker landing and a longer COM_DISARM_LAND, so MAVSDK's own disarm is what ends it.
    # It starts in POSCTL, as PX4 does: armable without manual control until it has had some
    # (in STABILIZED PX4 wants MANUAL_CONTROL arriving first, which MAVSDK does not send).
    params = SimParams(land_speed=1.5, disarm_after_land_s=10.0, start_mode=POSCTL)
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", params=params).start()
    try:
        asyncio.run(asyncio.wait_for(fly(vehicle, port), 90.0))
    finally:
        vehicle.stop()
