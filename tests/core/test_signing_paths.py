"""Signing says what it drops, and the key file is read like every user file (issue 19 case 9,
issue 21 cases 1 and 2).

Real loopback UDP (the vehicle double), real FIFOs and devices; every test here failed on main
before: the key reader blocked on a FIFO and read /dev/zero without end, a 31-byte key became a
passphrase, and an unsigned vehicle was only "no heartbeat"."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.link import LinkError, MavlinkLink, read_signing_key
from app.core.link.signing import MAX_KEY_FILE_BYTES, SignatureDrops, key_from_bytes
from tests.core.vehicle_double import VehicleDouble

REPO = Path(__file__).resolve().parents[2]
KEY = hashlib.sha256(b"cockpit test key").digest()


def _vehicle(key=None) -> VehicleDouble:
    return VehicleDouble(
        None,
        dialect=mavlink,
        follow_sender=False,
        heartbeat=True,
        heartbeat_period=0.1,
        mav_type=mavlink.MAV_TYPE_QUADROTOR,
        autopilot=mavlink.MAV_AUTOPILOT_PX4,
        base_mode=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        custom_mode=3 << 16,
        system_status=mavlink.MAV_STATE_STANDBY,
        key=key,
        poll_s=0.02,
    )


def _wait(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


@pytest.mark.parametrize(
    ("vehicle_key", "words"),
    [
        (
            None,
            "unsigned heartbeats from system 1 at 127.0.0.1:{port} are dropped: the vehicle "
            "is not signing, or uses another key",
        ),
        (
            hashlib.sha256(b"another key").digest(),
            "badly signed heartbeats from system 1 at "
            "127.0.0.1:{port} are dropped: the vehicle signs with another key",
        ),
    ],
    ids=["unsigned vehicle", "another key"],
)
def test_a_signed_link_says_once_which_sender_it_drops_and_why(vehicle_key, words):
    vehicle = _vehicle(vehicle_key)
    events: list[tuple[str, object]] = []
    link = MavlinkLink(f"udpout:127.0.0.1:{vehicle.port}", signing_key=KEY)
    link.add_listener(lambda kind, detail: events.append((kind, detail)))
    link.start()
    try:
        assert _wait(lambda: link.stats().signature_rejects >= 5)
        notices = [str(d) for k, d in events if k == "notice"]
        assert notices == [words.format(port=vehicle.port)]
        counts = link.signature_drops.counts()
        kind = "unsigned" if vehicle_key is None else "badly signed"
        assert counts[f"{kind} from system 1 at 127.0.0.1:{vehicle.port}"] >= 5
        assert not link.vehicle().link_up
    finally:
        link.close()
        vehicle.close()


def test_signature_drops_are_counted_per_sender_within_bounded_memory():
    drops = SignatureDrops()
    for system in range(1, 255):
        for port in range(3):
            mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
            raw = mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)
            drops.note(raw, ("10.0.0.1", 1000 + port))
    assert len(drops.counts()) == 256 and drops.other == 254 * 3 - 256


@pytest.mark.parametrize(
    "data",
    [bytes(31), bytes(range(31)), bytes(33), b"short", b"  seven \n", b"\xff" * 12],
    ids=["31 zero bytes", "31 raw bytes", "33 raw bytes", "5 chars", "7 chars", "not text"],
)
def test_a_key_that_is_neither_32_bytes_nor_an_8_character_passphrase_is_refused(tmp_path, data):
    path = tmp_path / "bad.key"
    path.write_bytes(data)
    with pytest.raises(LinkError) as caught:
        read_signing_key(path)
    text = str(caught.value)
    assert "bad.key" in text and "32 raw bytes or a passphrase of at least 8 characters" in text
    assert "\n" not in text


def test_good_keys_still_read(tmp_path):
    raw = bytes(range(32))
    assert key_from_bytes(raw) == raw
    assert key_from_bytes(b"eight ch\n") == hashlib.sha256(b"eight ch").digest()


def _key_kinds(tmp_path: Path) -> dict[str, Path]:
    fifo = tmp_path / "key.fifo"
    os.mkfifo(fifo)
    sparse = tmp_path / "sparse.key"
    with open(sparse, "wb") as fh:
        fh.truncate(3 << 30)  # 3 GB of holes: read whole on main, and taken as a passphrase
    return {"fifo": fifo, "zero": Path("/dev/zero"), "sparse": sparse, "dir": tmp_path}


@pytest.mark.parametrize("kind", ["fifo", "zero", "sparse", "dir"])
def test_key_file_that_is_a_fifo_a_device_or_huge_is_refused_at_once(tmp_path, kind):
    path = _key_kinds(tmp_path)[kind]
    start = time.monotonic()
    with pytest.raises(LinkError) as caught:
        read_signing_key(path)
    assert time.monotonic() - start < 1.0
    text = str(caught.value)
    assert str(path) in text and "\n" not in text
    if kind == "sparse":
        assert f"limit of {MAX_KEY_FILE_BYTES // 1024} KiB" in text


@pytest.mark.parametrize("kind", ["fifo", "zero"])
def test_bridge_with_a_fifo_or_dev_zero_key_fails_fast_with_one_line(tmp_path, kind):
    path = _key_kinds(tmp_path)[kind]
    start = time.monotonic()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "app",
            "bridge",
            "--mavlink",
            "udpout:127.0.0.1:9",
            "--signing-key",
            str(path),
            "--duration",
            "1",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert time.monotonic() - start < 15
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "not a regular file" in lines[0]


@pytest.mark.parametrize("kind", ["fifo", "zero"])
def test_gui_starts_and_quits_when_the_remembered_key_became_a_fifo(tmp_path, kind):
    path = _key_kinds(tmp_path)[kind]
    settings = tmp_path / "settings.json"
    settings.write_text(
        json.dumps({"mavlink": "udpout:127.0.0.1:9", "signing_key_file": str(path)})
    )
    proc = subprocess.run(
        [sys.executable, "-m", "app", "--quit-after", "1", "--settings", str(settings)],
        cwd=REPO,
        env=dict(os.environ, QT_QPA_PLATFORM="offscreen"),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
