"""`motion-cockpit sim-vehicle`: run the built-in simulated quadcopter as a MAVLink endpoint.

Lets the bridge, the GUI, MAVProxy or QGroundControl fly something with no SITL installed. Runs
until Ctrl-C / SIGTERM or `--duration`. Headless: never imports Qt.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from typing import Any

from app.commands._arguments import mavlink_id, seconds_or_zero, short_seconds
from app.core.link import LinkError
from app.core.sim.vehicle import AUTOPILOTS, PX4, SIM_MODES, STABILIZED, SimParams, SimVehicle

DEFAULT_URL = "udpin:127.0.0.1:14560"


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "sim-vehicle",
        help="run the built-in simulated quadcopter (MAVLink 2, speaks as PX4 or ArduPilot)",
        description=(
            "A small quadcopter on a real MAVLink socket that answers what PX4 answers: "
            "STABILIZED, ALTCTL, POSCTL, TAKEOFF, LOITER and LAND, arming checks, "
            "manual-control-loss failsafe, disarm after landing. Fly it with "
            "`motion-cockpit bridge --mavlink udpout:127.0.0.1:14560`; docs/sitl.md says what "
            "it implements."
        ),
    )
    parser.add_argument(
        "--mavlink",
        default=DEFAULT_URL,
        metavar="URL",
        help=f"where the vehicle listens (pymavlink connection string; default {DEFAULT_URL}; "
        "udpout:HOST:PORT pushes to a GCS listening there)",
    )
    parser.add_argument(
        "--autopilot",
        choices=AUTOPILOTS,
        default=PX4,
        help="whose MAVLink dialect it speaks: modes, parameters, who may fly it (default px4)",
    )
    parser.add_argument(
        "--start-mode",
        choices=SIM_MODES,
        default=STABILIZED,
        help="flight mode at start (default STABILIZED; a real PX4 starts in POSCTL)",
    )
    parser.add_argument(
        "--system-id", type=mavlink_id, default=1, help="vehicle system id (default 1)"
    )
    parser.add_argument(
        "--gcs-system-id",
        type=mavlink_id,
        default=255,
        help="with --autopilot ardupilot only this system may fly it, as MAV_GCS_SYSID "
        "(default 255); PX4 takes pilot input from any system",
    )
    parser.add_argument(
        "--any-gcs",
        action="store_true",
        help="with --autopilot ardupilot: accept pilot input from any system id",
    )
    parser.add_argument(
        "--rc-loss",
        type=short_seconds,
        default=1.0,
        metavar="S",
        help="seconds without pilot input in the air before it lands by itself (default 1)",
    )
    parser.add_argument(
        "--duration",
        type=seconds_or_zero,
        default=0.0,
        metavar="S",
        help="stop after S seconds (0: run on)",
    )
    parser.add_argument(
        "--status-every",
        type=seconds_or_zero,
        default=0.0,
        metavar="S",
        help="print mode, armed state and altitude every S seconds (0: quiet)",
    )
    parser.set_defaults(func=handler)


def client_hint(url: str) -> str:
    """How the other end connects: a vehicle on udpin: needs a client on udpout: and the
    other way round; tcpin: wants tcp:."""
    for ours, theirs in (("udpin:", "udpout:"), ("udpout:", "udpin:"), ("tcpin:", "tcp:")):
        if url.startswith(ours):
            return f"connect with --mavlink {theirs}{url[len(ours) :]}"
    if url.startswith("tcp:"):
        return f"it connects to a TCP server listening on {url[len('tcp:') :]}"
    return f"connect the other end of {url}"


def _port_zero(url: str) -> bool:
    """udpin:/udpout:/udp:/tcpin:/tcp:HOST:0 (the motion output refuses port 0 the same way)."""
    kind, sep, rest = url.strip().partition(":")
    if not sep or kind.lower() not in ("udpin", "udpout", "udp", "tcpin", "tcp"):
        return False
    port = rest.rpartition(":")[2].strip()
    return port.isdigit() and int(port) == 0


def handler(args: argparse.Namespace) -> int:
    if not (args.rc_loss > 0 and math.isfinite(args.rc_loss)):
        print(f"sim-vehicle: --rc-loss {args.rc_loss}: must be a positive number", file=sys.stderr)
        return 2
    if not 1 <= args.system_id <= 255 or not 1 <= args.gcs_system_id <= 255:
        print("sim-vehicle: --system-id and --gcs-system-id must be 1..255", file=sys.stderr)
        return 2
    if _port_zero(args.mavlink):
        print(
            f"sim-vehicle: --mavlink {args.mavlink}: port 0 is a random free port that no ground "
            "station would know; give a port 1..65535",
            file=sys.stderr,
        )
        return 2
    vehicle = SimVehicle(
        args.mavlink,
        system_id=args.system_id,
        gcs_system_id=args.gcs_system_id,
        accept_any_gcs=args.any_gcs,
        autopilot=args.autopilot,
        params=SimParams(rc_loss_s=args.rc_loss, start_mode=args.start_mode),
    )
    try:
        vehicle.start()
    except LinkError as exc:
        print(f"sim-vehicle: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(
            f"sim-vehicle: cannot open {args.mavlink}: {exc} (is another program on that port?)",
            file=sys.stderr,
        )
        return 1
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda _signum, _frame: stop.set())
    print(
        f"simulated vehicle ({args.autopilot}): system {args.system_id} on {args.mavlink} "
        f"({client_hint(args.mavlink)}); Ctrl-C stops it",
        flush=True,
    )
    deadline = time.monotonic() + args.duration if args.duration > 0 else math.inf
    next_status = time.monotonic()
    try:
        while not stop.is_set() and time.monotonic() < deadline:
            if args.status_every > 0 and time.monotonic() >= next_status:
                s = vehicle.state()
                inputs = vehicle.counters.manual_control + vehicle.counters.rc_override
                print(
                    f"{s.mode:10s} {'ARMED' if s.armed else 'disarmed':8s} alt {s.altitude:6.1f} m"
                    f"  roll {math.degrees(s.roll):+5.1f}°  pitch {math.degrees(s.pitch):+5.1f}°"
                    f"  pilot inputs {inputs}",
                    flush=True,
                )
                next_status += args.status_every
            stop.wait(min(0.2, max(0.0, deadline - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        vehicle.stop()
    print("simulated vehicle stopped", flush=True)
    return 0
