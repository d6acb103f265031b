"""The session log's issue 22 columns: the aux and gimbal roles (`<role>_raw/_norm/_final`),
MANUAL_CONTROL's aux fields as sent (`mc_aux1`..`mc_aux6`) and RC override channels 9-18;
the analyzer and the replay read them, and a log written before them still reads and replays
(docs/log-format.md)."""

from __future__ import annotations

import csv
import logging
import random
from pathlib import Path

import pytest
from processing_devices import abs_, batch
from test_pipeline_hotas import HAT1Y, INFO, RX, RY, X, _profile

from app.core.input.log_replay import open_log_sources
from app.core.input.loop import InputLoop
from app.core.link.payload import RcChannelMap, manual_control_payload, rc_override_payload
from app.core.logs.analysis import read_log
from app.core.logs.session_log import COLUMNS, SessionLog, device_to_dict
from app.core.processing.pipeline import Pipeline
from app.core.types import AUX_ROLES, EXTRA_ROLES, FrameResult, InputBatch

BASE_NS = 10_000_000_000
MS = 1_000_000
NEW_COLUMNS = [
    c for c in COLUMNS
    if c.split("_")[0] in ("aux1", "aux2", "aux3", "aux4", "aux5", "aux6", "gimbal")
    or c.startswith("mc_aux") or c in {f"rc_ch{i}" for i in range(9, 19)}
]


def record(directory: Path, protocol: str = "manual-control", n: int = 120):
    """A HOTAS session through the real pipeline, logged with what the link would send."""
    rng = random.Random(3)
    pipeline = Pipeline(clock=lambda: 0)
    pipeline.attach("h", INFO, _profile())
    log = SessionLog(directory, clock=lambda: BASE_NS)
    path = log.open({
        "devices": [device_to_dict("h", INFO)],
        "role_sources": {
            role: {"device_id": d, "code": c} for role, (d, c) in pipeline.role_sources().items()
        },
    })
    rc_map = RcChannelMap().with_extra({"aux1": 5, "aux2": 12, "gimbal_pitch": 7})
    state = {X: 512, RX: 128, RY: 0, HAT1Y: 0}
    frames, payloads = [], []
    t = BASE_NS
    for k in range(n):
        t += rng.randint(2, 9) * MS
        code = rng.choice((X, RX, RY, HAT1Y)) if k else RX
        top, low = (1, -1) if code == HAT1Y else (1023 if code == X else 255, 0)
        value = state[code]
        while value == state[code]:
            value = max(low, min(top, value + rng.randint(-30, 30) if code != HAT1Y
                                 else rng.choice((-1, 0, 1))))
        state[code] = value
        frame = pipeline.process(batch("h", t, abs_(code, value)))
        if protocol == "manual-control":
            payload = manual_control_payload(frame)
        else:
            payload = rc_override_payload(frame, rc_map)
        frames.append(frame)
        payloads.append(payload)
        result = FrameResult(frame, "sent", t + MS, protocol=protocol, payload=payload)
        log.write_frame(frame, result, "ENGAGED", None)
    log.close()
    return path, frames, payloads


def test_aux_and_gimbal_roles_and_what_was_sent_are_logged_and_read(tmp_path):
    path, frames, payloads = record(tmp_path)
    data = read_log(path)
    assert not data.warnings, data.warnings
    assert data.frames == len(frames)
    for i, (frame, payload) in enumerate(zip(frames, payloads, strict=True)):
        for role in EXTRA_ROLES:
            logged = data.column(f"{role}_final")[i]
            if role in frame.aux:
                assert logged == pytest.approx(frame.aux[role], abs=1e-6), (i, role)
            else:
                assert logged != logged, (i, role)  # empty: nothing gives it
        for role in AUX_ROLES:
            logged = data.column(f"mc_{role}")[i]
            if role in payload:
                assert logged == payload[role], (i, role)
            else:
                assert logged != logged
    assert data.column("aux1_raw")[-1] == frames[-1].raw["aux1"]
    # The shipped HOTAS profile gives aux1-aux4 and both gimbal roles; aux5/6 stay empty.
    assert set(frames[-1].aux) >= {"aux1", "aux2", "gimbal_pitch"}
    assert all(v != v for v in data.column("mc_aux5"))


def test_rc_channels_9_to_18_are_logged_for_rc_override(tmp_path):
    path, _frames, payloads = record(tmp_path, protocol="rc-override", n=30)
    data = read_log(path)
    assert not data.warnings, data.warnings
    assert [int(v) for v in data.column("rc_ch12")] == [p["ch12"] for p in payloads]
    assert all(v != v for v in data.column("rc_ch13"))  # not mapped: not sent


def _replay(path: Path):
    pipeline = Pipeline(clock=lambda: 0)
    frames, events = [], []

    def on_batch(b: InputBatch) -> None:
        frame = pipeline.process(b)
        if frame is not None:
            frames.append(frame)

    loop = InputLoop(on_batch, events.append, stale_after_s=1000.0)
    sources = open_log_sources(path, realtime=False)
    for source in sources:
        loop.add_source(source)
        pipeline.attach(source.device_id, source.info, _profile())
    for _ in range(10_000):
        loop.run_once(0.0)
        if any(e.kind == "lost" for e in events):
            break
    return frames


def test_replay_reproduces_the_aux_and_gimbal_axes_and_skips_button_driven_roles(
    tmp_path, caplog
):
    path, original, _ = record(tmp_path)
    with caplog.at_level(logging.INFO):
        replayed = _replay(path)
    assert len(replayed) == len(original)
    for before, after in zip(original, replayed, strict=True):
        for role in ("aux1", "aux2", "gimbal_pitch"):
            assert after.aux[role] == pytest.approx(before.aux[role], abs=2e-6), role
        assert after.roll == pytest.approx(before.roll, abs=2e-6)
    # aux4 comes from two buttons (button_axes): buttons are not replayed, neither is it.
    assert "aux4 comes from buttons" in caplog.text


def _strip_new_columns(path: Path) -> Path:
    """The same log as a version without issue 22's columns would have written it."""
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name not in NEW_COLUMNS]
    old = path.with_name("old-" + path.name)
    with old.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        for row in rows:
            writer.writerow([row[i] for i in keep])
    sidecar = path.with_suffix(".json")
    old.with_suffix(".json").write_text(sidecar.read_text())
    return old


def test_a_log_from_before_the_aux_columns_reads_and_replays_its_flight_roles(tmp_path, caplog):
    path, original, _ = record(tmp_path)
    old = _strip_new_columns(path)
    assert "aux1_final" not in old.read_text().splitlines()[0]
    data = read_log(old)
    assert not data.warnings, data.warnings  # nothing missed: those columns are optional
    assert data.column("aux1_final").size == len(original)
    with caplog.at_level(logging.WARNING):
        replayed = _replay(old)
    assert len(replayed) == len(original)
    for before, after in zip(original, replayed, strict=True):
        assert after.roll == pytest.approx(before.roll, abs=2e-6)
    assert "no aux1_raw column (an older log)" in caplog.text


def test_the_event_rows_keep_their_place_with_the_wider_row(tmp_path):
    log = SessionLog(tmp_path, clock=lambda: BASE_NS)
    path = log.open({})
    log.note_event("armed", "seen in the heartbeat")
    log.close()
    with path.open(newline="") as f:
        header, row = list(csv.reader(f))[:2]
    assert len(row) == len(header)
    assert dict(zip(header, row, strict=True))["event"] == "armed"
