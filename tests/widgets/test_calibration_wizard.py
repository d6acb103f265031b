"""Calibration wizard driven by a scripted input thread (offscreen Qt, no hardware)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import pytest
from PySide6.QtWidgets import QWizard

from app.core import xdg
from app.core.input.demo import DEMO_PEDALS, DEMO_STICK, DEMO_THROTTLE
from app.core.processing.profiles import ProfileStore, generic_profile, load_profile, save_profile
from app.core.types import EV_ABS, DeviceInfo, InputBatch, InputEvent
from app.widgets.calibration_wizard import CalibrationWizard, steps_for

ABS_X, ABS_Y, ABS_RZ = 0x00, 0x01, 0x05


@dataclass
class Status:
    device_id: str
    info: DeviceInfo
    profile_name: str
    state: str = "connected"
    roles: tuple[str, ...] = ()


@dataclass
class Snapshot:
    devices: tuple[Status, ...]


class FakePipeline:
    def __init__(self, profiles):
        self.profiles = profiles
        self.updates = []

    def profile(self, device_id):
        return self.profiles[device_id]

    def update_axis_config(self, device_id, code, config):
        self.updates.append((device_id, code, config))


@dataclass
class FakeCore:
    """The parts of CockpitCore the wizard uses; batches come from a scripted thread."""

    infos: dict[str, DeviceInfo]
    listeners: list = field(default_factory=list)

    def __post_init__(self):
        self.profiles = ProfileStore(xdg.shipped_profiles_dir(), xdg.user_profiles_dir())
        self.pipeline = FakePipeline({d: generic_profile(i) for d, i in self.infos.items()})

    def snapshot(self):
        return Snapshot(
            tuple(Status(d, i, self.pipeline.profile(d).name) for d, i in self.infos.items())
        )

    def add_batch_listener(self, cb):
        self.listeners.append(cb)

    def remove_batch_listener(self, cb):
        self.listeners.remove(cb)


class ScriptedPilot:
    """Sends `InputBatch`es for one device from its own thread, like the input loop does."""

    def __init__(self, core: FakeCore, device_id: str, rest: dict[int, int]):
        self.core = core
        self.device_id = device_id
        self.values = dict(rest)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._tick = 0

    def set(self, **values: int) -> None:
        with self._lock:
            for name, value in values.items():
                self.values[{"x": ABS_X, "y": ABS_Y, "rz": ABS_RZ}[name]] = value

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic_ns()
            self._tick += 1
            with self._lock:
                # One count of noise on every report so rest noise is measurable.
                events = [
                    InputEvent(EV_ABS, code, v + (self._tick % 2), now)
                    for code, v in self.values.items()
                ]
            batch = InputBatch(self.device_id, events, now)
            for cb in list(self.core.listeners):
                cb(batch)
            time.sleep(0.004)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(1.0)


def drive(qtbot, wizard, pilot):
    """Range → rest → assign steps for the demo stick, moving like a pilot would."""
    wizard.next()  # device page → range page
    assert wizard.currentPage() is wizard.range_page
    for x, y, rz in ((20, 500, 512), (1010, 500, 512), (512, 15, 40), (512, 1000, 1000)):
        pilot.set(x=x, y=y, rz=rz)
        qtbot.wait(60)
    pilot.set(x=530, y=498, rz=512)
    qtbot.waitUntil(wizard.range_page.isComplete, timeout=2000)
    bars = wizard.range_page.bars
    assert bars[ABS_X].captured_share() > 0.95
    wizard.next()  # → rest page
    qtbot.waitUntil(wizard.rest_page.isComplete, timeout=3000)
    wizard.next()  # → assign page
    page = wizard.assign_page
    moves = {"roll": {"x": 1000}, "pitch": {"y": 20}, "yaw": {"rz": 950}}
    for role in ("roll", "pitch", "yaw"):
        qtbot.waitUntil(lambda r=role: page.current_role() == r, timeout=3000)
        qtbot.wait(int(0.7 * 1000))  # past the pause between steps
        pilot.set(**moves[role])
        qtbot.waitUntil(lambda r=role: r in page.results, timeout=3000)
        pilot.set(x=530, y=498, rz=512)
    assert page.isComplete()
    wizard.next()  # → preview
    assert wizard.currentPage() is wizard.preview_page
    wizard.next()  # → save page
    assert wizard.currentPage() is wizard.save_page


def test_wizard_writes_profile_with_captured_ranges(qtbot):
    core = FakeCore({"demo:stick": DEMO_STICK})
    wizard = CalibrationWizard(core, "demo:stick", rest_s=0.4)
    qtbot.addWidget(wizard)
    wizard.show()
    saved = []
    wizard.profile_saved.connect(saved.append)
    rest = {ABS_X: 530, ABS_Y: 498, ABS_RZ: 512}
    with ScriptedPilot(core, "demo:stick", rest) as pilot:
        drive(qtbot, wizard, pilot)
        wizard.save_page.name.setText("Test Brand Stick")
        assert wizard.button(QWizard.WizardButton.FinishButton).isVisible()
        wizard.button(QWizard.WizardButton.FinishButton).click()
        assert wizard.save_page.error.text() == ""
        assert wizard.result() == QWizard.DialogCode.Accepted
    assert core.listeners == []  # the wizard unhooked itself from the input thread
    path = xdg.user_profiles_dir() / "test-brand-stick.json"
    assert saved == [path]
    profile = load_profile(path)
    assert profile.name == "Test Brand Stick"
    assert "1209:0001" in profile.match.usb
    x, y, rz = profile.axes[ABS_X], profile.axes[ABS_Y], profile.axes[ABS_RZ]
    assert (x.role, y.role, rz.role) == ("roll", "pitch", "yaw")
    # Ranges as moved (+1 count of scripted noise at the top).
    assert x.calibration.min == 20 and x.calibration.max == 1011
    assert y.calibration.min == 15 and y.calibration.max == 1001
    assert x.calibration.centre == pytest.approx(530, abs=1)
    assert not x.invert and y.invert and not rz.invert  # forward = lower raw Y
    assert 0.0 < x.dead_zone <= 0.1
    # Applied live too.
    assert {(d, c) for d, c, _ in core.pipeline.updates} >= {("demo:stick", ABS_X)}


def test_cancel_keeps_existing_profile_byte_for_byte(qtbot):
    core = FakeCore({"demo:stick": DEMO_STICK})
    path = xdg.user_profiles_dir() / "motion-cockpit-demo-stick.json"
    save_profile(generic_profile(DEMO_STICK), path)
    before = path.read_bytes()
    wizard = CalibrationWizard(core, "demo:stick", rest_s=0.4)
    qtbot.addWidget(wizard)
    wizard.show()
    with ScriptedPilot(core, "demo:stick", {ABS_X: 530, ABS_Y: 498, ABS_RZ: 512}) as pilot:
        drive(qtbot, wizard, pilot)
        wizard.save_page.name.setText("Motion Cockpit Demo Stick")
        wizard.button(QWizard.WizardButton.CancelButton).click()
    assert wizard.result() == QWizard.DialogCode.Rejected
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temp files left
    assert core.listeners == []
    assert core.pipeline.updates == []


def test_steps_follow_the_device():
    assert steps_for(DEMO_STICK, generic_profile(DEMO_STICK)) == ["roll", "pitch", "yaw"]
    assert steps_for(DEMO_THROTTLE, generic_profile(DEMO_THROTTLE)) == ["throttle"]
    pedals = steps_for(DEMO_PEDALS, generic_profile(DEMO_PEDALS))
    assert pedals == ["yaw", "toe_brake_left", "toe_brake_right"]
    assert steps_for(DEMO_PEDALS, None) == ["yaw", "toe_brake_left", "toe_brake_right"]


def test_pedals_alone_can_be_calibrated(qtbot):
    core = FakeCore({"demo:pedals": DEMO_PEDALS})
    wizard = CalibrationWizard(core, "demo:pedals", rest_s=0.3)
    qtbot.addWidget(wizard)
    wizard.show()
    wizard.next()
    assert set(wizard.range_page.bars) == set(DEMO_PEDALS.axes)
    assert wizard.session.steps == ["yaw", "toe_brake_left", "toe_brake_right"]
    wizard.reject()


ABS_THROTTLE = 0x06


def test_axes_are_shown_by_function_then_raw_code(qtbot):
    core = FakeCore({"demo:stick": DEMO_STICK})
    wizard = CalibrationWizard(core, "demo:stick", rest_s=0.3)
    qtbot.addWidget(wizard)
    wizard.show()
    assert "Roll (ABS_X)" in wizard.device_page.note.text()
    wizard.next()
    labels = {code: bar.label() for code, bar in wizard.range_page.bars.items()}
    assert labels[ABS_X] == "Roll (ABS_X)"
    assert labels[ABS_Y] == "Pitch (ABS_Y)"
    assert labels[ABS_RZ] == "Yaw (ABS_RZ)"
    wizard.reject()


def test_range_labels_fit_even_for_wide_kernel_ranges(qtbot):
    from app.widgets.range_bar import RangeBar

    for lo, hi, label in ((0, 16383, "Throttle (ABS_THROTTLE)"),
                          (-32768, 32767, "Right toe brake (ABS_RZ)")):  # fmt: skip
        bar = RangeBar(label, lo, hi)
        qtbot.addWidget(bar)
        bar.resize(bar.minimumSizeHint())
        bar.set_range(lo, hi, hi)  # the widest text: the whole range seen
        assert bar.text_fits(), (label, bar.width())
        assert bar.range_text() == f"{lo}..{hi} / {lo}..{hi}"
    # In the wizard at its default size, in the cockpit's style (its font decides the widths),
    # every bar has room for its text.
    core = FakeCore({"demo:stick": DEMO_STICK})
    wizard = CalibrationWizard(core, "demo:stick", rest_s=0.3)
    wizard.setStyleSheet((xdg.resources_dir() / "cockpit.qss").read_text(encoding="utf-8"))
    qtbot.addWidget(wizard)
    wizard.show()
    wizard.next()
    qtbot.waitUntil(lambda: all(b.width() > 0 for b in wizard.range_page.bars.values()))
    assert all(b.text_fits() for b in wizard.range_page.bars.values())
    wizard.reject()


class ThrottlePilot(ScriptedPilot):
    def set_throttle(self, value: int) -> None:
        with self._lock:
            self.values[ABS_THROTTLE] = value


@pytest.mark.parametrize("rest", [0, 254])  # idle at the low end; or at the high end while
def test_throttle_shows_no_range_until_it_is_moved(qtbot, rest):  # the kernel still says 0
    core = FakeCore({"demo:throttle": DEMO_THROTTLE})
    assert DEMO_THROTTLE.axes[ABS_THROTTLE].value == 0
    wizard = CalibrationWizard(core, "demo:throttle", rest_s=0.3)
    qtbot.addWidget(wizard)
    wizard.show()
    with ThrottlePilot(core, "demo:throttle", {ABS_THROTTLE: rest}) as pilot:
        wizard.next()
        bar = wizard.range_page.bars[ABS_THROTTLE]
        qtbot.waitUntil(lambda: wizard.session.values.get(ABS_THROTTLE, 0) >= rest, timeout=2000)
        qtbot.wait(150)  # several reports of the resting lever (with a count of noise)
        assert bar.captured_share() == 0.0, bar.range_text()
        assert bar.range_text().startswith("move it")
        assert not wizard.range_page.isComplete()
        for value in (rest, 128, 255 - rest):
            pilot.set_throttle(value)
            qtbot.wait(60)
        qtbot.waitUntil(lambda: bar.captured_share() > 0.9, timeout=2000)
        assert not bar.range_text().startswith("move it")
    wizard.reject()


def test_let_the_control_go_note_clears_once_it_is_let_go(qtbot, monkeypatch):
    from app.widgets import calibration_wizard

    # Longer than the test's 0.7 s wait can overshoot on a loaded machine.
    monkeypatch.setattr(calibration_wizard, "RELEASE_STILL_S", 3.0)
    core = FakeCore({"demo:stick": DEMO_STICK})
    wizard = CalibrationWizard(core, "demo:stick", rest_s=0.3)
    qtbot.addWidget(wizard)
    wizard.show()
    rest = {ABS_X: 530, ABS_Y: 498, ABS_RZ: 512}
    with ScriptedPilot(core, "demo:stick", rest) as pilot:
        wizard.next()
        for x, y, rz in ((20, 500, 512), (1010, 500, 512), (512, 15, 40), (512, 1000, 1000)):
            pilot.set(x=x, y=y, rz=rz)
            qtbot.wait(60)
        pilot.set(x=530, y=498, rz=512)
        qtbot.waitUntil(wizard.range_page.isComplete, timeout=2000)
        wizard.next()
        qtbot.waitUntil(wizard.rest_page.isComplete, timeout=3000)
        wizard.next()
        page = wizard.assign_page
        pilot.set(x=1000)  # "push the stick fully right" … and keep holding it
        qtbot.waitUntil(lambda: "roll" in page.results, timeout=3000)
        assert "let the control go first" in page.instruction.text()
        qtbot.wait(700)  # past the pause, still held right: the note stays
        assert page.waiting_for_let_go()
        assert "let the control go first" in page.instruction.text()
        pilot.set(x=530)  # let go: it springs back
        qtbot.waitUntil(lambda: not page.waiting_for_let_go(), timeout=2000)
        assert "let the control go first" not in page.instruction.text()
        assert page.current_role() == "pitch" and "Step 2 of 3" in page.instruction.text()
        # A control that stays where it was put (like a throttle): still counts as let go.
        pilot.set(y=20)
        qtbot.waitUntil(lambda: "pitch" in page.results, timeout=3000)
        assert page.waiting_for_let_go()
        qtbot.waitUntil(lambda: not page.waiting_for_let_go(), timeout=10000)
        assert "let the control go first" not in page.instruction.text()
    wizard.reject()
