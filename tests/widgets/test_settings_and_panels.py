"""GUI settings file, tuning panel maths, session-log playback model, connections panel."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.core.logs.session_log import COLUMNS
from app.core.processing.profiles import AxisConfig, CurveConfig
from app.settings import GuiSettings, load_settings, save_settings, settings_path
from app.widgets.connections_panel import ConnectionsPanel
from app.widgets.playback import LogPlayback, PlaybackError
from app.widgets.tuning_panel import parse_points, response_curve


def test_settings_round_trip_in_xdg_config(isolated_xdg):
    s = GuiSettings(mavlink="udpin:127.0.0.1:14550", send_mode="fixed", fixed_hz=30.0)
    path = save_settings(s)
    assert path == settings_path()
    assert str(path).startswith(str(isolated_xdg / "xdg-config"))
    loaded, problems = load_settings()
    assert problems == [] and loaded == s
    assert [p.name for p in path.parent.iterdir()] == ["settings.json"]  # no temp file left


def test_settings_bad_values_fall_back_and_are_named(tmp_path):
    path = tmp_path / "settings.json"
    path.write_text(json.dumps({"protocol": "smoke", "rate_cap_hz": "fast", "mavlink": "tcp:x:1"}))
    loaded, problems = load_settings(path)
    assert loaded.protocol == "manual-control" and loaded.rate_cap_hz is None
    assert loaded.mavlink == "tcp:x:1"  # good fields are kept
    assert any("protocol" in p and str(path) in p for p in problems)
    assert any("rate_cap_hz" in p for p in problems)
    path.write_text("{not json")
    loaded, problems = load_settings(path)
    assert loaded == GuiSettings() and "not valid JSON" in problems[0]


def test_response_curve_uses_dead_zone_expo_and_invert():
    xs = np.linspace(-1, 1, 201)
    cfg = AxisConfig(role="roll", dead_zone=0.1, curve=CurveConfig(type="expo", expo=0.5))
    ys = response_curve(cfg, xs)
    assert np.all(ys[np.abs(xs) <= 0.1] == 0.0)
    assert ys[-1] == pytest.approx(1.0) and ys[0] == pytest.approx(-1.0)
    assert np.all(np.diff(ys) >= -1e-12)  # monotonic
    inverted = response_curve(AxisConfig(role="roll", invert=True), xs)
    assert inverted == pytest.approx(-xs)
    throttle = response_curve(AxisConfig(role="throttle", invert=True), np.array([0.0, 1.0]))
    assert throttle.tolist() == [1.0, 0.0]


def test_parse_points_names_the_bad_pair():
    assert parse_points("0,0 0.5,0.25  1,1") == ((0.0, 0.0), (0.5, 0.25), (1.0, 1.0))
    with pytest.raises(ValueError, match=r"0\.5"):
        parse_points("0,0 0.5 1,1")


def write_log(path, rows):
    lines = [",".join(COLUMNS)]
    for t, roll, safety in rows:
        cells = dict.fromkeys(COLUMNS, "")
        cells.update(t_s=f"{t}", seq="1", row="frame", roll_norm=f"{roll}", roll_final=f"{roll}")
        cells.update(safety=safety)
        lines.append(",".join(cells[c] for c in COLUMNS))
    path.write_text("\n".join(lines) + "\n")


def test_playback_positions_and_windows(tmp_path):
    log = tmp_path / "session.csv"
    write_log(
        log, [(10.0 + i * 0.1, i / 10, "ENGAGED" if i > 4 else "DISENGAGED") for i in range(11)]
    )
    pb = LogPlayback.open(log)
    assert pb.duration_s == pytest.approx(1.0)
    pb.seek(0.55, now_s=100.0)
    assert pb.values_at_position()["roll"] == pytest.approx(0.5)
    assert pb.values_at_position()["pitch"] == 0.0  # absent role
    assert pb.safety_at_position() == "ENGAGED"
    x, raw, final = pb.window("roll", 0.3)
    assert x.max() <= 0 and x.min() >= -0.3 and len(x) == 3
    assert raw.tolist() == pytest.approx([0.3, 0.4, 0.5]) and final.tolist() == raw.tolist()
    pb.set_playing(True, now_s=100.0)
    pb.advance(now_s=100.2)
    assert pb.position_s == pytest.approx(0.75)
    pb.advance(now_s=105.0)
    assert pb.position_s == pytest.approx(1.0) and not pb.playing
    assert pb.roles_present() == frozenset({"roll"})


def test_playback_refuses_empty_log(tmp_path):
    log = tmp_path / "empty.csv"
    log.write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(PlaybackError, match="no frame rows"):
        LogPlayback.open(log)
    with pytest.raises(PlaybackError, match="no such file"):
        LogPlayback.open(tmp_path / "missing.csv")


def test_connections_panel_emits_edited_settings(qtbot):
    panel = ConnectionsPanel(GuiSettings())
    qtbot.addWidget(panel)
    panel.url.setText("  udpin:127.0.0.1:14550 ")
    panel.protocol.setCurrentText("rc-override")
    with qtbot.waitSignal(panel.apply_requested, timeout=1000) as blocker:
        panel.apply_button.click()
    s = blocker.args[0]
    assert s.mavlink == "udpin:127.0.0.1:14550" and s.protocol == "rc-override"


def test_motion_settings_round_trip_and_validation(tmp_path):
    rig = tmp_path / "rig.json"
    rig.write_text("{}")
    s = GuiSettings(motion_out="serial:/dev/ttyUSB0,115200", motion_config=str(rig))
    assert s.problems() == []
    assert s.motion_config_path() == rig
    path = save_settings(s, tmp_path / "settings.json")
    loaded, problems = load_settings(path)
    assert problems == [] and loaded.motion_out == s.motion_out
    assert loaded.motion_config == str(rig)
    assert GuiSettings().motion_config_path() is None  # empty = the shipped default rig

    bad = GuiSettings(motion_out="tcp:127.0.0.1:4123", motion_config=str(tmp_path / "gone.json"))
    problems = bad.problems()
    assert any(p.startswith("motion_out:") and "udp:HOST:PORT" in p for p in problems)
    assert any(p.startswith("motion_config:") and "gone.json" in p for p in problems)


def test_bad_motion_settings_in_the_file_fall_back_and_are_named(tmp_path):
    path = tmp_path / "settings.json"
    path.write_text(
        json.dumps(
            {
                "motion_out": "udp:127.0.0.1:99999",
                "motion_config": str(tmp_path / "missing-rig.json"),
                "mavlink": "udpin:127.0.0.1:14550",
            }
        )
    )
    loaded, problems = load_settings(path)
    assert loaded.motion_out == "" and loaded.motion_config == ""
    assert loaded.mavlink == "udpin:127.0.0.1:14550"
    assert any("motion_out" in p and "99999" in p and str(path) in p for p in problems)
    assert any("motion_config" in p and "missing-rig.json" in p for p in problems)


def test_connections_panel_edits_motion_output(qtbot, tmp_path):
    panel = ConnectionsPanel(GuiSettings(motion_out="udp:127.0.0.1:4123"))
    qtbot.addWidget(panel)
    assert panel.motion_out.text() == "udp:127.0.0.1:4123"
    assert "udp:HOST:PORT" in panel.motion_out.toolTip()
    assert "serial:DEVICE,BAUD" in panel.motion_out.toolTip()
    assert "default rig" in panel.motion_config.toolTip()
    rig = tmp_path / "rig.json"
    rig.write_text("{}")
    panel.motion_out.setText(" serial:/dev/ttyUSB0,57600 ")
    panel.motion_config.setText(str(rig))
    with qtbot.waitSignal(panel.apply_requested, timeout=1000) as blocker:
        panel.apply_button.click()
    s = blocker.args[0]
    assert s.motion_out == "serial:/dev/ttyUSB0,57600" and s.motion_config == str(rig)


def test_connections_panel_refuses_bad_motion_fields(qtbot, tmp_path):
    panel = ConnectionsPanel(GuiSettings())
    qtbot.addWidget(panel)
    emitted = []
    panel.apply_requested.connect(emitted.append)
    panel.motion_out.setText("serial:/dev/ttyUSB0")
    panel.motion_config.setText(str(tmp_path / "nope.json"))
    panel.apply_button.click()
    assert emitted == []
    assert "serial:DEVICE,BAUD" in panel.status.text()
    assert "nope.json" in panel.status.text()
