"""PNG report: drawn offscreen, traces in their colours, clear errors."""

from __future__ import annotations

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
