"""Session-log replay: a logged flight through the real input loop and pipeline reproduces the
logged values; timing, ordering, end of log and bad sidecars."""

from __future__ import annotations

import dataclasses
import itertools
import json
import random
from pathlib import Path

import pytest

from app.core.input.log_replay import (
    MSC_SCAN,
    LogReplayError,
    build_timeline_steps,
    open_log_sources,
)
from app.core.input.loop import InputLoop
from app.core.input.opener import open_sources
from app.core.input.source import SourceEnded
from app.core.logs.session_log import SessionLog, device_to_dict
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import FilterConfig, Profile, generic_profile
from app.core.types import (
    EV_ABS,
    EV_KEY,
    EV_MSC,
    EV_SYN,
    ROLES,
    SYN_REPORT,
    AxisInfo,
    ControlFrame,
    DeviceEvent,
    DeviceIdentity,
    DeviceInfo,
    DeviceKind,
    InputBatch,
    InputEvent,
)

ABS_X, ABS_Y, ABS_RZ, ABS_THROTTLE = 0x00, 0x01, 0x05, 0x06
BTN_TRIGGER = 0x120
BASE_NS = 10_000_000_000


def stick_info() -> DeviceInfo:
    axes = {
        code: AxisInfo(code, name, 0, 1023, 3, 63, 0, 512)
        for code, name in ((ABS_X, "ABS_X"), (ABS_Y, "ABS_Y"), (ABS_RZ, "ABS_RZ"))
    }
    return DeviceInfo(
        "/dev/input/event5",
        DeviceIdentity("Logitech Logitech Extreme 3D", 0x046D, 0xC215),
        axes,
        (BTN_TRIGGER,),
        DeviceKind.STICK,
    )


def throttle_info() -> DeviceInfo:
    axes = {ABS_THROTTLE: AxisInfo(ABS_THROTTLE, "ABS_THROTTLE", 0, 255, 0, 15, 0, 0)}
    return DeviceInfo(
        "/dev/input/event6",
        DeviceIdentity("Saitek Pro Flight Throttle Quadrant", 0x06A3, 0x0C2D),
        axes,
        (),
        DeviceKind.THROTTLE,
    )


def smoothed(profile: Profile, code: int, cutoff_hz: float) -> Profile:
    axis = profile.axes[code]
    return profile.with_axis(
        code, dataclasses.replace(axis, filter=FilterConfig(type="ema", cutoff_hz=cutoff_hz))
    )


def profiles() -> dict[str, Profile]:
    stick = smoothed(smoothed(generic_profile(stick_info()), ABS_X, 4.0), ABS_Y, 8.0)
    throttle = smoothed(generic_profile(throttle_info()), ABS_THROTTLE, 3.0)
    return {"stick": stick, "throttle": throttle}


def moved(value: int, step: int, top: int) -> int:
    """A new raw value, never the old one (evdev does not report a value that did not change)."""
    new = min(top, max(0, value + step))
    if new == value:
        new = value - 1 if value > 0 else value + 1
    return new


def record_flight(directory: Path, batches: int = 400, seed: int = 5) -> tuple[Path, list]:
    """Fly a random session through the real pipeline and log it; return (csv, frames)."""
    rng = random.Random(seed)
    infos = {"stick": stick_info(), "throttle": throttle_info()}
    pipeline = Pipeline(clock=lambda: 0)
    chosen = profiles()
    for device_id, info in infos.items():
        pipeline.attach(device_id, info, chosen[device_id])
    log = SessionLog(directory, clock=lambda: BASE_NS)
    metadata = {
        "devices": [device_to_dict(d, info) for d, info in infos.items()],
        "role_sources": {
            role: {"device_id": d, "code": c} for role, (d, c) in pipeline.role_sources().items()
        },
    }
    path = log.open(metadata)
    state = {ABS_X: 512, ABS_Y: 512, ABS_RZ: 512, ABS_THROTTLE: 0}
    t = BASE_NS
    frames: list[ControlFrame] = []
    for k in range(batches):
        t += rng.randint(2, 9) * 1_000_000 + rng.randint(0, 999) * 1000  # µs resolution
        events: list[InputEvent] = []
        if k == 0 or rng.random() < 0.08:
            device = "stick"  # a button press: a frame with no axis change
            events.append(InputEvent(EV_KEY, BTN_TRIGGER, k % 2, t))
        elif rng.random() < 0.3:
            device = "throttle"
            state[ABS_THROTTLE] = moved(state[ABS_THROTTLE], rng.randint(-20, 25), 255)
            events.append(InputEvent(EV_ABS, ABS_THROTTLE, state[ABS_THROTTLE], t))
        else:
            device = "stick"
            for code in rng.sample((ABS_X, ABS_Y, ABS_RZ), rng.randint(1, 3)):
                state[code] = moved(state[code], rng.randint(-60, 60), 1023)
                events.append(InputEvent(EV_ABS, code, state[code], t))
        frame = pipeline.process(InputBatch(device, events, t))
        assert frame is not None
        frames.append(frame)
        log.write_frame(frame, None, "ENGAGED", None)
    log.close()
    return path, frames


def replay(path: Path) -> tuple[list[ControlFrame], list[DeviceEvent]]:
    """Run the log through a fresh InputLoop + Pipeline with the same profiles."""
    pipeline = Pipeline(clock=lambda: 0)
    frames: list[ControlFrame] = []
    device_events: list[DeviceEvent] = []

    def on_batch(batch: InputBatch) -> None:
        frame = pipeline.process(batch)
        if frame is not None:
            frames.append(frame)

    loop = InputLoop(on_batch, device_events.append, stale_after_s=1000.0)
    chosen = profiles()
    sources = open_log_sources(path, realtime=False)
    for source in sources:
        original_id = source.device_id.removeprefix("log:")
        loop.add_source(source)
        pipeline.attach(source.device_id, source.info, chosen[original_id])
    for _ in range(10_000):
        loop.run_once(0.0)
        if sum(1 for e in device_events if e.kind == "lost") == len(sources):
            break
    return frames, device_events


def test_replay_through_real_loop_and_pipeline_reproduces_logged_values(tmp_path: Path) -> None:
    path, original = record_flight(tmp_path)
    replayed, device_events = replay(path)
    assert [e.kind for e in device_events].count("lost") == 2  # both ended with the log
    assert len(replayed) == len(original)
    for before, after in zip(original, replayed, strict=True):
        for role in ROLES:
            assert getattr(after, role) == pytest.approx(getattr(before, role), abs=2e-6), role
        assert after.raw == before.raw
        assert (
            after.t_event_ns - replayed[0].t_event_ns == before.t_event_ns - original[0].t_event_ns
        )


def test_replay_with_a_changed_filter_changes_the_output(tmp_path: Path) -> None:
    # The point of replay: the same raw data through a re-tuned profile gives a new final.
    path, original = record_flight(tmp_path, batches=200)
    pipeline = Pipeline(clock=lambda: 0)
    sources = open_log_sources(path, realtime=False)
    chosen = profiles()
    chosen["stick"] = smoothed(chosen["stick"], ABS_X, 0.5)
    for source in sources:
        pipeline.attach(source.device_id, source.info, chosen[source.device_id[4:]])
    rolls = []
    for source in sources:
        assert source.fileno() is None
    while True:
        progressed = False
        for source in sources:
            due = source.next_due_ns()
            if due is None:
                continue
            try:
                events = source.read(due)
            except SourceEnded:
                continue
            batch: list[InputEvent] = []
            for ev in events:
                if ev.type == EV_SYN:
                    frame = pipeline.process(InputBatch(source.device_id, batch, ev.t_read_ns))
                    rolls.append(frame.roll)
                    batch = []
                else:
                    batch.append(ev)
            progressed = progressed or bool(events)
        if not progressed:
            break
    assert len(rolls) == len(original)
    differences = [abs(a - b.roll) for a, b in zip(rolls, original, strict=True)]
    assert max(differences) > 0.01


def test_realtime_replay_follows_logged_timing(tmp_path: Path) -> None:
    path, original = record_flight(tmp_path, batches=30)
    now = [7_000_000_000]
    sources = open_log_sources(path, realtime=True, clock=lambda: now[0])
    stick = next(s for s in sources if s.device_id == "log:stick")
    first_due = stick.next_due_ns()
    assert first_due == 7_000_000_000  # anchored at the first query
    assert stick.read(first_due - 1) == []  # not yet
    first = stick.read(first_due)
    assert first and first[-1].type == EV_SYN and first[-1].code == SYN_REPORT
    assert first[0].type == EV_MSC and first[0].code == MSC_SCAN  # row 1: nothing changed
    gaps = [b.t_event_ns - a.t_event_ns for a, b in itertools.pairwise(original)]
    due_times = []
    while True:
        heads = [s for s in sources if s.next_due_ns() not in (None, 0)]
        if not heads:
            break
        (head,) = heads  # exactly one source's row is next at any time
        due = head.next_due_ns()
        due_times.append(due)
        assert head.read(due)
    assert len(due_times) == len(original) - 1
    offsets = [d - first_due for d in due_times]
    expected = [sum(gaps[: i + 1]) for i in range(len(gaps))]
    assert offsets == pytest.approx(expected, abs=1000)
    for source in sources:
        assert source.next_due_ns() == 0
        with pytest.raises(SourceEnded, match="log ended"):
            source.read(now[0] + 10**12)


def test_sources_describe_logged_devices(tmp_path: Path) -> None:
    path, original = record_flight(tmp_path, batches=50)
    sources = open_sources(f"log:{path}")  # the input layer's spec reaches us
    by_id = {s.device_id: s for s in sources}
    assert set(by_id) == {"log:stick", "log:throttle"}
    stick = by_id["log:stick"].info
    assert stick.identity.usb_id == "046d:c215" and stick.kind is DeviceKind.STICK
    assert stick.axes[ABS_X].max == 1023 and stick.axes[ABS_X].fuzz == 3
    assert stick.axes[ABS_X].value == original[0].raw["roll"]
    assert stick.path.startswith("log:") and stick.buttons == (BTN_TRIGGER,)
    assert by_id["log:stick"].key_state() == {BTN_TRIGGER: 0}  # buttons are not replayed


def test_current_state_tracks_replayed_values(tmp_path: Path) -> None:
    path, original = record_flight(tmp_path, batches=80)
    (stick, throttle) = open_log_sources(path, realtime=False)
    far_future = 2**62
    for _ in range(1000):
        try:
            stick.read(far_future)
            throttle.read(far_future)
        except SourceEnded:
            break
    else:
        pytest.fail("replay did not end")
    assert stick.current_state()[ABS_X] == original[-1].raw["roll"]
    assert throttle.current_state()[ABS_THROTTLE] == original[-1].raw["throttle"]


def test_build_steps_emits_only_changes() -> None:
    rows = [
        (0, 2, {"roll": 500, "throttle": 10}),
        (1000, 3, {"roll": 510, "throttle": 10}),
        (2000, 4, {"roll": 510, "throttle": 12}),
        (3000, 5, {"roll": 510, "throttle": 12}),
    ]
    steps = build_timeline_steps(rows, [[("roll", ABS_X)], [("throttle", ABS_THROTTLE)]])
    assert [(s.t_ns, s.device, s.changes) for s in steps] == [
        (0, 0, ()),
        (1000, 0, ((ABS_X, 510),)),
        (2000, 1, ((ABS_THROTTLE, 12),)),
        (3000, 1, ()),  # no change: a frame anyway, on the device that changed last
    ]


def _rewrite_sidecar(path: Path, change) -> None:
    sidecar = path.with_suffix(".json")
    data = json.loads(sidecar.read_text())
    change(data)
    sidecar.write_text(json.dumps(data))


def test_bad_or_missing_sidecar_is_named(tmp_path: Path) -> None:
    path, _ = record_flight(tmp_path, batches=10)
    _rewrite_sidecar(
        path, lambda d: d["role_sources"].update(roll={"device_id": "stick", "code": 9})
    )
    with pytest.raises(
        LogReplayError, match=r"role_sources\.roll: device 'stick' has no axis code 9"
    ):
        open_log_sources(path)
    _rewrite_sidecar(path, lambda d: d.pop("role_sources"))
    with pytest.raises(LogReplayError, match="role_sources: missing"):
        open_log_sources(path)
    _rewrite_sidecar(path, lambda d: d["devices"][0]["axes"][0].update(max=-5))
    with pytest.raises(LogReplayError, match=r"devices\[0\]: axes\[0\]: min 0 must be below max"):
        open_log_sources(path)
    path.with_suffix(".json").unlink()
    with pytest.raises(LogReplayError, match="sidecar not found"):
        open_log_sources(path)
