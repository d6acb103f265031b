"""Calibration wizard (QWizard): choose a device → move every axis to both ends → let go and hold
still → assign functions by moving ("push the stick right", "press the right pedal") → preview
the curves → name the profile and save it for that vendor:product in the user profile dir.

The measuring is `app.core.processing.calibration.CalibrationCapture`'s; the wizard only shows
it. Samples come from `core.add_batch_listener` on the input thread: the listener only appends
the batch to a deque (cheap, thread-safe), and a ≤ 60 Hz timer on the GUI thread feeds the
capture and repaints. Nothing is written until the last page's Save: cancelling at any step
leaves every existing profile file untouched. A device with any number of axes (pedals alone, a
throttle quadrant) can be calibrated on its own; the assignment steps follow its kind and axes.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QTimer, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
    QWizard,
    QWizardPage,
)

from app.core.processing.calibration import (
    CalibrationCapture,
    CalibrationError,
    StepDetection,
    step_instruction,
    steps_for,
)
from app.core.processing.profiles import (
    HAT_CODES,
    MatchRule,
    Profile,
    ProfileError,
    profile_filename,
)
from app.core.types import (
    EV_ABS,
    ONE_SIDED_ROLES,
    ROLE_UNUSED,
    DeviceInfo,
    DeviceKind,
    InputBatch,
)
from app.core.xdg import user_profiles_dir
from app.widgets import theme
from app.widgets.range_bar import RangeBar
from app.widgets.tuning_panel import axis_label, response_curve, role_label
from app.widgets.value_label import MessageLabel

REFRESH_MS = 33  # ≤ 60 Hz page refresh
REST_S = 2.0  # how long the pilot holds still for centre and noise
STEP_PAUSE_S = 0.6  # after a detected step, time to let the control go before the next one
# The control counts as let go when it is back within this share of its span from where the
# step started (a stick or pedal springs back), or has not moved for RELEASE_STILL_S (a
# throttle stays where it was put).
RELEASE_SHARE = 0.2
RELEASE_STILL_S = 1.5
# On the range page an axis shows its measured range only once it moved by this share of its
# kernel range (or twice its fuzz): a resting value — or a stale one from before the device
# first reported — is not a range.
MOVED_SHARE = 0.05
LET_GO_NOTE = "  (let the control go first)"
ROLE_COLOURS = {
    "roll": theme.NORMAL,
    "pitch": theme.FILTERED,
    "yaw": theme.AIRCRAFT,
    "throttle": theme.LIMIT,
    "toe_brake_left": theme.RAW,
    "toe_brake_right": theme.SKY,
}


class _Session:
    """What the pages share: the device, its capture and the input hand-off."""

    def __init__(self, core: Any, clock: Callable[[], int]) -> None:
        self.core = core
        self.clock = clock
        self.device_id: str | None = None
        self.info: DeviceInfo | None = None
        self.base: Profile | None = None
        self.capture: CalibrationCapture | None = None
        self.steps: list[str] = []
        self.pending: deque[InputBatch] = deque(maxlen=20000)
        self.values: dict[int, int] = {}  # latest raw value per axis, for the range bars
        # per axis, (min, max) of the values the device sent since the range page began
        self.received: dict[int, tuple[int, int]] = {}
        self.saved_path: Path | None = None
        self.on_saved: Callable[[Path], None] = lambda path: None

    def on_batch(self, batch: InputBatch) -> None:
        """Input thread: hand the batch over, nothing else (deque.append is atomic)."""
        if batch.device_id == self.device_id:
            self.pending.append(batch)

    def drain(self) -> None:
        capture = self.capture
        pending = self.pending
        values = self.values
        while pending:
            batch = pending.popleft()
            if capture is None:
                continue
            capture.feed_batch(batch)
            if batch.resync is not None:
                changed = list(batch.resync.items())
            else:
                changed = [(e.code, e.value) for e in batch.events if e.type == EV_ABS]
            received = self.received
            for code, value in changed:
                values[code] = value
                seen = received.get(code)
                received[code] = (
                    (value, value) if seen is None else (min(seen[0], value), max(seen[1], value))
                )

    def moved(self, code: int) -> bool:
        """Did this axis move (by MOVED_SHARE of its range) since the range page began?"""
        seen = self.received.get(code)
        if seen is None or self.info is None or code not in self.info.axes:
            return False
        axis = self.info.axes[code]
        threshold = max(MOVED_SHARE * (axis.max - axis.min), 2 * axis.fuzz, 2)
        return seen[1] - seen[0] >= threshold

    def label(self, code: int, profile: Profile | None = None) -> str:
        """ "Roll (ABS_X)": the function in `profile` (default: the device's current one),
        then the raw code."""
        profile = self.base if profile is None else profile
        cfg = profile.axes.get(code) if profile is not None else None
        role = cfg.role if cfg is not None and cfg.role != ROLE_UNUSED else None
        return axis_label(code, role)

    def kind(self) -> str:
        if self.base is not None and self.base.kind:
            return self.base.kind
        return self.info.kind.value if self.info is not None else DeviceKind.OTHER.value

    def profile(self, name: str | None = None) -> Profile:
        assert self.capture is not None and self.info is not None
        profile = self.capture.build_profile(self.base, name)
        usb = self.info.identity.usb_id
        if usb not in profile.match.usb:
            # Saved "for that vendor:product": the id match comes first, names stay as fallback.
            profile = replace(
                profile, match=MatchRule(usb=(usb, *profile.match.usb), names=profile.match.names)
            )
        return profile


def _role_in(profile: Profile | None, code: int) -> str | None:
    cfg = profile.axes.get(code) if profile is not None else None
    return cfg.role if cfg is not None and cfg.role != ROLE_UNUSED else None


def _origin_note(status: Any) -> str:
    origin = getattr(status, "profile_origin", "")
    return {
        "user": " (yours)",
        "shipped": " (shipped with the app; saving makes your own copy)",
        "generic": " (generic: no profile matched this device)",
        "file": " (from --profile)",
    }.get(origin, "")


class DevicePage(QWizardPage):
    def __init__(self, session: _Session, device_id: str | None) -> None:
        super().__init__()
        self._session = session
        self.setTitle("Choose the device")
        self.setSubTitle("Each device is calibrated on its own: stick, throttle or pedals.")
        self.device = QComboBox()
        self._devices = {d.device_id: d for d in session.core.snapshot().devices}
        for d in self._devices.values():
            self.device.addItem(
                f"{d.info.identity.name} ({d.info.identity.usb_id}, {d.info.kind.value})",
                d.device_id,
            )
        if device_id is not None and device_id in self._devices:
            self.device.setCurrentIndex(list(self._devices).index(device_id))
        self.note = QLabel()
        self.note.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.addWidget(self.device)
        layout.addWidget(self.note)
        self.device.currentIndexChanged.connect(self._describe)
        self._describe()

    def _describe(self, *_: object) -> None:
        status = self._devices.get(self.device.currentData())
        if status is None:
            self.note.setText("No device to calibrate: plug one in first.")
            return
        try:
            base = self._session.core.pipeline.profile(status.device_id)
        except KeyError:
            base = None
        axes = ", ".join(
            axis_label(c, _role_in(base, c)) for c in sorted(status.info.axes) if c not in HAT_CODES
        )
        self.note.setText(
            f"Axes: {axes or 'none'}. Current profile: {status.profile_name or 'generic'}"
            f"{_origin_note(status)}. "
            "Nothing is saved until the last page."
        )
        self.completeChanged.emit()

    def isComplete(self) -> bool:
        return self.device.currentData() in self._devices

    def validatePage(self) -> bool:
        s = self._session
        status = self._devices[self.device.currentData()]
        s.device_id = status.device_id
        s.info = status.info
        try:
            s.base = s.core.pipeline.profile(status.device_id)
        except KeyError:
            s.base = None
        s.capture = CalibrationCapture(status.info)
        s.values = {code: axis.value for code, axis in status.info.axes.items()}
        s.steps = steps_for(status.info, s.base)
        s.pending.clear()
        return True


class RangePage(QWizardPage):
    def __init__(self, session: _Session) -> None:
        super().__init__()
        self._session = session
        self.setTitle("Move every axis to both ends")
        self.setSubTitle(
            "Move each control slowly to its stops, both ways (stick all round, twist, "
            "throttle, pedals and toe brakes). The bars grow with the range seen."
        )
        self.bars: dict[int, RangeBar] = {}
        self._layout = QVBoxLayout(self)

    def initializePage(self) -> None:
        s = self._session
        assert s.capture is not None and s.info is not None
        for bar in self.bars.values():
            bar.deleteLater()
        self.bars.clear()
        for code in sorted(s.info.axes):
            if code in HAT_CODES:
                continue
            axis = s.info.axes[code]
            bar = RangeBar(s.label(code), axis.min, axis.max)
            self.bars[code] = bar
            self._layout.addWidget(bar)
        bars = list(self.bars.values())
        for bar in bars:
            bar.align_with(bars)
        s.drain()
        s.received.clear()
        s.capture.begin_range()

    def tick(self) -> None:
        s = self._session
        assert s.capture is not None
        values = s.values
        was = self.isComplete()
        for code, (lo, hi) in s.capture.ranges().items():
            bar = self.bars.get(code)
            if bar is None:
                continue
            if s.moved(code):
                bar.set_range(lo, hi, values.get(code, lo))
            else:
                bar.set_not_moved(values.get(code, lo))
        if self.isComplete() != was:
            self.completeChanged.emit()

    def isComplete(self) -> bool:
        # At least one control moved well; axes nobody moves (an unused slider) do not block.
        return any(bar.complete() for bar in self.bars.values())


class RestPage(QWizardPage):
    def __init__(self, session: _Session, rest_s: float) -> None:
        super().__init__()
        self._session = session
        self._rest_s = rest_s
        self._t_start = 0.0
        self._done = False
        self.setTitle("Let go and hold still")
        self.setSubTitle("Hands and feet off the controls: the centre and the noise are measured.")
        self.countdown = QLabel()
        self.countdown.setObjectName("bigValue")
        self.table = QLabel()
        self.table.setObjectName("value")
        layout = QVBoxLayout(self)
        layout.addWidget(self.countdown)
        layout.addWidget(self.table)
        layout.addStretch(1)

    def initializePage(self) -> None:
        s = self._session
        assert s.capture is not None
        s.drain()
        s.capture.begin_rest()
        self._t_start = time.monotonic()
        self._done = False

    def tick(self) -> None:
        s = self._session
        assert s.capture is not None and s.info is not None
        left = self._rest_s - (time.monotonic() - self._t_start)
        text = "done — press Next" if left <= 0 else f"hold still… {left:.1f} s"
        if self.countdown.text() != text:
            self.countdown.setText(text)
        rest = s.capture.rest()
        proposal = s.capture.build_profile(s.base)
        lines = []
        for code, stats in sorted(rest.items()):
            cfg = proposal.axis(code)
            dz = (
                f"{cfg.dead_zone * 100:.1f} %"
                if cfg is not None and cfg.role != ROLE_UNUSED
                else "—"
            )
            lines.append(
                f"{s.label(code, proposal):<24} centre {stats.centre:8.1f}   noise "
                f"{stats.noise_pp:4d} counts   dead zone {dz}"
            )
        table = "\n".join(lines)
        if self.table.text() != table:
            self.table.setText(table)
        if left <= 0 and not self._done:
            self._done = True
            self.completeChanged.emit()

    def isComplete(self) -> bool:
        return self._done


class AssignPage(QWizardPage):
    def __init__(self, session: _Session) -> None:
        super().__init__()
        self._session = session
        self.setTitle("Assign functions by moving")
        self._index = 0
        self._pause_until = 0.0
        self._step_start: dict[int, int] = {}  # raw values when the current step began
        # after a detection, until the control is let go: (axis code, its value at the step's
        # start, last value seen, when it last moved)
        self._release: tuple[int, int, int, float] | None = None
        self.results: dict[str, StepDetection | None] = {}
        # Reserved height: a longer instruction or the let-go note never moves what is below.
        self.instruction = MessageLabel(3)
        self.instruction.setObjectName("stateReason")
        self.done_list = QLabel()
        self.done_list.setObjectName("value")
        self.skip_button = QPushButton("Skip this step")
        self.skip_button.clicked.connect(self.skip)
        layout = QVBoxLayout(self)
        layout.addWidget(self.instruction)
        layout.addWidget(self.done_list)
        layout.addWidget(self.skip_button)
        layout.addStretch(1)

    def initializePage(self) -> None:
        self._index = 0
        self.results = {}
        self._release = None
        self._pause_until = 0.0
        self._session.drain()
        self._begin()

    def current_role(self) -> str | None:
        steps = self._session.steps
        return steps[self._index] if self._index < len(steps) else None

    def _begin(self) -> None:
        s = self._session
        assert s.capture is not None
        role = self.current_role()
        self._show_results()
        if role is None:
            self.instruction.setText("All functions assigned — press Next to preview.")
            self.skip_button.setEnabled(False)
            self.completeChanged.emit()
            return
        self.skip_button.setEnabled(True)
        self.instruction.setText(self._instruction(role))
        self._start_step(role)

    def _instruction(self, role: str) -> str:
        s = self._session
        return f"Step {self._index + 1} of {len(s.steps)}: {step_instruction(role, s.kind())}"

    def _start_step(self, role: str) -> None:
        s = self._session
        assert s.capture is not None
        self._step_start = dict(s.values)
        s.capture.begin_step(role, +1)

    def waiting_for_let_go(self) -> bool:
        """True while the last detected control has not been let go yet."""
        return self._release is not None

    def skip(self) -> None:
        role = self.current_role()
        if role is not None:
            self.results[role] = None
            self._index += 1
            self._release = None
            self._pause_until = 0.0
            self._begin()

    def _let_go(self, now: float) -> bool:
        """Has the control of the last step been let go? Back near where its step started
        (springs back) or still for RELEASE_STILL_S (stays put), and the pause is over."""
        assert self._release is not None
        s = self._session
        code, start, last, since = self._release
        value = s.values.get(code, last)
        axis = s.info.axes.get(code) if s.info is not None else None
        span = max((axis.max - axis.min) if axis is not None else 1, 1)
        if abs(value - last) > 0.03 * span:  # still moving: restart the stillness clock
            self._release = (code, start, value, now)
            since = now
        if now < self._pause_until:
            return False
        back = abs(value - start) <= RELEASE_SHARE * span
        return back or now - since >= RELEASE_STILL_S

    def tick(self) -> None:
        s = self._session
        assert s.capture is not None
        role = self.current_role()
        now = time.monotonic()
        if role is None:
            return
        if self._release is not None:
            if not self._let_go(now):
                return
            self._release = None
            self.instruction.setText(self._instruction(role))  # the note goes with the wait
            self._start_step(role)  # start from where the control is now
            return
        found = s.capture.detect(s.clock())
        if found is None:
            return
        try:
            self.results[role] = s.capture.accept_step(s.clock())
        except CalibrationError as exc:
            self.instruction.setText(str(exc))
            return
        start = self._step_start.get(found.code, s.values.get(found.code, 0))
        self._index += 1
        self._begin()
        if self.current_role() is not None:
            self._pause_until = now + STEP_PAUSE_S
            value = s.values.get(found.code, start)
            self._release = (found.code, start, value, now)
            self.instruction.setText(self.instruction.text() + LET_GO_NOTE)

    def _show_results(self) -> None:
        lines = []
        for role, found in self.results.items():
            if found is None:
                lines.append(f"{role_label(role):<16} skipped (keeps the current assignment)")
            else:
                inverted = "  inverted" if found.inverted else ""
                lines.append(f"{axis_label(found.code, role):<24}{inverted}")
        self.done_list.setText("\n".join(lines))

    def isComplete(self) -> bool:
        return self.current_role() is None


class PreviewPage(QWizardPage):
    def __init__(self, session: _Session) -> None:
        super().__init__()
        self._session = session
        self.setTitle("Preview")
        self.setSubTitle("The response of each function with the measured range and dead zone.")
        # No context menu, and none built: creating a ViewBox menu and then dropping it can
        # crash in pyqtgraph while another window's views are being torn down.
        self.plot = pg.PlotWidget(background=theme.BACKGROUND, enableMenu=False)
        self.plot.setMouseEnabled(x=False, y=False)
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.plot.addLegend(labelTextColor=theme.TEXT)
        self.summary = QLabel()
        self.summary.setObjectName("value")
        self.problems = QLabel()
        self.problems.setObjectName("error")
        self.problems.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.addWidget(self.plot, 1)
        layout.addWidget(self.summary)
        layout.addWidget(self.problems)

    def initializePage(self) -> None:
        s = self._session
        assert s.capture is not None
        profile = s.profile()
        self.plot.clear()
        lines = []
        for code, cfg in sorted(profile.axes.items()):
            if cfg.role == ROLE_UNUSED:
                continue
            lo = 0.0 if cfg.role in ONE_SIDED_ROLES else -1.0
            xs = np.linspace(lo, 1.0, 201)
            pen = pg.mkPen(ROLE_COLOURS.get(cfg.role, theme.TEXT), width=2.5)
            self.plot.plot(xs, response_curve(cfg, xs), pen=pen, name=axis_label(code, cfg.role))
            cal = cfg.calibration
            rng = "kernel range" if cal is None else f"{cal.min}..{cal.max}"
            centre = "" if cal is None or cal.centre is None else f" centre {cal.centre:g}"
            lines.append(
                f"{axis_label(code, cfg.role):<24} {rng}{centre}  dead zone "
                f"{cfg.dead_zone * 100:.1f} %{'  inverted' if cfg.invert else ''}"
            )
        self.summary.setText("\n".join(lines))
        self.problems.setText("\n".join(s.capture.problems()))


class SavePage(QWizardPage):
    def __init__(self, session: _Session, profiles_dir: Callable[[], Path]) -> None:
        super().__init__()
        self._session = session
        self._profiles_dir = profiles_dir
        self.setTitle("Name and save the profile")
        self.name = QLineEdit()
        self.name.textChanged.connect(self._show_target)
        self.target = QLabel()
        self.target.setWordWrap(True)
        self.error = MessageLabel(2)
        self.error.setObjectName("error")
        form = QFormLayout(self)
        form.addRow("Brand / model", self.name)
        form.addRow("File", self.target)
        form.addRow("", self.error)
        self.setCommitPage(False)

    def initializePage(self) -> None:
        s = self._session
        assert s.info is not None
        base_name = s.base.name if s.base is not None else ""
        default = (
            s.info.identity.name
            if not base_name or base_name.startswith("Generic: ")
            else base_name
        )
        self.name.setText(default)
        self.error.setText("")
        self._show_target()

    def _show_target(self, *_: object) -> None:
        s = self._session
        usb = s.info.identity.usb_id if s.info is not None else ""
        name = self.name.text().strip()
        store = getattr(s.core, "profiles", None)
        if store is not None and name and s.capture is not None and s.info is not None:
            # The device's one user file (the store decides: the wizard, Tuning and
            # `calibrate` all save there), not a second file named after this name.
            path = store.user_path_for(s.profile(name))
        else:
            path = self._profiles_dir() / profile_filename(name)
        self.target.setText(f"{path}  (matches USB {usb})")
        self.completeChanged.emit()

    def isComplete(self) -> bool:
        return bool(self.name.text().strip())

    def validatePage(self) -> bool:
        s = self._session
        name = self.name.text().strip()
        profile = s.profile(name)
        try:
            path = s.core.profiles.save_user_profile(profile)
        except ProfileError as exc:
            self.error.setText("\n".join(exc.problems))
            return False
        s.saved_path = path
        s.on_saved(path)
        # Fly with it at once: the pipeline takes every axis's new config.
        for code, cfg in profile.axes.items():
            if s.info is not None and code in s.info.axes:
                try:
                    s.core.pipeline.update_axis_config(s.device_id, code, cfg)
                except KeyError as exc:
                    self.error.setText(f"saved, but not applied live: {exc}")
        return True


class CalibrationWizard(QWizard):
    """`core`: a CockpitCore (snapshot, pipeline, profiles, add/remove_batch_listener)."""

    profile_saved = Signal(object)  # Path

    def __init__(
        self,
        core: Any,
        device_id: str | None = None,
        *,
        rest_s: float = REST_S,
        clock: Callable[[], int] = time.monotonic_ns,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Calibrate a device")
        self.setWizardStyle(QWizard.WizardStyle.ClassicStyle)
        self.setOption(QWizard.WizardOption.NoBackButtonOnStartPage, True)
        self.resize(760, 560)
        self.session = _Session(core, clock)
        self.session.on_saved = self.profile_saved.emit
        self.device_page = DevicePage(self.session, device_id)
        self.range_page = RangePage(self.session)
        self.rest_page = RestPage(self.session, rest_s)
        self.assign_page = AssignPage(self.session)
        self.preview_page = PreviewPage(self.session)
        self.save_page = SavePage(self.session, user_profiles_dir)
        for page in (
            self.device_page,
            self.range_page,
            self.rest_page,
            self.assign_page,
            self.preview_page,
            self.save_page,
        ):
            self.addPage(page)
        self.setButtonText(QWizard.WizardButton.FinishButton, "Save")
        core.add_batch_listener(self.session.on_batch)
        self._listening = True
        self.timer = QTimer(self)
        self.timer.setInterval(REFRESH_MS)
        self.timer.timeout.connect(self.tick)
        self.timer.start()

    def tick(self) -> None:
        """≤ 60 Hz: feed what the input thread handed over, then refresh the visible page."""
        self.session.drain()
        page = self.currentPage()
        if hasattr(page, "tick") and self.session.capture is not None:
            page.tick()

    def done(self, result: int) -> None:
        self.timer.stop()
        if self._listening:
            self._listening = False
            self.session.core.remove_batch_listener(self.session.on_batch)
        super().done(result)
