"""Built-in simulated vehicle: a small PX4-style quadcopter behind a real MAVLink 2 endpoint.

`SimVehicleModel` is the physics and flight logic, pure and deterministic (`step(dt)`): rigid
body with mass, thrust from throttle, quadratic drag, an attitude controller with a tilt limit,
yaw rate from the yaw stick, gravity and ground contact; modes STABILIZED (manual), ALTCTL
(altitude hold) and LAND (AUTO.LAND); arming rules, its own manual-control-loss failsafe and
auto-disarm after landing. `SimVehicle` puts it on its own socket and thread (system 1,
component 1, MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4) and answers what GCS tools ask at connect.

It must never: share state with the GCS side other than through MAVLink datagrams; block its
caller in `start()` / `stop()` for more than a moment; import Qt.
"""

from __future__ import annotations

import contextlib
import logging
import math
import select
import struct
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from app.core.link import FORCE_DISARM_MAGIC, open_mavlink2, reset_parser

log = logging.getLogger(__name__)

STABILIZED = "STABILIZED"
ALTCTL = "ALTCTL"
LAND = "LAND"
SIM_MODES = (STABILIZED, ALTCTL, LAND)
_PX4_NAME = {STABILIZED: "STABILIZED", ALTCTL: "ALTCTL", LAND: "AUTO.LAND"}
_GRAVITY = 9.80665
_MAX_SUBSTEP_S = 0.004


@dataclass(frozen=True, slots=True)
class SimParams:
    mass_kg: float = 1.5
    hover_throttle: float = 0.5  # thrust = weight at this throttle (STABILIZED)
    drag_coeff: float = 0.08  # N per (m/s)², quadratic
    tilt_max_deg: float = 35.0
    yaw_rate_max_deg: float = 150.0
    attitude_wn: float = 12.0  # rad/s, attitude loop natural frequency
    attitude_zeta: float = 0.8
    yaw_tau_s: float = 0.15
    motor_tau_s: float = 0.04
    climb_rate_max: float = 3.0  # m/s, ALTCTL full stick
    land_speed: float = 0.7  # m/s
    arm_throttle_max: float = 0.05
    rc_loss_s: float = 1.0  # COM_RC_LOSS_T
    disarm_after_land_s: float = 2.0  # COM_DISARM_LAND
    disarm_preflight_s: float = 10.0  # COM_DISARM_PRFLT
    home_lat: float = 47.397742  # PX4 SITL default home
    home_lon: float = 8.545594
    home_alt_m: float = 488.0
    battery_full_v: float = 16.8
    battery_empty_v: float = 13.6
    battery_minutes: float = 15.0  # at hover


@dataclass(frozen=True, slots=True)
class SimState:
    """One snapshot of the model. NED position / velocity in metres, m/s; angles in radians."""

    t_s: float
    north: float
    east: float
    down: float
    vn: float
    ve: float
    vd: float
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    armed: bool
    mode: str
    landed: bool
    thrust_n: float
    throttle_out: float
    accel_body: tuple[float, float, float]
    battery_v: float
    battery_pct: int

    @property
    def altitude(self) -> float:
        return 0.0 - self.down  # never "-0.0"


@dataclass(slots=True)
class PilotInput:
    pitch: float = 0.0  # MANUAL_CONTROL x / 1000: forward = nose down
    roll: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0
    t_s: float | None = None  # model time of the last input; None = never


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _wrap_pi(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class SimVehicleModel:
    """Multicopter physics and flight logic; time only moves in `step(dt)`. Deterministic."""

    def __init__(self, params: SimParams | None = None) -> None:
        self.p = params or SimParams()
        self.t = 0.0
        self.pos = [0.0, 0.0, 0.0]  # north, east, down
        self.vel = [0.0, 0.0, 0.0]
        self.att = [0.0, 0.0, 0.0]  # roll, pitch, yaw
        self.rates = [0.0, 0.0, 0.0]
        self.armed = False
        self.mode = STABILIZED
        self.landed = True
        self.thrust = 0.0
        self.accel_body = (0.0, 0.0, -_GRAVITY)
        self.pilot = PilotInput()
        self.energy_used = 0.0  # fraction of the battery
        self._landed_for = 0.0
        self._has_flown = False
        self._hold_down = 0.0  # ALTCTL target (NED down)
        self._messages: list[tuple[int, str]] = []

    # ------------------------------------------------------------------ inputs
    def set_pilot_input(self, pitch: float, roll: float, throttle: float, yaw: float) -> None:
        """Sticks: pitch, roll, yaw in [-1, 1] (forward, right, clockwise), throttle in 0..1."""
        self.pilot = PilotInput(
            _clamp(pitch, -1, 1),
            _clamp(roll, -1, 1),
            _clamp(throttle, 0, 1),
            _clamp(yaw, -1, 1),
            self.t,
        )

    @property
    def max_thrust(self) -> float:
        return self.p.mass_kg * _GRAVITY / self.p.hover_throttle

    def arm(self, force: bool = False) -> tuple[int, str]:
        """(MAV_RESULT, STATUSTEXT) for an arm request."""
        if self.armed:
            return mav2.MAV_RESULT_ACCEPTED, "Already armed"
        if not force:
            if self.mode == LAND:
                return mav2.MAV_RESULT_DENIED, "Arming denied: switch to STABILIZED or ALTCTL"
            if self.mode == STABILIZED and self.pilot.throttle > self.p.arm_throttle_max:
                return mav2.MAV_RESULT_DENIED, "Arming denied: throttle not at zero"
            if self.mode == ALTCTL and self.pilot.throttle > 0.6:
                return mav2.MAV_RESULT_DENIED, "Arming denied: throttle above centre"
        self.armed = True
        self._landed_for = 0.0
        self._has_flown = False
        self._hold_down = self.pos[2]
        return mav2.MAV_RESULT_ACCEPTED, "Armed by external command"

    def disarm(self, force: bool = False) -> tuple[int, str]:
        if not self.armed:
            return mav2.MAV_RESULT_ACCEPTED, "Already disarmed"
        if not force and not self.landed:
            return mav2.MAV_RESULT_DENIED, "Disarming denied: vehicle in the air"
        text = "Disarmed by external command" + (" (forced)" if force else "")
        self._disarm(text, announce=False)
        return mav2.MAV_RESULT_ACCEPTED, text

    def set_mode(self, name: str) -> tuple[int, str]:
        key = name.strip().upper().removeprefix("AUTO.")
        if key not in SIM_MODES:
            return (
                mav2.MAV_RESULT_UNSUPPORTED,
                f"Mode {name} not available here (use {', '.join(SIM_MODES)})",
            )
        if key == ALTCTL:
            self._hold_down = self.pos[2]
        self.mode = key
        return mav2.MAV_RESULT_ACCEPTED, f"Mode {_PX4_NAME[key]}"

    def pop_messages(self) -> list[tuple[int, str]]:
        """STATUSTEXTs the vehicle produced by itself (failsafe, auto-disarm), oldest first."""
        messages, self._messages = self._messages, []
        return messages

    # ------------------------------------------------------------------ physics
    def step(self, dt: float) -> None:
        """Advance the model by dt seconds (split into sub-steps of at most 4 ms)."""
        if dt <= 0:
            return
        steps = max(1, math.ceil(dt / _MAX_SUBSTEP_S - 1e-9))
        h = dt / steps
        for _ in range(steps):
            self._substep(h)

    def _substep(self, h: float) -> None:
        p = self.p
        self.t += h
        self._manual_loss_check()
        roll, pitch, yaw = self.att
        tilt = math.radians(p.tilt_max_deg)
        if self.mode == LAND:
            want_roll = want_pitch = want_yawrate = 0.0
        else:
            want_roll = self.pilot.roll * tilt
            want_pitch = -self.pilot.pitch * tilt  # stick forward = nose down
            want_yawrate = self.pilot.yaw * math.radians(p.yaw_rate_max_deg)
        thrust_cmd = self._thrust_command(roll, pitch) if self.armed else 0.0
        self.thrust += (thrust_cmd - self.thrust) * min(1.0, h / p.motor_tau_s)

        # Attitude: a second-order loop towards the wanted angles; yaw rate first order.
        wn, zeta = p.attitude_wn, p.attitude_zeta
        on_ground = self.landed and self.pos[2] >= 0.0
        if not self.armed or on_ground:
            self.rates = [0.0, 0.0, 0.0]
            self.att = [0.0, 0.0, yaw]
        else:
            for i, want in ((0, want_roll), (1, want_pitch)):
                acc = wn * wn * (want - self.att[i]) - 2 * zeta * wn * self.rates[i]
                self.rates[i] += acc * h
                self.att[i] += self.rates[i] * h
            self.rates[2] += (want_yawrate - self.rates[2]) * min(1.0, h / p.yaw_tau_s)
            self.att[2] = _wrap_pi(self.att[2] + self.rates[2] * h)

        # Translation: thrust along body -z, gravity, quadratic drag.
        roll, pitch, yaw = self.att
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        body_z = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)  # body z axis in NED
        speed = math.sqrt(sum(v * v for v in self.vel))
        m = p.mass_kg
        acc = [
            (-self.thrust * body_z[i] - p.drag_coeff * speed * self.vel[i]) / m for i in range(3)
        ]
        acc[2] += _GRAVITY
        for i in range(3):
            self.vel[i] += acc[i] * h
            self.pos[i] += self.vel[i] * h

        # Ground contact: no falling through; landed when resting and not lifting off.
        weight = m * _GRAVITY
        if self.pos[2] >= 0.0:
            self.pos[2] = 0.0
            if self.vel[2] > 0.0:
                self.vel[2] = 0.0
            acc[2] = min(acc[2], 0.0)
            if self.thrust * cp * cr < weight * 0.99:
                self.vel = [0.0, 0.0, 0.0]
                acc = [0.0, 0.0, 0.0]
                self.landed = True
        elif self.pos[2] < -0.05:
            if self.landed:
                self._has_flown = True
            self.landed = False
        # Specific force (what an IMU reads), body frame: R^T (a - g).
        f_ned = (acc[0], acc[1], acc[2] - _GRAVITY)
        body_x = (cy * cp, sy * cp, -sp)
        body_y = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
        self.accel_body = tuple(
            sum(a * b for a, b in zip(axis, f_ned, strict=True))
            for axis in (body_x, body_y, body_z)
        )
        self.energy_used += h * (self.thrust / weight) / (p.battery_minutes * 60.0)
        self._auto_disarm(h)

    def _thrust_command(self, roll: float, pitch: float) -> float:
        p = self.p
        weight = p.mass_kg * _GRAVITY
        tilt_comp = 1.0 / max(0.5, math.cos(roll) * math.cos(pitch))
        if self.mode == STABILIZED:
            return self.pilot.throttle * self.max_thrust
        if self.mode == ALTCTL:
            stick = self.pilot.throttle - 0.5
            stick = 0.0 if abs(stick) < 0.05 else stick
            want_climb = stick * 2.0 * p.climb_rate_max
            if want_climb == 0.0:  # hold the altitude where the stick was centred
                want_climb = _clamp((self.pos[2] - self._hold_down) * 1.5, -1.5, 1.5)
            else:
                self._hold_down = self.pos[2]
            if self.landed and want_climb <= 0.0:
                return 0.0
        else:  # LAND
            want_climb = -p.land_speed
            if self.landed:
                return 0.0
        climb = -self.vel[2]
        thrust = weight * (1.0 + 0.8 * (want_climb - climb)) * tilt_comp
        return _clamp(thrust, 0.0, self.max_thrust)

    def _manual_loss_check(self) -> None:
        if not self.armed or self.landed or self.mode == LAND:
            return
        last = self.pilot.t_s
        if last is None or self.t - last > self.p.rc_loss_s:
            self.mode = LAND
            self._messages.append((mav2.MAV_SEVERITY_CRITICAL, "Manual control lost"))
            self._messages.append((mav2.MAV_SEVERITY_INFO, "Failsafe: landing"))

    def _auto_disarm(self, h: float) -> None:
        if not self.armed or not self.landed:
            self._landed_for = 0.0
            return
        self._landed_for += h
        limit = self.p.disarm_after_land_s if self._has_flown else self.p.disarm_preflight_s
        if self._landed_for >= limit:
            self._disarm(
                "Landing detected, disarmed"
                if self._has_flown
                else "Disarmed: not taken off in time"
            )

    def _disarm(self, text: str, *, announce: bool = True) -> None:
        self.armed = False
        self.thrust = 0.0
        self._landed_for = 0.0
        if self.mode == LAND:
            self.mode = STABILIZED if self.landed else self.mode
        if announce:
            self._messages.append((mav2.MAV_SEVERITY_INFO, text))

    def snapshot(self) -> SimState:
        battery = max(0.0, 1.0 - self.energy_used)
        p = self.p
        return SimState(
            t_s=self.t,
            north=self.pos[0],
            east=self.pos[1],
            down=self.pos[2],
            vn=self.vel[0],
            ve=self.vel[1],
            vd=self.vel[2],
            roll=self.att[0],
            pitch=self.att[1],
            yaw=self.att[2],
            rollspeed=self.rates[0],
            pitchspeed=self.rates[1],
            yawspeed=self.rates[2],
            armed=self.armed,
            mode=self.mode,
            landed=self.landed,
            thrust_n=self.thrust,
            throttle_out=self.thrust / self.max_thrust,
            accel_body=self.accel_body,
            battery_v=p.battery_empty_v + (p.battery_full_v - p.battery_empty_v) * battery,
            battery_pct=round(battery * 100),
        )


# ---------------------------------------------------------------------- MAVLink endpoint

_PARAMS: dict[str, tuple[float, int]] = {
    "MAV_SYS_ID": (1, mav2.MAV_PARAM_TYPE_INT32),
    "COM_RC_IN_MODE": (1, mav2.MAV_PARAM_TYPE_INT32),  # 1: MAVLink manual control (joystick)
    "COM_RC_LOSS_T": (1.0, mav2.MAV_PARAM_TYPE_REAL32),
    "COM_DISARM_LAND": (2.0, mav2.MAV_PARAM_TYPE_REAL32),
    "COM_DISARM_PRFLT": (10.0, mav2.MAV_PARAM_TYPE_REAL32),
    "MPC_TILTMAX_AIR": (35.0, mav2.MAV_PARAM_TYPE_REAL32),
    "MPC_THR_HOVER": (0.5, mav2.MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_SPEED": (0.7, mav2.MAV_PARAM_TYPE_REAL32),
}
# PX4 custom main / sub modes of our modes (HEARTBEAT custom_mode = main << 16 | sub << 24).
_CUSTOM = {
    STABILIZED: (mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED, 0),
    ALTCTL: (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0),
    LAND: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND),
}
_BY_CUSTOM = {value: name for name, value in _CUSTOM.items()}
_DEFAULT_INTERVALS_S = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 0.5,
    "ATTITUDE": 0.02,
    "GLOBAL_POSITION_INT": 0.1,
    "LOCAL_POSITION_NED": 0.1,
    "VFR_HUD": 0.25,
    "HIGHRES_IMU": 0.02,
    "EXTENDED_SYS_STATE": 1.0,
}
_MSG_IDS = {
    mav2.MAVLINK_MSG_ID_HEARTBEAT: "HEARTBEAT",
    mav2.MAVLINK_MSG_ID_SYS_STATUS: "SYS_STATUS",
    mav2.MAVLINK_MSG_ID_ATTITUDE: "ATTITUDE",
    mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "GLOBAL_POSITION_INT",
    mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "LOCAL_POSITION_NED",
    mav2.MAVLINK_MSG_ID_VFR_HUD: "VFR_HUD",
    mav2.MAVLINK_MSG_ID_HIGHRES_IMU: "HIGHRES_IMU",
    mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "EXTENDED_SYS_STATE",
}
_EARTH_RADIUS_M = 6_378_137.0


@dataclass(slots=True)
class SimCounters:
    manual_control: int = 0
    manual_control_ignored: int = 0  # wrong sender system or wrong target
    manual_control_negative_z: int = 0
    rc_override: int = 0
    commands: int = 0
    bad_datagrams: int = 0
    last_sender: tuple[int, int] = (0, 0)  # of the last pilot input
    gcs_heartbeats: int = 0
    last_heartbeat_from: tuple[int, int] = (0, 0)
    ignored_reasons: dict[str, int] = field(default_factory=dict)


class SimVehicle:
    """The model on its own MAVLink socket and thread: `SimVehicle(url).start()` / `.stop()`.

    Default URL `udpin:127.0.0.1:14560` (it answers whoever sends to it); `udpout:HOST:PORT`
    makes it push to a GCS listening there, as PX4 SITL does to 14550. Pilot input is taken only
    from system `gcs_system_id` (255) with target == our system id, MANUAL_CONTROL with z < 0 is
    dropped, as real autopilots do; `accept_any_gcs=True` lifts the sender check."""

    def __init__(
        self,
        url: str = "udpin:127.0.0.1:14560",
        *,
        system_id: int = 1,
        component_id: int = 1,
        gcs_system_id: int = 255,
        accept_any_gcs: bool = False,
        params: SimParams | None = None,
        physics_hz: float = 250.0,
    ) -> None:
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.gcs_system_id = gcs_system_id
        self.accept_any_gcs = accept_any_gcs
        self.model = SimVehicleModel(params)
        self.counters = SimCounters()
        self._dt = 1.0 / physics_hz
        self._lock = threading.Lock()  # the model: stepped here, read by snapshot()
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._intervals = dict(_DEFAULT_INTERVALS_S)
        self._next_due: dict[str, float] = {}
        self._t0 = 0.0
        self._params = {name: value for name, (value, _t) in _PARAMS.items()}
        self._params["MAV_SYS_ID"] = system_id

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimVehicle:
        """Open the socket (raises OSError / ValueError) and run the vehicle thread."""
        if self._thread is not None:
            return self
        self._conn = open_mavlink2(
            self.url, source_system=self.system_id, source_component=self.component_id
        )
        self._stop.clear()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="sim-vehicle", daemon=True)
        self._thread.start()
        log.info("simulated vehicle (system %d) on %s", self.system_id, self.url)
        return self

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        with contextlib.suppress(OSError):
            self._conn.close()
        self._conn = None

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def address(self) -> tuple[str, int]:
        """The local UDP address the vehicle's socket is bound to (port 0 → the chosen port)."""
        host, port = self._conn.port.getsockname()[:2]
        return str(host), int(port)

    def state(self) -> SimState:
        with self._lock:
            return self.model.snapshot()

    # ------------------------------------------------------------------ the vehicle thread
    def _run(self) -> None:
        next_step = time.monotonic()
        fd = self._conn.fd
        while not self._stop.is_set():
            timeout = max(0.0, next_step - time.monotonic())
            try:
                readable, _, _ = select.select([fd], [], [], timeout)
            except (OSError, ValueError):
                return  # socket closed under us by stop()
            if readable:
                self._receive()
            now = time.monotonic()
            steps = 0
            with self._lock:
                while now >= next_step and steps < 10:
                    self.model.step(self._dt)
                    next_step += self._dt
                    steps += 1
                messages = self.model.pop_messages()
            if now - next_step > 0.1:  # stalled (suspended process): do not try to catch up
                next_step = now + self._dt
            for severity, text in messages:
                self._statustext(severity, text)
            self._telemetry(now)

    def _receive(self) -> None:
        conn = self._conn
        known_peers = len(getattr(conn, "clients", ()))
        for _ in range(64):
            try:
                data = conn.recv(4096)
            except OSError as exc:
                log.debug("sim vehicle receive: %s", exc)
                return
            if not data:
                return
            if len(getattr(conn, "clients", ())) != known_peers:  # a new GCS: greet it now
                known_peers = len(conn.clients)
                self._next_due["HEARTBEAT"] = 0.0
            bad = False
            try:
                messages = conn.mav.parse_buffer(data) or []
            except (mav2.MAVError, struct.error, ValueError, IndexError, TypeError):
                messages = []
                bad = True
            if conn.mav.buf_len() > 0:  # ends inside a "message": garbage, never wait for more
                bad = True
                reset_parser(conn.mav)
            bad = bad or any(msg.get_type() == "BAD_DATA" for msg in messages)
            self.counters.bad_datagrams += bad
            for msg in messages:
                if msg.get_type() == "BAD_DATA":
                    continue
                try:
                    self._handle(msg)
                except (AttributeError, TypeError, ValueError, KeyError, UnicodeError) as exc:
                    log.warning("sim vehicle ignored malformed %s: %s", msg.get_type(), exc)

    def _send(self, msg: Any) -> None:
        try:
            self._conn.mav.send(msg)
        except OSError as exc:
            log.debug("sim vehicle send: %s", exc)

    def _ignore(self, reason: str) -> None:
        self.counters.manual_control_ignored += 1
        reasons = self.counters.ignored_reasons
        reasons[reason] = reasons.get(reason, 0) + 1

    def _pilot_allowed(self, msg: Any, target: int) -> bool:
        src = msg.get_srcSystem()
        self.counters.last_sender = (src, msg.get_srcComponent())
        if not self.accept_any_gcs and src != self.gcs_system_id:
            self._ignore(f"sender system {src} is not the GCS {self.gcs_system_id}")
            return False
        if target != self.system_id:
            self._ignore(f"target {target} is not system {self.system_id}")
            return False
        return True

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        mav = self._conn.mav
        if kind == "HEARTBEAT":
            if msg.type == mav2.MAV_TYPE_GCS:
                self.counters.gcs_heartbeats += 1
                self.counters.last_heartbeat_from = (msg.get_srcSystem(), msg.get_srcComponent())
        elif kind == "MANUAL_CONTROL":
            if not self._pilot_allowed(msg, msg.target):
                return
            if msg.z < 0:  # as ArduPilot: no negative thrust, the whole message is dropped
                self.counters.manual_control_negative_z += 1
                return
            self.counters.manual_control += 1
            with self._lock:
                self.model.set_pilot_input(msg.x / 1000, msg.y / 1000, msg.z / 1000, msg.r / 1000)
        elif kind == "RC_CHANNELS_OVERRIDE":
            if not self._pilot_allowed(msg, msg.target_system):
                return
            self.counters.rc_override += 1
            self._rc_override(msg)
        elif kind == "COMMAND_LONG":
            if msg.target_system in (0, self.system_id):
                self.counters.commands += 1
                self._command(msg)
        elif kind == "SET_MODE":
            if msg.target_system == self.system_id:
                name = self._custom_to_name(msg.custom_mode)
                result, text = self._set_mode(name)
                self._statustext(mav2.MAV_SEVERITY_INFO, text)
                self._ack(msg, mav2.MAV_CMD_DO_SET_MODE, result)
        elif kind == "PARAM_REQUEST_LIST":
            for index, name in enumerate(_PARAMS):
                self._param_value(name, index)
        elif kind == "PARAM_REQUEST_READ":
            names = list(_PARAMS)
            name = msg.param_id if msg.param_index < 0 else None
            if name is None and 0 <= msg.param_index < len(names):
                name = names[msg.param_index]
            if name in _PARAMS:
                self._param_value(name, names.index(name))
        elif kind == "PARAM_SET":
            if msg.param_id in _PARAMS:
                self._set_param(msg.param_id, msg.param_value)
                self._param_value(msg.param_id, list(_PARAMS).index(msg.param_id))
        elif kind == "MISSION_REQUEST_LIST":
            self._send(
                mav.mission_count_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
                )
            )
        elif kind == "TIMESYNC" and msg.tc1 == 0:  # a request: answer with our clock
            self._send(mav.timesync_encode(time.monotonic_ns(), msg.ts1))

    def _custom_to_name(self, custom_mode: int) -> str:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        return _BY_CUSTOM.get((main, sub), _BY_CUSTOM.get((main, 0), f"custom {main}/{sub}"))

    def _set_mode(self, name: str) -> tuple[int, str]:
        with self._lock:
            return self.model.set_mode(name)

    def _rc_override(self, msg: Any) -> None:
        # Default ArduPilot/PX4 AETR: ch1 roll, ch2 pitch (reversed: low PWM = forward),
        # ch3 throttle, ch4 yaw. 0 / 65535 leave that axis as it was.
        pilot = self.model.pilot

        def centred(pwm: int, old: float, sign: float = 1.0) -> float:
            return old if pwm in (0, 65535) else sign * (pwm - 1500) / 500.0

        throttle = pilot.throttle
        if msg.chan3_raw not in (0, 65535):
            throttle = (msg.chan3_raw - 1000) / 1000.0
        with self._lock:
            self.model.set_pilot_input(
                centred(msg.chan2_raw, pilot.pitch, -1.0),
                centred(msg.chan1_raw, pilot.roll),
                throttle,
                centred(msg.chan4_raw, pilot.yaw),
            )

    def _command(self, msg: Any) -> None:
        cmd = msg.command
        mav = self._conn.mav
        if cmd == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            force = round(msg.param2) == FORCE_DISARM_MAGIC
            with self._lock:
                if msg.param1 >= 0.5:
                    result, text = self.model.arm(force)
                else:
                    result, text = self.model.disarm(force)
            severity = (
                mav2.MAV_SEVERITY_INFO
                if result == mav2.MAV_RESULT_ACCEPTED
                else mav2.MAV_SEVERITY_CRITICAL
            )
            self._statustext(severity, text)  # before the ack, as autopilots do
            self._ack(msg, cmd, result)
        elif cmd == mav2.MAV_CMD_DO_SET_MODE:
            main, sub = round(msg.param2), round(msg.param3)
            name = _BY_CUSTOM.get((main, sub), f"custom {main}/{sub}")
            result, text = self._set_mode(name)
            self._statustext(mav2.MAV_SEVERITY_INFO, text)
            self._ack(msg, cmd, result)
        elif cmd == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _MSG_IDS.get(round(msg.param1))
            if name is None:
                self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)
                return
            interval_us = msg.param2
            if interval_us == 0:
                self._intervals[name] = _DEFAULT_INTERVALS_S[name]
            elif interval_us < 0:
                self._intervals[name] = 0.0  # disabled
            else:
                self._intervals[name] = max(0.004, interval_us / 1e6)
            self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
        elif cmd in (mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            wanted = (
                mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                if cmd == mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                else round(msg.param1)
            )
            if wanted == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
                self._send(self._autopilot_version(mav))
            elif wanted in _MSG_IDS:
                self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
                self._next_due[_MSG_IDS[wanted]] = 0.0
            else:
                self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)
        else:
            self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self._send(
            self._conn.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _statustext(self, severity: int, text: str) -> None:
        self._send(self._conn.mav.statustext_encode(severity, text.encode()[:50]))

    def _param_value(self, name: str, index: int) -> None:
        value = float(self._params[name])
        kind = _PARAMS[name][1]
        self._send(
            self._conn.mav.param_value_encode(name.encode(), value, kind, len(_PARAMS), index)
        )

    def _set_param(self, name: str, value: float) -> None:
        self._params[name] = value
        fields = {
            "COM_RC_LOSS_T": "rc_loss_s",
            "COM_DISARM_LAND": "disarm_after_land_s",
            "COM_DISARM_PRFLT": "disarm_preflight_s",
            "MPC_TILTMAX_AIR": "tilt_max_deg",
            "MPC_THR_HOVER": "hover_throttle",
            "MPC_LAND_SPEED": "land_speed",
        }
        if name in fields and value > 0:
            with self._lock:
                self.model.p = replace(self.model.p, **{fields[name]: float(value)})

    def _autopilot_version(self, mav: Any) -> Any:
        capabilities = (
            mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mav2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        )
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 release, PX4 encoding
        zeros = [0] * 8
        return mav.autopilot_version_encode(
            capabilities, version, 0, 0, 0, zeros, zeros, zeros, 0, 0, self.system_id
        )

    # ------------------------------------------------------------------ telemetry
    def _telemetry(self, now: float) -> None:
        due = []
        for name, interval in self._intervals.items():
            if interval <= 0:
                continue
            if now >= self._next_due.get(name, 0.0):
                due.append(name)
                self._next_due[name] = now + interval
        if not due:
            return
        state = self.state()
        boot_ms = int((now - self._t0) * 1000) & 0xFFFFFFFF
        mav = self._conn.mav
        for name in due:
            self._send(self._encode(name, state, boot_ms, mav))

    def _encode(self, name: str, s: SimState, boot_ms: int, mav: Any) -> Any:
        if name == "HEARTBEAT":
            main, sub = _CUSTOM[s.mode]
            base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav2.MAV_MODE_FLAG_STABILIZE_ENABLED
            if s.mode != LAND:
                base |= mav2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            else:
                base |= mav2.MAV_MODE_FLAG_AUTO_ENABLED | mav2.MAV_MODE_FLAG_GUIDED_ENABLED
            if s.armed:
                base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED
            status = mav2.MAV_STATE_ACTIVE if s.armed else mav2.MAV_STATE_STANDBY
            return mav.heartbeat_encode(
                mav2.MAV_TYPE_QUADROTOR,
                mav2.MAV_AUTOPILOT_PX4,
                base,
                (main << 16) | (sub << 24),
                status,
            )
        if name == "SYS_STATUS":
            sensors = (
                mav2.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | mav2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | mav2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | mav2.MAV_SYS_STATUS_SENSOR_GPS
            )
            current = round(s.thrust_n * 100) if s.armed else 50  # cA, rough
            return mav.sys_status_encode(
                sensors,
                sensors,
                sensors,
                200,
                round(s.battery_v * 1000),
                current,
                s.battery_pct,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        if name == "ATTITUDE":
            return mav.attitude_encode(
                boot_ms, s.roll, s.pitch, s.yaw, s.rollspeed, s.pitchspeed, s.yawspeed
            )
        if name == "GLOBAL_POSITION_INT":
            p = self.model.p
            lat = p.home_lat + math.degrees(s.north / _EARTH_RADIUS_M)
            lon = p.home_lon + math.degrees(
                s.east / (_EARTH_RADIUS_M * math.cos(math.radians(p.home_lat)))
            )
            hdg = round(math.degrees(s.yaw) % 360 * 100) % 36000
            return mav.global_position_int_encode(
                boot_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                round((p.home_alt_m + s.altitude) * 1000),
                round(s.altitude * 1000),
                round(s.vn * 100),
                round(s.ve * 100),
                round(s.vd * 100),
                hdg,
            )
        if name == "LOCAL_POSITION_NED":
            return mav.local_position_ned_encode(boot_ms, s.north, s.east, s.down, s.vn, s.ve, s.vd)
        if name == "VFR_HUD":
            speed = math.hypot(s.vn, s.ve)
            return mav.vfr_hud_encode(
                speed,
                speed,
                round(math.degrees(s.yaw) % 360) % 360,
                round(s.throttle_out * 100),
                self.model.p.home_alt_m + s.altitude,
                -s.vd,
            )
        if name == "HIGHRES_IMU":
            ax, ay, az = s.accel_body
            return mav.highres_imu_encode(
                int((time.monotonic() - self._t0) * 1e6),
                ax,
                ay,
                az,
                s.rollspeed,
                s.pitchspeed,
                s.yawspeed,
                0.2,
                0.0,
                0.4,
                1013.25,
                0.0,
                s.altitude,
                20.0,
                0x1FF,
            )
        landed = mav2.MAV_LANDED_STATE_ON_GROUND if s.landed else mav2.MAV_LANDED_STATE_IN_AIR
        return mav.extended_sys_state_encode(mav2.MAV_VTOL_STATE_MC, landed)
