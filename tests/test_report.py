"""PNG report: drawn offscreen, traces in their colours, clear errors."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from PySide6.QtGui import QImage

from app.core.logs.analysis import analyze_file
from app.core.logs.session_log import SessionLog
from app.core.types import ControlFrame, FrameResult
from app.report import FINAL_COLOUR, NORM_COLOUR, ReportError, envelope, render_report

BASE_NS = 3_000_000_000


def write_log(directory: Path, n: int = 500) -> Path:
    log = SessionLog(directory, clock=lambda: BASE_NS)
    path = log.open({})
    for i in range(n):
        norm = 0.8 * math.sin(i / 40)
        frame = ControlFrame(
            roll=norm * 0.7, pitch=0.0, yaw=0.0, throttle=i / n, buttons=0,
            t_event_ns=BASE_NS + i * 4_000_000, seq=i + 1,
            raw={"roll": int(512 + norm * 511), "throttle": i},
            normalised={"roll": norm, "throttle": i / n},
        )  # fmt: skip
        result = FrameResult(frame, "sent", frame.t_event_ns + (400 + i) * 1000, payload={})
        log.write_frame(frame, result, "ENGAGED" if i < 400 else "FAILSAFE", None)
    log.close()
    return path


def colour_pixels(image: QImage, colour) -> int:
    target = colour.rgb() & 0xFFFFFF
    step = 2
    return sum(
        1
        for y in range(0, image.height(), step)
        for x in range(0, image.width(), step)
        if image.pixel(x, y) & 0xFFFFFF == target
    )


def test_report_draws_traces_histogram_and_timeline(tmp_path: Path) -> None:
    data, result = analyze_file(write_log(tmp_path))
    out = render_report(data, result, tmp_path / "r.png", width=1200)
    image = QImage(str(out))
    assert not image.isNull()
    assert image.width() == 1200
    assert image.height() > 600  # two controls with data (roll, throttle) + histogram + timeline
    assert colour_pixels(image, NORM_COLOUR) > 50
    assert colour_pixels(image, FINAL_COLOUR) > 200  # trace + histogram bars


def test_envelope_keeps_extremes_per_column() -> None:
    import numpy as np

    t = np.linspace(0.0, 1.0, 10_001)
    y = np.zeros_like(t)
    y[5000] = 0.9  # a one-sample spike must survive the reduction to 100 columns
    cols, lo, hi = envelope(t, y, 0.0, 1.0, 100)
    assert len(cols) == 100
    assert hi.max() == pytest.approx(0.9) and lo.min() == 0.0
    assert hi[49] == pytest.approx(0.9)


def test_no_frames_and_unwritable_path_raise_report_error(tmp_path: Path) -> None:
    empty = SessionLog(tmp_path / "empty", clock=lambda: BASE_NS)
    empty_path = empty.open({})
    empty.close()
    data, result = analyze_file(empty_path)
    with pytest.raises(ReportError, match="no readable frame rows"):
        render_report(data, result, tmp_path / "x.png")
    data, result = analyze_file(write_log(tmp_path, 50))
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ReportError, match="file/sub"):
        render_report(data, result, blocker / "sub" / "r.png")


@pytest.mark.parametrize(
    ("lo", "hi"),
    [(0.0, 1237.0), (0.0, 1.0), (0.0, 0.3), (3.2, 47.9), (0.0, 1500.0), (0.0, 7.0), (0.0, 95.0),
     (0.0, 2400.0), (-0.75, 0.75), (12.0, 12.04), (0.0, 86_400.0)],
)  # fmt: skip
def test_histogram_ticks_are_round_1_2_5_values(lo: float, hi: float) -> None:
    from app.report import nice_ticks

    ticks = nice_ticks(lo, hi)
    assert 3 <= len(ticks) <= 11, ticks
    assert all(lo - 1e-9 <= t <= hi + 1e-9 for t in ticks)
    steps = {round(b - a, 12) for a, b in itertools.pairwise(ticks)}
    assert len(steps) == 1, ticks  # evenly spaced
    step = steps.pop()
    mantissa = step / 10 ** math.floor(math.log10(step))
    assert round(mantissa, 6) in (1.0, 2.0, 5.0), (step, ticks)
    for t in ticks:
        assert abs(t / step - round(t / step)) < 1e-6  # on multiples of the step
        assert f"{t:g}" == f"{round(t / step) * step:.10g}"  # no 0.30000000000000004 labels
    assert ticks[0] - lo < step + 1e-9 and hi - ticks[-1] < step + 1e-9


def test_histogram_ticks_for_the_old_quarter_values() -> None:
    """The axis used to be labelled at quarters of the top value (0, 309, 619, 928, 1237 µs)."""
    from app.report import nice_ticks

    assert nice_ticks(0.0, 1237.0) == [0.0, 200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0]
    assert nice_ticks(0.0, 1.0) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]


# ------------------------------------------------------ issue 19 case 10, issue 20 item 11
def write_story_log(directory: Path, latency_us: int | None = 420) -> Path:
    """A flight: climbs armed to ~20 m, loses the link, is e-stopped, falls, disarms.
    `latency_us` constant: p50, p95 and p99 all fall on one value (their labels compete)."""
    from app.core.types import VehicleState

    log = SessionLog(directory, clock=lambda: BASE_NS)
    path = log.open({})
    story = {
        100: ("arm_requested", "operator"),
        104: ("arm_refused", "vehicle says: PreArm: Gyros inconsistent"),
        150: ("arm_requested", "operator"),
        155: ("armed", "seen in the heartbeat"),
        600: ("link_lost", "no message from the vehicle for 1.5 s"),
        620: ("link_up", "vehicle system 1 (px4), mode POSCTL, armed"),
        700: ("vehicle_changed", "system 1 rebooted"),
        800: ("estop", "SIGUSR1"),
        806: ("estop_confirmed", "vehicle disarmed (seen in its heartbeat)"),
        807: ("failsafe", "stick lost: land"),
        808: ("failsafe_end", "landed"),
    }
    for i in range(1000):
        t_ns = BASE_NS + i * 20_000_000
        armed = 155 <= i < 806
        alt = (
            0.0 if i < 200 else min(20.0, (i - 200) * 0.1) if i < 800 else max(0.0, 20 - (i - 800))
        )
        frame = ControlFrame(0.0, 0.0, 0.0, 0.3, 0, t_ns, i + 1, normalised={"throttle": 0.3})
        vehicle = VehicleState(link_up=True, armed=armed, alt_m=alt, t_heartbeat_ns=1)
        sent = FrameResult(frame, "sent", t_ns + (latency_us or 0) * 1000, payload={})
        log.write_frame(frame, sent if latency_us else None, "ENGAGED", vehicle)
        if i in story:
            log._clock = lambda t=t_ns: t  # the event at this frame's time
            log.note_event(*story[i])
            log._clock = lambda: BASE_NS
    log.close()
    return path


def near_pixels(image: QImage, colour, within: int = 40) -> int:
    r0, g0, b0 = colour.red(), colour.green(), colour.blue()
    count = 0
    for y in range(0, image.height(), 2):
        for x in range(0, image.width(), 2):
            p = image.pixel(x, y)
            r, g, b = (p >> 16) & 0xFF, (p >> 8) & 0xFF, p & 0xFF
            if abs(r - r0) + abs(g - g0) + abs(b - b0) <= within:
                count += 1
    return count


def overlaps(rects) -> list:
    return [
        (a[1], b[1])
        for a, b in itertools.combinations(rects, 2)
        if a[2].intersected(b[2]).width() > 0.5 and a[2].intersected(b[2]).height() > 0.5
    ]


def test_report_draws_altitude_armed_and_the_story_events(tmp_path: Path) -> None:
    from app.report import ALT_COLOUR, ARMED_FILL, STORY_MARKS

    data, result = analyze_file(write_story_log(tmp_path))
    drawn: list = []
    out = render_report(data, result, tmp_path / "story.png", width=1400, drawn=drawn)
    image = QImage(str(out))
    assert near_pixels(image, ALT_COLOUR) > 100  # the altitude trace (antialiased)
    assert colour_pixels(image, ARMED_FILL) > 2000  # the armed stretch, shaded
    vehicle = [d for d in drawn if d[0] == "vehicle"]
    texts = " | ".join(d[1] for d in vehicle)
    for kind in ("link_lost", "arm_refused", "estop", "vehicle_changed", "failsafe"):
        assert STORY_MARKS[kind][0] in texts, texts
    # Events 0.02-0.12 s apart at 806-808: labels on rows of their own, never on top of another.
    assert overlaps(vehicle) == [], overlaps(vehicle)
    assert all(d[2].left() >= 0 and d[2].right() <= image.width() for d in drawn)
    assert "link losses" in " ".join(d[1] for d in drawn if d[0] == "title")


def test_histogram_labels_never_overlap(tmp_path: Path) -> None:
    """p50, p95 and p99 on one value, next to the "peak" note at the left edge (constant small
    latency): every label measured and placed apart; the same with latencies at the right."""
    for latency in (3, 420):
        data, result = analyze_file(write_story_log(tmp_path / str(latency), latency))
        drawn: list = []
        render_report(data, result, tmp_path / f"h{latency}.png", width=900, drawn=drawn)
        hist = [d for d in drawn if d[0] == "histogram"]
        assert {"p50", "p95", "p99"} <= {d[1].split()[0] for d in hist}, hist
        assert overlaps(hist) == [], overlaps(hist)
        assert overlaps(drawn) == [], overlaps(drawn)  # nor across sections


def test_a_log_without_vehicle_columns_still_reads_counts_and_draws(tmp_path: Path) -> None:
    """A log written by another tool (or trimmed) with no veh_* columns: counted and drawn."""
    path = tmp_path / "old.csv"
    rows = ["t_s,seq,row,roll_norm,roll_final,safety,event,detail"]
    rows += [f"{i * 0.02:.6f},{i + 1},frame,0.1,0.1,ENGAGED,," for i in range(200)]
    rows.append("2.000000,,event,,,,link_lost,no vehicle heartbeat for 3.0 s")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    data, result = analyze_file(path)
    assert result.story.link_losses == 1 and result.story.link_losses_armed == 0
    drawn: list = []
    render_report(data, result, tmp_path / "old.png", width=900, drawn=drawn)
    texts = [d[1] for d in drawn if d[0] == "vehicle"]
    assert "no vehicle telemetry in this log" in texts
    assert any(t.startswith("link lost") for t in texts)
