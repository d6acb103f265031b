"""The SITL fixture's own rules that hold without the autopilots (tests/sitl/ needs them)."""

from __future__ import annotations

from tests.sitl.autopilots import StickStream, sitl_missing_reason


def test_a_clone_without_shared_sitl_skips_with_the_reason(tmp_path):
    reason = sitl_missing_reason(tmp_path / "shared" / "sitl")
    assert reason is not None and "run-px4 is absent" in reason and "docs/sitl.md" in reason
    (tmp_path / "sitl").mkdir()
    for script in ("run-px4", "run-arducopter"):
        path = tmp_path / "sitl" / script
        path.write_text("#!/bin/sh\n")
        path.chmod(0o755)
    assert sitl_missing_reason(tmp_path / "sitl") is None


def test_the_stick_stream_is_an_evemu_recording_the_app_parses(tmp_path):
    from app.core.input.evemu import parse_file

    path = tmp_path / "stick.evemu"
    with open(path, "wb") as sink:
        sticks = StickStream(sink)
        sticks.set(roll=1.0, throttle=1.0)
        sticks.wait_settled()
        sticks.press(0x126)
        sticks.close()
    device, events = parse_file(path)
    assert device.info(str(path)).identity.usb_id == "046d:c215"
    values = {}
    for ev in events:
        if ev.type == 3:
            values[ev.code] = ev.value
    assert values[0x00] == 1023 and values[0x06] == 0  # full right, throttle forward = full
    assert [ev.value for ev in events if ev.type == 1 and ev.code == 0x126] == [1, 0]
