"""`motion-cockpit record`: writes an evemu file our parser reads back, event for event."""

from __future__ import annotations

import sys
from pathlib import Path

from app import cli
from app.commands import record
from app.core.input import devices, evemu
from app.core.types import EV_ABS, EV_SYN, SYN_REPORT

sys.path.insert(0, str(Path(__file__).parent / "core"))  # the evdev test doubles live there

from evdev_fakes import fake_pedals


def test_record_writes_a_replayable_evemu_file(tmp_path):
    dev = fake_pedals()
    dev.send((EV_ABS, 2, 600), (EV_SYN, SYN_REPORT, 0), (EV_ABS, 2, 640), (EV_SYN, SYN_REPORT, 0))
    out = tmp_path / "pedals.evemu"
    count = record.record(dev, str(out), duration_s=0.2)
    assert count == 4
    desc, events = evemu.parse_file(out)
    assert (desc.vendor, desc.product, desc.name) == (0x044F, 0xB679, "Thrustmaster T-Rudder")
    assert desc.absinfo[2] == (0, 1023, 3, 63, 0)
    assert [(e.type, e.code, e.value) for e in events] == [
        (EV_ABS, 2, 600),
        (EV_SYN, SYN_REPORT, 0),
        (EV_ABS, 2, 640),
        (EV_SYN, SYN_REPORT, 0),
    ]
    assert events[0].t_ns == 0
    dev.close()


def test_record_unknown_device_says_what_exists(tmp_path, capsys, monkeypatch):
    (tmp_path / "event0").touch()
    monkeypatch.setattr(devices, "_open_input_device", lambda p: fake_pedals(path=p))
    rc = cli.main(["record", "x52", "-o", str(tmp_path / "o.evemu"), "--input-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no device matches 'x52'" in err and "044f:b679" in err
