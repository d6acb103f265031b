"""Hostile profile files (issue 13 cases 2 and 3): one bad file never stops anything else.

Case 2: a user profile with 200,000 nested `[`, a 5,000-digit integer, a lone surrogate in its
name, and a FIFO named `*.json` in the profiles dir. `bridge`, `devices`, `profile list`,
`profile check` and the GUI's core start still work; each bad file is named once as
`FILE: FIELD: problem`, and left byte-identical.
Case 3: duplicates for one USB id, a broken user file shadowing a shipped one, one user file per
device identity, and listeners that let every panel reload after a save.
Plus hypothesis fuzzing of the profile reader: its own error or a profile, never anything else.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from app.core import xdg
from app.core.processing import profiles as P
from app.core.types import DeviceIdentity, DeviceInfo

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "profiles"
EXTREME_3D = DeviceInfo(
    "/dev/input/event7", DeviceIdentity("Logitech Logitech Extreme 3D", 0x046D, 0xC215, 3, 0x110)
)
T16000M = DeviceInfo(
    "/dev/input/event8", DeviceIdentity("Thrustmaster T.16000M", 0x044F, 0xB10A, 3, 0x111)
)
FAST_S = 2.0  # generous: each hostile file must be refused in well under this


def _profile_doc(name: str = "Mine", usb: str = "046d:c215", roll: str = "ABS_X") -> dict:
    other = "ABS_RZ" if roll == "ABS_X" else "ABS_X"
    return {
        "format": "motion-cockpit-profile",
        "version": 1,
        "name": name,
        "match": {"usb": [usb]},
        "axes": {roll: {"role": "roll"}, other: {"role": "yaw"}},
    }


def _hostile_files(user_dir: Path) -> dict[str, Path]:
    """The four files of case 2; returns name -> path (the FIFO included)."""
    user_dir.mkdir(parents=True, exist_ok=True)
    deep = user_dir / "deep.json"
    deep.write_text("[" * 200_000)
    digits = user_dir / "digits.json"
    doc = _profile_doc("Digits")
    doc["axes"]["ABS_X"]["calibration"] = {"min": 0, "max": "HUGE"}
    digits.write_text(json.dumps(doc).replace('"HUGE"', "1" + "0" * 4999))
    surrogate = user_dir / "surrogate.json"
    surrogate.write_text(json.dumps(_profile_doc("Bad \ud800 name")))  # json escapes it: \ud800
    assert "\\ud800" in surrogate.read_text()
    fifo = user_dir / "fifo.json"
    os.mkfifo(fifo)
    return {"deep": deep, "digits": digits, "surrogate": surrogate, "fifo": fifo}


def _snapshot(files: dict[str, Path]) -> dict[str, bytes]:
    return {k: p.read_bytes() for k, p in files.items() if k != "fifo"}


@pytest.fixture
def hostile_user_dir(isolated_xdg):
    files = _hostile_files(xdg.user_profiles_dir())
    before = _snapshot(files)
    yield files
    assert _snapshot(files) == before  # every bad file left byte-identical
    assert files["fifo"].is_fifo()


def _named_once(text: str, files: dict[str, Path]) -> None:
    for key, path in files.items():
        lines = [line for line in text.splitlines() if str(path) in line]
        assert len(lines) == 1, f"{key}: {lines!r}\n{text}"
    assert "Traceback" not in text


def test_store_names_each_bad_file_once_quickly(hostile_user_dir):
    start = time.monotonic()
    store = P.ProfileStore(SHIPPED, xdg.user_profiles_dir())
    assert time.monotonic() - start < FAST_S * 4
    problems = "\n".join(store.problems)
    _named_once(problems, hostile_user_dir)
    files = hostile_user_dir
    assert f"{files['deep']}: line 1: nested deeper than" in problems
    assert f"{files['digits']}: (file): an integer of 5000 digits" in problems
    assert f"{files['surrogate']}: (file): text with a lone surrogate" in problems
    assert f"{files['fifo']}: (file): is a FIFO (named pipe), not a regular file" in problems
    # Everything else still works: the shipped profile matches the stick.
    assert store.match(EXTREME_3D).name == "Logitech Extreme 3D Pro"


@pytest.mark.parametrize("key", ["deep", "digits", "surrogate", "fifo"])
def test_load_profile_raises_only_profile_error(hostile_user_dir, key):
    start = time.monotonic()
    with pytest.raises(P.ProfileError) as info:
        P.load_profile(hostile_user_dir[key])
    assert time.monotonic() - start < FAST_S
    assert len(info.value.problems) == 1
    assert info.value.problems[0].startswith(f"{hostile_user_dir[key]}: ")


def test_profile_list_and_check_still_work(hostile_user_dir, capsys):
    assert main(["profile", "list"]) == 0
    out = capsys.readouterr().out
    assert "logitech-extreme-3d-pro.json: Logitech Extreme 3D Pro" in out
    _named_once(out, hostile_user_dir)
    assert main(["profile", "list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert sum(1 for e in listed if not e["valid"]) == 4
    paths = [str(p) for p in hostile_user_dir.values()]
    assert main(["profile", "check", str(SHIPPED / "demo-stick.json"), *paths]) == 1
    captured = capsys.readouterr()
    assert "demo-stick.json: ok" in captured.out
    _named_once(captured.err, hostile_user_dir)
    assert "4 of 5 profile file(s) invalid" in captured.err


def test_devices_still_works(hostile_user_dir, tmp_path, capsys):
    empty = tmp_path / "no-input"
    empty.mkdir()
    assert main(["devices", "--input-dir", str(empty)]) == 0
    _named_once(capsys.readouterr().err, hostile_user_dir)


def test_gui_core_starts(hostile_user_dir):
    from app.core.engine import CockpitCore, CoreConfig

    core = CockpitCore(CoreConfig(sources=["demo"]))
    done = threading.Event()
    errors: list[BaseException] = []

    def start() -> None:
        try:
            core.start()
        except BaseException as exc:  # reported by the assertion below
            errors.append(exc)
        finally:
            done.set()

    threading.Thread(target=start, daemon=True).start()
    try:
        assert done.wait(30), "core start hangs"
        assert not errors, errors
        assert len(core.snapshot().devices) == 3  # the demo stick, throttle and pedals
        _named_once("\n".join(core.profiles.problems), hostile_user_dir)
    finally:
        core.stop()


def test_bridge_still_flies(hostile_user_dir, isolated_xdg):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.run(
        [sys.executable, "-m", "app", "bridge", "--source", "demo", "--duration", "1"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "profile 'Motion Cockpit Demo Stick'" in proc.stdout
    _named_once(proc.stdout, hostile_user_dir)


def test_save_refuses_to_replace_a_fifo_without_blocking(hostile_user_dir):
    store = P.ProfileStore(SHIPPED, xdg.user_profiles_dir())
    profile = P.parse_profile(_profile_doc())
    start = time.monotonic()
    with pytest.raises(P.ProfileError, match="left untouched"):
        store.save_user(profile, "fifo.json")
    assert time.monotonic() - start < FAST_S


def test_oversized_profile_is_refused_unread(tmp_path):
    big = tmp_path / "big.json"
    doc = _profile_doc()
    doc["notes"] = "x" * (P.MAX_PROFILE_BYTES + 10)
    big.write_text(json.dumps(doc))
    with pytest.raises(P.ProfileError, match=r"big.json: \(file\): is \d+ bytes, larger than"):
        P.load_profile(big)


def test_non_utf8_file_name_is_printable(tmp_path, capsys):
    user_dir = tmp_path / "user"
    user_dir.mkdir()
    raw = os.path.join(os.fsencode(user_dir), b"bad-\xff.json")
    with open(raw, "wb") as handle:
        handle.write(b"{")
    store = P.ProfileStore(SHIPPED, user_dir)
    (problem,) = store.problems
    assert "bad-\ufffd.json: line 1" in problem
    print(problem)  # must not raise UnicodeEncodeError
    assert main(["profile", "list", "--user-dir", str(user_dir)]) == 0
    assert "bad-\ufffd.json: FAILED TO LOAD" in capsys.readouterr().out


# ---------------------------------------------------------------------- case 3
def _write(path: Path, doc: dict, mtime: float) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    os.utime(path, (mtime, mtime))
    return path


def test_duplicates_for_one_usb_id_are_reported_and_the_newest_wins(tmp_path):
    user_dir = tmp_path / "user"
    now = time.time()
    # "a-..." sorts first (the old rule's winner) but is older.
    old = _write(user_dir / "a-old.json", _profile_doc("Old", roll="ABS_X"), now - 100)
    new = _write(user_dir / "b-new.json", _profile_doc("New", roll="ABS_RZ"), now)
    store = P.ProfileStore(SHIPPED, user_dir)
    found = store.match_entry(EXTREME_3D)
    assert (found.profile.name, found.origin, found.path) == ("New", "user", new)
    assert found.others == (old,)
    (notice,) = store.notices
    assert notice.startswith(f"{old}: match.usb: 046d:c215 is also claimed by {new}")
    assert notice in store.problems
    # Touch the older one: it becomes the newest and wins.
    os.utime(old, (now + 10, now + 10))
    store.reload()
    assert store.match(EXTREME_3D).name == "Old"


def test_profile_list_names_both_duplicate_paths(tmp_path, capsys):
    user_dir = tmp_path / "user"
    now = time.time()
    old = _write(user_dir / "a.json", _profile_doc("Old"), now - 100)
    new = _write(user_dir / "b.json", _profile_doc("New"), now)
    assert main(["profile", "list", "--user-dir", str(user_dir)]) == 0
    out = capsys.readouterr().out
    (line,) = [line for line in out.splitlines() if "also claimed" in line]
    assert str(old) in line and str(new) in line
    assert main(["profile", "list", "--json", "--user-dir", str(user_dir)]) == 0
    listed = {e["path"]: e for e in json.loads(capsys.readouterr().out)}
    assert listed[str(old)]["notices"] == [line.removeprefix("note: ")]
    assert listed[str(new)]["notices"] == []


def test_broken_user_file_shadowing_a_shipped_one_is_reported(tmp_path):
    user_dir = tmp_path / "user"
    user_dir.mkdir()
    broken = user_dir / "logitech-extreme-3d-pro.json"
    broken.write_text('{"format": "motion-cockpit-profile"')
    content = broken.read_bytes()
    store = P.ProfileStore(SHIPPED, user_dir)
    found = store.match_entry(EXTREME_3D)
    assert found.origin == "shipped"  # falls back, but not silently:
    assert any(
        n.startswith(f"{broken}: (file): does not load, so it does not replace the shipped")
        for n in store.notices
    )
    assert broken.read_bytes() == content


def test_match_entry_tells_the_origin(tmp_path):
    store = P.ProfileStore(SHIPPED, tmp_path / "user")
    assert store.match_entry(EXTREME_3D).origin == "shipped"
    unknown = DeviceInfo("/dev/input/event9", DeviceIdentity("Nobody's Stick", 0x1234, 0x5678))
    generic = store.match_entry(unknown)
    assert (generic.origin, generic.path) == ("generic", None)
    assert store.origin_of(unknown) == "generic"
    saved = store.save_user_profile(P.parse_profile(_profile_doc()))
    assert store.match_entry(EXTREME_3D).origin == "user"
    assert store.match_entry(EXTREME_3D).path == saved


def test_one_user_file_per_device_identity(tmp_path):
    """Wizard-style and Tuning-style saves for 044f:b10a land in one file (the issue's
    thrustmaster-t-16000m-fcs.json beside thrustmaster-t16000m.json)."""
    user_dir = tmp_path / "user"
    store = P.ProfileStore(SHIPPED, user_dir)
    shipped = store.match(T16000M)
    assert shipped.source == SHIPPED / "thrustmaster-t16000m.json"
    # The wizard names it after the device; the first save creates the identity's file.
    wizard = P.Profile(
        name="Thrustmaster T.16000M FCS", match=shipped.match, axes=shipped.axes, source=None
    )
    first = store.save_user_profile(wizard)
    # Tuning edits the profile it got from the shipped file, with the shipped file's name.
    tuned = shipped.with_axis(0, P.AxisConfig(role="roll", dead_zone=0.12))
    second = store.save_user_profile(tuned)
    assert second == first
    assert sorted(p.name for p in user_dir.iterdir()) == [first.name]
    assert store.match(T16000M).axes[0].dead_zone == pytest.approx(0.12)
    assert store.user_path_for(tuned) == first


def test_user_path_for_does_not_take_another_devices_file(tmp_path):
    user_dir = tmp_path / "user"
    store = P.ProfileStore(SHIPPED, user_dir)
    theirs = store.save_user_profile(P.parse_profile(_profile_doc("Stick", usb="1111:2222")))
    mine = P.parse_profile(_profile_doc("Stick", usb="3333:4444"))
    path = store.user_path_for(mine)
    assert path != theirs and path.parent == user_dir
    store.save_user_profile(mine)
    assert P.load_profile(theirs).match.usb == ("1111:2222",)


def test_save_listeners_hear_every_save(tmp_path):
    store = P.ProfileStore(SHIPPED, tmp_path / "user")
    heard: list[tuple[Path, str]] = []
    store.add_listener(lambda path, profile: heard.append((path, profile.name)))
    path = store.save_user_profile(P.parse_profile(_profile_doc("First")))
    store.save_user(P.parse_profile(_profile_doc("Second")))
    assert heard == [(path, "First"), (path, "Second")]


# ---------------------------------------------------------------------- fuzz
_json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
_json = st.recursive(
    _json_leaf,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=25,
)
_KEYS = ("format", "version", "name", "match", "axes", "buttons", "kind", "yaw_source", "notes")


@st.composite
def _wrong_profiles(draw) -> dict:
    """Documents shaped like a profile with wrong values in random places."""
    doc = _profile_doc()
    for key in draw(st.lists(st.sampled_from(_KEYS), max_size=4)):
        doc[key] = draw(_json)
    axis = draw(st.sampled_from(["ABS_X", "ABS_RZ", "0x29", "ABS_NOPE"]))
    doc.setdefault("axes", {})
    if isinstance(doc["axes"], dict):
        doc["axes"][axis] = draw(
            st.dictionaries(
                st.sampled_from(
                    ["role", "calibration", "dead_zone", "filter", "curve", "invert", "x"]
                ),
                _json,
                max_size=4,
            )
        )
    return doc


def _load_bytes(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "fuzz.json"
    path.write_bytes(data)
    start = time.monotonic()
    try:
        profile = P.load_profile(path)
    except P.ProfileError as exc:
        assert exc.problems and all(p.startswith(f"{path}: ") for p in exc.problems)
    else:
        assert isinstance(profile, P.Profile)
        P.parse_profile(P.profile_to_dict(profile))  # what loads also writes back loadably
    assert time.monotonic() - start < FAST_S


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=2000))
def test_fuzz_arbitrary_bytes(tmp_path, data):
    _load_bytes(tmp_path, data)


@settings(
    max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(doc=_wrong_profiles())
def test_fuzz_structured_but_wrong(tmp_path, doc):
    _load_bytes(tmp_path, json.dumps(doc).encode())


@settings(max_examples=150, deadline=None)
@given(doc=_wrong_profiles())
def test_fuzz_parse_profile_direct(doc):
    try:
        P.parse_profile(doc)
    except P.ProfileError as exc:
        assert exc.problems


# ---------------------------------------------------------------------- case 3: the panels
class _Core:
    """What the Tuning tab uses of CockpitCore: the pipeline and the profile store."""

    def __init__(self, pipeline, store) -> None:
        self.pipeline = pipeline
        self.profiles = store


def test_tuning_reloads_after_the_wizard_saves_and_never_pushes_old_values(qtbot, tmp_path):
    from app.core.engine import DeviceStatus
    from app.core.processing.pipeline import Pipeline
    from app.widgets.tuning_panel import TuningPanel

    store = P.ProfileStore(SHIPPED, tmp_path / "user")
    shipped = store.match(T16000M)
    info = DeviceInfo(
        T16000M.path,
        T16000M.identity,
        {c: _axis_info(c) for c in shipped.axes},
    )
    pipeline = Pipeline()
    pipeline.attach("tm", info, shipped)
    panel = TuningPanel()
    qtbot.addWidget(panel)
    panel.show()
    panel.set_core(_Core(pipeline, store))
    panel.set_devices((DeviceStatus("tm", info, shipped.name, "connected", ("roll",)),))
    panel.axis.setCurrentIndex(panel.axis.findData(0))
    assert panel.axis_code() == 0
    old_dz = panel.dead_zone.value()
    # The wizard saves a recalibrated profile (what SavePage.validatePage does) and applies it.
    wizard_profile = P.Profile(
        name="Thrustmaster T.16000M FCS",
        match=P.MatchRule(usb=("044f:b10a",)),
        axes={**shipped.axes, 0: P.AxisConfig(role="roll", dead_zone=0.2)},
    )
    saved = store.save_user_profile(wizard_profile)
    for code, cfg in wizard_profile.axes.items():
        pipeline.update_axis_config("tm", code, cfg)
    assert panel.axis_code() == 0  # the same axis stays selected
    # The field shows percent (20 %) of the profile's fraction (0.2).
    assert panel.dead_zone.value() == pytest.approx(20.0) != pytest.approx(old_dz)
    # Editing another field pushes the new dead zone, not the old one.
    pushed = []
    panel.config_changed.connect(lambda device_id, code, cfg: pushed.append(cfg))
    panel.invert.setChecked(not panel.invert.isChecked())
    assert pushed and pushed[-1].dead_zone == pytest.approx(0.2)
    # Tuning's Save writes the wizard's file, not a second one.
    panel.save()
    assert sorted(p.name for p in (tmp_path / "user").iterdir()) == [saved.name]
    assert P.load_profile(saved).axes[0].invert == pushed[-1].invert


def _axis_info(code: int):
    from app.core.types import AxisInfo

    return AxisInfo(code, P.axis_name(code), 0, 16383, 0, 0, 0, 8192)


def test_the_window_names_the_bad_profile_files(hostile_user_dir, qtbot):
    """The GUI starts with the bad files in place and says so on screen: the first problem in
    the message line above the panels, every one of them in its tooltip."""
    from app.main_window import MainWindow, StartOptions
    from app.settings import GuiSettings

    w = MainWindow(GuiSettings(), StartOptions(sources=("demo",)))
    qtbot.addWidget(w)
    try:
        assert w.start_core()
        assert w.startup_label.isVisibleTo(w)
        assert w.startup_label.text().startswith("Profile file problem: ")
        assert "(and 3 more: see the tooltip)" in w.startup_label.text()
        _named_once(w.startup_label.toolTip(), hostile_user_dir)
    finally:
        w.stop_core()
