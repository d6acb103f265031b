"""`motion-cockpit devices`: plain cause + fix when there is nothing to show, valid JSON."""

from __future__ import annotations

import errno
import json
import sys
from pathlib import Path

from app import cli
from app.core.input import devices

sys.path.insert(0, str(Path(__file__).parent / "core"))  # the evdev test doubles live there

from evdev_fakes import fake_pedals, fake_stick


def test_no_input_dir_prints_cause_and_fix_and_exits_0(tmp_path, capsys):
    rc = cli.main(["devices", "--input-dir", str(tmp_path / "no-input")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "does not exist" in out and "udev" in out


def test_permission_denied_names_eacces_and_udev_rule(tmp_path, capsys, monkeypatch):
    (tmp_path / "event0").touch()

    def deny(path):
        raise PermissionError(errno.EACCES, "Permission denied", path)

    monkeypatch.setattr(devices, "_open_input_device", deny)
    rc = cli.main(["devices", "--input-dir", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "EACCES" in out and "70-motion-cockpit.rules" in out and "input' group" in out


def test_json_output_is_valid_and_lists_devices(tmp_path, capsys, monkeypatch):
    (tmp_path / "event4").touch()
    monkeypatch.setattr(devices, "_open_input_device", lambda p: fake_pedals(path=p))
    rc = cli.main(["devices", "--json", "--input-dir", str(tmp_path)])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0
    [dev] = doc["devices"]
    assert dev["usb_id"] == "044f:b679" and dev["kind"] == "pedals"
    assert [a["name"] for a in dev["axes"]] == ["ABS_X", "ABS_Y", "ABS_Z"]
    assert dev["profile"]  # a shipped profile or the generic fallback, by name
    assert doc["message"] == ""


def test_table_output_shows_kind_and_axes(tmp_path, capsys, monkeypatch):
    (tmp_path / "event1").touch()
    monkeypatch.setattr(devices, "_open_input_device", lambda p: fake_stick(path=p))
    assert cli.main(["devices", "--input-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "stick" in out and "046d:c215" in out and "THROTTLE 0..255" in out


def test_json_with_no_devices_is_still_valid(tmp_path, capsys):
    assert cli.main(["devices", "--json", "--input-dir", str(tmp_path / "none")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["devices"] == [] and "does not exist" in doc["message"]
