"""Issue 19 case 10, the log tells the story: what happens to the vehicle becomes event rows in
the session log (by core event kind, through one listener), and `analyze` counts them. The old
log: a link loss in flight left no row and `analyze` said "0 failsafes" and nothing else."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mav

from app.core.engine import CockpitCore, CoreConfig
from app.core.logs.analysis import analyze, analyze_file, format_text, read_log
from app.core.logs.session_log import SessionLog
from app.core.logs.story import EVENT_KINDS, SessionEvents
from app.core.text import LineBudget
from app.core.types import ControlFrame, StatusText, VehicleState
from tests.core.vehicle_double import VehicleDouble

ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
# The kinds the `truth` branch adds (CONTRACT.md), with payloads as it sends them (text).
TRUTH_EVENTS = [
    ("vehicle_changed", "system 1 at 127.0.0.1:14555 -> system 2 at 127.0.0.1:14556"),
    ("arm_requested", "operator"),
    ("arm_refused", "vehicle says: PreArm: Gyros inconsistent"),
    ("arm_requested", "operator"),
    ("armed", "seen in the heartbeat"),
    ("failsafe", "stick lost: land"),
    ("failsafe_end", "landed and disarmed"),
    ("vehicle_disarmed", "seen disarmed in the heartbeat, not by our request"),
    ("estop", "SIGUSR1"),
    ("estop_confirmed", "vehicle disarmed (seen in its heartbeat)"),
]


def wait_until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


class RecordingLog:
    def __init__(self) -> None:
        self.rows: list[tuple[str, str]] = []

    def note_event(self, kind: str, detail: str) -> None:
        self.rows.append((kind, detail))


class FakeClock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


def test_every_story_kind_becomes_one_row_in_words_and_others_none():
    log = RecordingLog()
    listener = SessionEvents(lambda: log)
    listener("link_up", VehicleState(link_up=True, system_id=1, autopilot="px4", armed=True))
    listener("link_lost", 3.04)
    for kind, payload in TRUTH_EVENTS:
        listener(kind, payload)
    listener("device", object())  # not part of the vehicle's story
    listener("frame", object())
    kinds = [kind for kind, _ in log.rows]
    assert kinds == ["link_up", "link_lost", *(kind for kind, _ in TRUTH_EVENTS)]
    assert log.rows[0][1] == "vehicle system 1 (px4), mode ?, armed"
    assert log.rows[1][1] == "no message from the vehicle for 3.0 s"
    assert ("arm_refused", "vehicle says: PreArm: Gyros inconsistent") in log.rows
    assert set(kinds) <= set(EVENT_KINDS)


def test_no_log_running_writes_nothing():
    SessionEvents(lambda: None)("link_lost", 3.0)  # no log: nothing to do, nothing raised


def test_vehicle_words_in_the_log_are_escaped_and_held_to_20_a_second():
    log = RecordingLog()
    clock = FakeClock()
    listener = SessionEvents(lambda: log, LineBudget(clock=clock))
    listener("arm_refused", "\x1b[2J\x1b[31mDISARMED")
    for i in range(50):
        listener("statustext", StatusText(i, 4, f"flood {i}"))
    clock.t += 1.0
    listener("statustext", StatusText(99, 4, "after"))
    assert log.rows[0] == ("arm_refused", "\\x1b[2J\\x1b[31mDISARMED")
    texts = [detail for kind, detail in log.rows if kind == "statustext"]
    assert texts[:20] == [f"flood {i}" for i in range(20)]
    assert texts[20:] == ["30 more messages", "after"]


def test_link_loss_in_flight_and_the_vehicle_story_are_logged_and_counted(tmp_path: Path):
    """The real core, a vehicle armed in flight that goes silent and comes back; the events
    `truth` adds come through the same listener (emitted here as the core emits them)."""
    vehicle = VehicleDouble(base_mode=ARMED)
    core = CockpitCore(
        CoreConfig(sources=["demo"], mavlink=f"udpout:127.0.0.1:{vehicle.port}", log_dir=tmp_path)
    )
    seen: list[str] = []
    core.add_listener(lambda kind, payload: seen.append(kind))
    stop = threading.Event()
    runner = threading.Thread(target=core.run_input, args=(stop,), daemon=True)
    try:
        core.start()
        runner.start()
        assert wait_until(lambda: "link_up" in seen, 20)
        assert wait_until(lambda: core.session_log.status().rows_written > 20, 20)
        vehicle.heartbeat = False  # silent in flight
        assert wait_until(lambda: "link_lost" in seen, 20), seen
        vehicle.heartbeat = True
        assert wait_until(lambda: seen.count("link_up") >= 2, 20), seen
        for kind, payload in TRUTH_EVENTS:
            core._emit(kind, payload)
        path = core.session_log.status().path
    finally:
        stop.set()
        core.wake()
        if runner.is_alive():
            runner.join(5)
        core.stop()
        vehicle.close()
    data = read_log(path)
    kinds = [e.kind for e in data.events]
    assert kinds.count("link_lost") == 1 and kinds.count("link_up") >= 1
    for kind, _payload in TRUTH_EVENTS:
        assert kind in kinds
    result = analyze(data)
    story = result.story
    assert story.link_losses == 1 and story.link_losses_armed == 1
    assert story.links_regained == 1
    assert story.vehicle_changes == 1
    assert story.arm_requests == 2 and story.arm_refusals == 1
    # One "armed" emitted here, one by the core itself: the double's heartbeat says armed.
    assert story.arms == kinds.count("armed") >= 2
    assert story.vehicle_disarms == 1 and story.estops_confirmed == 1
    assert result.failsafes == 1 and result.estops == 1  # from their events (no transition)
    text = format_text(result)
    assert "link losses   1  (1 while armed, regained 1)" in text
    assert "arm refusals  1" in text and "vehicle changes 1" in text
    assert "arm_refused: vehicle says: PreArm: Gyros inconsistent" in text
    as_json = result.to_dict()
    assert as_json["link_losses"] == 1 and as_json["vehicle_changes"] == 1


def test_a_transition_and_its_event_row_are_one_failsafe(tmp_path: Path):
    """A log with both the FAILSAFE transition (safety column) and the `failsafe` event row
    counts one failsafe; an old log with only the transition still counts it."""
    log = SessionLog(tmp_path)
    path = log.open({})

    def frame(seq: int, t_ns: int) -> ControlFrame:
        return ControlFrame(0.0, 0.0, 0.0, 0.0, 0, t_ns, seq)

    base = time.monotonic_ns()
    log.write_frame(frame(1, base + 1_000_000), None, "ENGAGED", None)
    log.note_event("failsafe", "stick lost: land")
    log.write_frame(frame(2, base + 2_000_000), None, "FAILSAFE", None)
    log.write_frame(frame(3, base + 2_500_000_000), None, "DISENGAGED", None)
    log.write_frame(frame(4, base + 3_000_000_000), None, "FAILSAFE", None)  # no event row: 2nd
    log.close()
    _data, result = analyze_file(path)
    assert result.failsafes == 2
