"""The built-in vehicle's physics and flight logic: a small multicopter model, pure and
deterministic (time only moves in `step(dt)`).

Rigid body with mass, thrust from throttle, quadratic drag, an attitude controller with a tilt
limit, yaw rate from the yaw stick, gravity and ground contact. Modes, named as PX4 names them
(the MAVLink endpoint translates for ArduPilot): STABILIZED (manual throttle), ALTCTL (altitude
hold), POSCTL (altitude and position hold, sticks command velocity), TAKEOFF (climb to the
takeoff altitude, then LOITER), LOITER (hold here) and LAND. Arming rules as the real PX4 has
them (start-up checks that pass after `checks_s`, manual control streaming before an arm in a
stick mode, throttle down), a manual-control-loss failsafe, and "Disarmed by landing" as PX4
does it.

It must never: do I/O, read a clock, or import anything but the standard library and pymavlink's
constants (MAV_RESULT values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

STABILIZED = "STABILIZED"
ALTCTL = "ALTCTL"
POSCTL = "POSCTL"
TAKEOFF = "TAKEOFF"
LOITER = "LOITER"
LAND = "LAND"
SIM_MODES = (STABILIZED, ALTCTL, POSCTL, TAKEOFF, LOITER, LAND)
MANUAL_MODES = frozenset({STABILIZED, ALTCTL, POSCTL})  # flown by the sticks
# PX4 needs manual control to arm in these at once; in POSCTL only after it has had some and
# lost it (measured on PX4 SITL, docs/sitl.md).
_ALWAYS_NEED_MANUAL = frozenset({STABILIZED, ALTCTL})
_STREAM_GAP_S = 0.5  # a longer pause in pilot input starts a new stream
# Why the last arm was refused (`SimVehicleModel.arm_refusal`); the endpoint words it in the
# autopilot's dialect.
ARM_REFUSED_MODE = "mode"
ARM_REFUSED_CHECKS = "checks"
ARM_REFUSED_MANUAL_CONTROL = "manual_control"
ARM_REFUSED_THROTTLE = "throttle"
ARM_REFUSED_THROTTLE_CENTRE = "throttle_centre"
PX4_HEALTH_FAILURES = "Arming denied: Resolve system health failures first"
_ALIASES = {"AUTO.LAND": LAND, "AUTO.TAKEOFF": TAKEOFF, "AUTO.LOITER": LOITER}
GRAVITY = 9.80665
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
    climb_rate_max: float = 3.0  # m/s, ALTCTL / POSCTL full stick
    speed_max: float = 5.0  # m/s, POSCTL full stick
    land_speed: float = 0.7  # m/s
    takeoff_alt_m: float = 2.5  # MIS_TAKEOFF_ALT
    takeoff_speed: float = 1.5  # MPC_TKO_SPEED
    arm_throttle_max: float = 0.05
    # Start-up checks (PX4: the heading estimate; ArduPilot: IMUs, EKF, GPS) pass this long after
    # start: until then an arm is refused and SYS_STATUS's pre-arm bit is off. Real SITL: PX4
    # 4.6-7.4 s, ArduCopter 20-25 s; short here so the app's first start stays quick.
    checks_s: float = 1.5
    # PX4: in a stick mode an arm needs manual control arriving for a moment first (an arm in
    # the same instant as the first MANUAL_CONTROL is refused, 50-100 ms later it is taken).
    manual_arm_s: float = 0.05
    arm_needs_manual_control: bool = True  # PX4 yes; ArduCopter has its own RC input: no
    rc_loss_s: float = 1.0  # COM_RC_LOSS_T
    disarm_after_land_s: float = 2.0  # COM_DISARM_LAND
    disarm_preflight_s: float = 10.0  # COM_DISARM_PRFLT
    start_mode: str = STABILIZED  # PX4 starts in POSCTL; STABILIZED keeps the old behaviour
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
    prearm_ok: bool = False  # SYS_STATUS's pre-arm health bit (`SimVehicleModel.prearm_ok`)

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


def mode_key(name: str) -> str | None:
    """Our mode for a PX4-style name ("posctl", "AUTO.LAND"), or None."""
    key = name.strip().upper()
    key = _ALIASES.get(key, key)
    return key if key in SIM_MODES else None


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
        self.mode = mode_key(self.p.start_mode) or STABILIZED
        self.landed = True
        self.thrust = 0.0
        self.accel_body = (0.0, 0.0, -GRAVITY)
        self.pilot = PilotInput()
        self.arm_refusal = ""  # ARM_REFUSED_* of the last refused arm, "" after an accepted one
        self._stream_since: float | None = None  # model time the current pilot input began
        self._had_manual_control = False
        self.energy_used = 0.0  # fraction of the battery
        self._landed_for = 0.0
        self._has_flown = False
        self._hold_down = 0.0  # altitude target (NED down) of the holding modes
        self._hold_ne: tuple[float, float] | None = None  # position target; None = moving
        self._messages: list[tuple[int, str]] = []

    # ------------------------------------------------------------------ inputs
    def set_pilot_input(self, pitch: float, roll: float, throttle: float, yaw: float) -> None:
        """Sticks: pitch, roll, yaw in [-1, 1] (forward, right, clockwise), throttle in 0..1."""
        last = self.pilot.t_s
        if last is None or self.t - last > _STREAM_GAP_S:
            self._stream_since = self.t
        self._had_manual_control = True
        self.pilot = PilotInput(
            _clamp(pitch, -1, 1),
            _clamp(roll, -1, 1),
            _clamp(throttle, 0, 1),
            _clamp(yaw, -1, 1),
            self.t,
        )

    @property
    def max_thrust(self) -> float:
        return self.p.mass_kg * GRAVITY / self.p.hover_throttle

    # ------------------------------------------------------------------ readiness
    @property
    def checks_passed(self) -> bool:
        """The start-up checks are done (`checks_s` of model time)."""
        return self.t >= self.p.checks_s

    def _manual_control_fresh(self) -> bool:
        last = self.pilot.t_s
        return last is not None and self.t - last <= self.p.rc_loss_s

    def _needs_manual_control(self) -> bool:
        if not self.p.arm_needs_manual_control or self.mode not in MANUAL_MODES:
            return False
        return self.mode in _ALWAYS_NEED_MANUAL or self._had_manual_control

    def prearm_ok(self) -> bool:
        """What SYS_STATUS's pre-arm health bit says: checks passed, and in a stick mode that
        needs it, manual control arriving (PX4 clears the bit about a second after it stops)."""
        if not self.checks_passed:
            return False
        return not self._needs_manual_control() or self._manual_control_fresh()

    def arm(self, force: bool = False) -> tuple[int, str]:
        """(MAV_RESULT, STATUSTEXT) for an arm request, in PX4's words; `arm_refusal` says why
        a refused one was refused (the endpoint words it for ArduPilot)."""
        if self.armed:
            return mav2.MAV_RESULT_ACCEPTED, "Already armed"
        if not force:
            refused = self._arm_refused()
            if refused is not None:
                self.arm_refusal = refused[0]
                return refused[1], refused[2]
        self.arm_refusal = ""
        self.armed = True
        self._landed_for = 0.0
        self._has_flown = False
        self._hold_down = self.pos[2]
        self._hold_ne = None
        return mav2.MAV_RESULT_ACCEPTED, "Armed by external command"

    def _arm_refused(self) -> tuple[str, int, str] | None:
        """(ARM_REFUSED_*, MAV_RESULT, PX4's words), or None when an arm may go ahead."""
        if self.mode == LAND:
            return (
                ARM_REFUSED_MODE,
                mav2.MAV_RESULT_DENIED,
                "Arming denied: switch to STABILIZED or ALTCTL",
            )
        if not self.checks_passed:
            return ARM_REFUSED_CHECKS, mav2.MAV_RESULT_TEMPORARILY_REJECTED, PX4_HEALTH_FAILURES
        if self._needs_manual_control():
            since = self._stream_since
            streaming = (
                self._manual_control_fresh()
                and since is not None
                and self.t - since >= self.p.manual_arm_s
            )
            if not streaming:
                return (
                    ARM_REFUSED_MANUAL_CONTROL,
                    mav2.MAV_RESULT_TEMPORARILY_REJECTED,
                    PX4_HEALTH_FAILURES,
                )
        if self.mode == STABILIZED and self.pilot.throttle > self.p.arm_throttle_max:
            # PX4 SITL answers so (TEMPORARILY_REJECTED): "try again" once the throttle is down.
            return (
                ARM_REFUSED_THROTTLE,
                mav2.MAV_RESULT_TEMPORARILY_REJECTED,
                "Arming denied: high throttle",
            )
        if self.mode in (ALTCTL, POSCTL) and self.pilot.throttle > 0.6:
            return (
                ARM_REFUSED_THROTTLE_CENTRE,
                mav2.MAV_RESULT_DENIED,
                "Arming denied: throttle above centre",
            )
        return None

    def disarm(self, force: bool = False) -> tuple[int, str]:
        if not self.armed:
            return mav2.MAV_RESULT_ACCEPTED, "Already disarmed"
        if not force and not self.landed:
            return mav2.MAV_RESULT_DENIED, "Disarming denied: vehicle in the air"
        text = "Disarmed by external command" + (" (forced)" if force else "")
        self._disarm(text, announce=False)
        return mav2.MAV_RESULT_ACCEPTED, text

    def set_mode(self, name: str) -> tuple[int, str]:
        key = mode_key(name)
        if key is None:
            return (
                mav2.MAV_RESULT_UNSUPPORTED,
                f"Mode {name} not available here (use {', '.join(SIM_MODES)})",
            )
        stale = self.pilot.t_s is None or self.t - self.pilot.t_s > self.p.rc_loss_s
        if key in MANUAL_MODES and self.armed and not self.landed and stale:
            # PX4 refuses a stick mode without manual control; taking it would fail safe at once.
            return mav2.MAV_RESULT_DENIED, f"Switching to {key} denied: no manual control input"
        if key == TAKEOFF:
            return self.takeoff(self.p.takeoff_alt_m)
        self._enter(key)
        return mav2.MAV_RESULT_ACCEPTED, f"Mode {key}"

    def takeoff(self, altitude_m: float) -> tuple[int, str]:
        """Climb to altitude_m above home, then hold (LOITER). Needs the vehicle armed."""
        if not self.armed:
            return mav2.MAV_RESULT_DENIED, "Takeoff denied: vehicle not armed"
        if not (math.isfinite(altitude_m) and 0.5 <= altitude_m <= 100.0):
            altitude_m = self.p.takeoff_alt_m
        self._enter(TAKEOFF)
        self._hold_down = -altitude_m
        return mav2.MAV_RESULT_ACCEPTED, f"Takeoff to {altitude_m:.1f} m"

    def land(self) -> tuple[int, str]:
        self._enter(LAND)
        return mav2.MAV_RESULT_ACCEPTED, "Landing at current position"

    def _enter(self, key: str) -> None:
        self._hold_down = self.pos[2]
        self._hold_ne = None  # brake first, then hold where it stopped
        self.mode = key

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
        self._takeoff_progress()
        roll, pitch, yaw = self.att
        want_roll, want_pitch, want_yawrate = self._attitude_setpoint(yaw)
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
        acc[2] += GRAVITY
        for i in range(3):
            self.vel[i] += acc[i] * h
            self.pos[i] += self.vel[i] * h

        # Ground contact: no falling through; landed when resting and not lifting off.
        weight = m * GRAVITY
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
        f_ned = (acc[0], acc[1], acc[2] - GRAVITY)
        body_x = (cy * cp, sy * cp, -sp)
        body_y = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
        self.accel_body = tuple(
            sum(a * b for a, b in zip(axis, f_ned, strict=True))
            for axis in (body_x, body_y, body_z)
        )
        self.energy_used += h * (self.thrust / weight) / (p.battery_minutes * 60.0)
        self._auto_disarm(h)

    def _attitude_setpoint(self, yaw: float) -> tuple[float, float, float]:
        """(roll, pitch, yaw rate) the attitude loop follows in the current mode."""
        p = self.p
        tilt = math.radians(p.tilt_max_deg)
        stick_yaw = self.pilot.yaw * math.radians(p.yaw_rate_max_deg)
        if self.mode in (STABILIZED, ALTCTL):
            return self.pilot.roll * tilt, -self.pilot.pitch * tilt, stick_yaw  # fwd = nose down
        # Velocity-controlled modes: sticks (POSCTL) or the hold point give a wanted velocity.
        cy, sy = math.cos(yaw), math.sin(yaw)
        want_vn = want_ve = 0.0
        sticks_moved = self.mode == POSCTL and (
            abs(self.pilot.pitch) > 0.05 or abs(self.pilot.roll) > 0.05
        )
        if sticks_moved:
            fwd, right = self.pilot.pitch * p.speed_max, self.pilot.roll * p.speed_max
            want_vn, want_ve = cy * fwd - sy * right, sy * fwd + cy * right
            self._hold_ne = None
        else:
            if self._hold_ne is None:  # sticks just centred: brake, hold where it stops
                if math.hypot(self.vel[0], self.vel[1]) < 0.3:
                    self._hold_ne = (self.pos[0], self.pos[1])
            else:
                want_vn = _clamp((self._hold_ne[0] - self.pos[0]) * 0.8, -2.0, 2.0)
                want_ve = _clamp((self._hold_ne[1] - self.pos[1]) * 0.8, -2.0, 2.0)
        acc_n = 1.5 * (want_vn - self.vel[0])
        acc_e = 1.5 * (want_ve - self.vel[1])
        fwd_acc = cy * acc_n + sy * acc_e
        right_acc = -sy * acc_n + cy * acc_e
        want_pitch = _clamp(-math.atan2(fwd_acc, GRAVITY), -tilt, tilt)
        want_roll = _clamp(math.atan2(right_acc, GRAVITY), -tilt, tilt)
        return want_roll, want_pitch, stick_yaw if self.mode == POSCTL else 0.0

    def _thrust_command(self, roll: float, pitch: float) -> float:
        p = self.p
        weight = p.mass_kg * GRAVITY
        tilt_comp = 1.0 / max(0.5, math.cos(roll) * math.cos(pitch))
        if self.mode == STABILIZED:
            return self.pilot.throttle * self.max_thrust
        if self.mode in (ALTCTL, POSCTL):
            stick = self.pilot.throttle - 0.5
            stick = 0.0 if abs(stick) < 0.05 else stick
            want_climb = stick * 2.0 * p.climb_rate_max
            if want_climb == 0.0:  # hold the altitude where the stick was centred
                want_climb = _clamp((self.pos[2] - self._hold_down) * 1.5, -1.5, 1.5)
            else:
                self._hold_down = self.pos[2]
            if self.landed and want_climb <= 0.0:
                return 0.0
        elif self.mode in (TAKEOFF, LOITER):
            limit = p.takeoff_speed if self.mode == TAKEOFF else 1.5
            want_climb = _clamp((self.pos[2] - self._hold_down) * 1.5, -limit, limit)
            if self.landed and want_climb <= 0.05:
                return 0.0
        else:  # LAND
            want_climb = -p.land_speed
            if self.landed:
                return 0.0
        climb = -self.vel[2]
        thrust = weight * (1.0 + 0.8 * (want_climb - climb)) * tilt_comp
        return _clamp(thrust, 0.0, self.max_thrust)

    def _takeoff_progress(self) -> None:
        if self.mode == TAKEOFF and self.armed and self.pos[2] - self._hold_down < 0.1:
            target = self._hold_down
            self._enter(LOITER)
            self._hold_down = target
            self._messages.append((mav2.MAV_SEVERITY_INFO, "Takeoff complete, holding"))

    def _manual_loss_check(self) -> None:
        if not self.armed or self.landed or self.mode not in MANUAL_MODES:
            return
        last = self.pilot.t_s
        if last is None or self.t - last > self.p.rc_loss_s:
            self._enter(LAND)
            self._messages.append((mav2.MAV_SEVERITY_CRITICAL, "Manual control lost"))
            self._messages.append((mav2.MAV_SEVERITY_INFO, "Failsafe: landing"))

    def _throttle_low(self) -> bool:
        """What PX4's land detector asks of the pilot before it calls the vehicle landed."""
        if self.mode == STABILIZED:
            return self.pilot.throttle <= self.p.hover_throttle * 0.4
        if self.mode in (ALTCTL, POSCTL):
            return self.pilot.throttle <= 0.55
        return self.mode != TAKEOFF

    def _auto_disarm(self, h: float) -> None:
        if not self.armed or not self.landed or not self._throttle_low():
            self._landed_for = 0.0
            return
        self._landed_for += h
        limit = self.p.disarm_after_land_s if self._has_flown else self.p.disarm_preflight_s
        if self._landed_for >= limit:
            if self._has_flown:
                self._messages.append((mav2.MAV_SEVERITY_INFO, "Landing detected"))
                self._disarm("Disarmed by landing")
            else:
                self._disarm("Disarmed by auto preflight disarming")

    def _disarm(self, text: str, *, announce: bool = True) -> None:
        self.armed = False
        self.thrust = 0.0
        self._landed_for = 0.0
        if self.mode in (LAND, TAKEOFF) and self.landed:
            self.mode = mode_key(self.p.start_mode) or STABILIZED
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
            prearm_ok=self.prearm_ok(),
        )
