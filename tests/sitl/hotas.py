"""The Saitek X52 of tests/fixtures/saitek-x52-hotas.evemu as a fake evdev device flown by an
in-process CockpitCore, for the issue 22 tests against the real autopilots."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from app.core.engine import CockpitCore, CoreConfig
from app.core.input import evemu
from app.core.input.evdev_source import EvdevSource
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, SafetyState
from tests.core.evdev_fakes import FakeInputDevice
from tests.sitl.autopilots import wait_until

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "fixtures" / "saitek-x52-hotas.evemu"
X52_PROFILE = REPO / "profiles" / "saitek-x52.json"
ABS_Z, ABS_RX, ABS_RY, ABS_THROTTLE = 0x02, 0x03, 0x04, 0x06
BTN_TRIGGER, BTN_THUMB = 0x120, 0x121


def x52_profile(tmp_path: Path, buttons: dict[str, dict]) -> Path:
    """The shipped X52 profile with these button bindings added."""
    data = json.loads(X52_PROFILE.read_text())
    data["buttons"].update(buttons)
    path = tmp_path / "x52-test.json"
    path.write_text(json.dumps(data))
    return path


class X52:
    """The fake X52 and the core that flies it, on the tap's URL; moves axes in steps the
    profile's spike rejection (0.5 of the range per sample) lets through."""

    def __init__(self, url: str, profile: Path) -> None:
        desc, events = evemu.parse_file(FIXTURE)
        first = {e.code: e.value for e in events[:8] if e.type == EV_ABS}
        self.rest = [(e.type, e.code, e.value) for e in events[:8] if e.type in (EV_ABS, EV_KEY)]
        axes = {
            code: (lo, hi, fuzz, flat, first.get(code, min(max(0, lo), hi)))
            for code, (lo, hi, fuzz, flat, _res) in desc.absinfo.items()
        }
        self.values = dict(first)
        self.device = FakeInputDevice(
            name=desc.name, vendor=desc.vendor, product=desc.product, axes=axes,
            keys=sorted(desc.bits[EV_KEY]),
        )
        self.results: list[str] = []
        self.core = CockpitCore(CoreConfig(sources=[], mavlink=url, profile_paths=[profile]))
        self.core.add_listener(self._on_event)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _on_event(self, kind: str, payload) -> None:
        if kind == "command_result":
            self.results.append(str(payload))

    def start(self) -> X52:
        self.core.start()
        self.core.add_source(EvdevSource(self.device))
        self._thread = threading.Thread(target=self.core.run_input, args=(self._stop,))
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.core.wake()
        if self._thread is not None:
            self._thread.join(timeout=3)
        self.core.stop()

    def send_rest(self) -> None:
        self.device.send(*self.rest, (EV_SYN, SYN_REPORT, 0))

    def move(self, code: int, target: int, step: int = 40) -> None:
        """The axis to `target` in steps of at most `step` raw units, one report per 20 ms
        (a hand moving it, as the evemu stream of the other tests does)."""
        now = self.values.get(code, 0)
        while now != target:
            now = now + max(-step, min(step, target - now))
            self.device.send((EV_ABS, code, now), (EV_SYN, SYN_REPORT, 0))
            time.sleep(0.02)
        self.values[code] = now

    def press(self, code: int) -> None:
        self.device.send((EV_KEY, code, 1), (EV_SYN, SYN_REPORT, 0))
        self.device.send((EV_KEY, code, 0), (EV_SYN, SYN_REPORT, 0))

    def engage(self) -> None:
        core = self.core
        wait_until(lambda: core.link.vehicle().link_up, 30.0, "PX4's heartbeat on the link")
        self.send_rest()
        wait_until(lambda: core.snapshot().frame is not None, 5.0, "the first frame")
        deadline = time.monotonic() + 20.0
        while core.safety.state is not SafetyState.ENGAGED and time.monotonic() < deadline:
            core.engage()
            time.sleep(0.1)  # the neutral check holds 300 ms; asked again until it engages
        assert core.safety.state is SafetyState.ENGAGED, core.safety.reason


def wire_steady(tap, seconds: float) -> bool:
    """The MANUAL_CONTROL sticks on the wire have not changed for `seconds`."""
    now = time.monotonic()
    msgs = tap.messages("MANUAL_CONTROL", now - seconds - 0.5)
    if not msgs or msgs[0].t > now - seconds:
        return False
    sticks = {(m.msg.x, m.msg.y, m.msg.z, m.msg.r) for m in msgs}
    return len(sticks) == 1


