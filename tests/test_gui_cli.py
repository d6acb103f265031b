"""`motion-cockpit` (the GUI command): arguments, the screenshot run, start-up time."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from PySide6.QtGui import QImage

from app.cli import build_parser

TREE = Path(__file__).resolve().parents[1]


def test_demo_implies_fly_and_flags_parse():
    args = build_parser().parse_args(["--demo"])
    assert args.demo and args.fly is None  # run_gui turns None + --demo into flying
    args = build_parser().parse_args(["--demo", "--no-fly", "--source", "evemu:x.evemu"])
    assert args.fly is False and args.source == ["evemu:x.evemu"]
    args = build_parser().parse_args(["--screenshot", "a.png", "--quit-after", "2.5"])
    assert args.screenshot == Path("a.png") and args.quit_after == 2.5


def test_bad_screenshot_name_is_refused(capsys):
    from app.commands.gui import run_gui

    args = build_parser().parse_args(["--demo", "--screenshot", "shot.jpg"])
    assert run_gui(args) == 2
    assert "give a .png file" in capsys.readouterr().err


def test_screenshot_writes_png_of_the_real_window(tmp_path):
    shot = tmp_path / "cockpit.png"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run(
        [sys.executable, "-m", "app", "--demo", "--screenshot", str(shot), "--quit-after", "2"],
        cwd=TREE,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = QImage(str(shot))
    assert (image.width(), image.height()) == (1600, 1000)
    # A real window, not a blank grab: the E-STOP red and the horizon sky are both in it.
    colours = {image.pixelColor(x, y).name() for x in range(0, 1600, 8) for y in range(0, 1000, 8)}
    assert len(colours) > 50
    assert "#c81414" in colours  # E-STOP button
    up = re.search(r"window up in ([0-9.]+) s", proc.stdout)
    assert up is not None, proc.stdout
    assert float(up.group(1)) < 5.0  # generous bound; measured ~0.6 s on the 2-core CI box


def test_motion_and_tab_flags_parse():
    args = build_parser().parse_args(
        ["--motion-out", "udp:127.0.0.1:4123", "--motion-config", "rig.json", "--tab", "Motion"]
    )
    assert args.motion_out == "udp:127.0.0.1:4123"
    assert args.motion_config == "rig.json" and args.tab == "Motion"
    args = build_parser().parse_args([])
    assert args.motion_out is None and args.motion_config is None and args.tab is None


def test_unknown_tab_is_refused_with_the_names(tmp_path):
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    command = [sys.executable, "-m", "app", "--demo", "--tab", "cockpit", "--quit-after", "0"]
    proc = subprocess.run(
        [*command, "--settings", str(tmp_path / "settings.json")],
        cwd=TREE,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "--tab 'cockpit': no such tab" in proc.stderr
    assert "'Motion'" in proc.stderr and "'Connections'" in proc.stderr


def test_no_display_says_what_to_do_instead():
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")
    }
    proc = subprocess.run(
        [sys.executable, "-m", "app"], cwd=TREE, env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2
    assert "no display" in proc.stderr and "motion-cockpit bridge" in proc.stderr


# ---------------------------------------------------------------- first start: xcb libraries
def _loader_without(*absent: str):
    def load(soname: str) -> object:
        if soname in absent:
            raise OSError(f"{soname}: cannot open shared object file: No such file or directory")
        return object()

    return load


def test_missing_xcb_library_is_named_with_the_install_lines():
    from app.platform_check import check_xcb

    message = check_xcb({"DISPLAY": ":0"}, _loader_without("libxcb-cursor.so.0"))
    assert "libxcb-cursor.so.0" in message
    assert "apt-get install libxcb-cursor0" in message
    assert "dnf install xcb-util-cursor" in message and "pacman -S xcb-util-cursor" in message
    assert check_xcb({"DISPLAY": ":0"}, _loader_without()) == ""  # all there: nothing to say
    # Two missing that come from one Arch/Fedora package: one line each, the package once.
    both = check_xcb({"DISPLAY": ":0"}, _loader_without("libGL.so.1", "libEGL.so.1"))
    assert "apt-get install libgl1 libegl1" in both
    assert "pacman -S libglvnd\n" in both


def test_xcb_check_only_when_qt_will_use_xcb():
    from app.platform_check import check_xcb, uses_xcb

    nothing = _loader_without(*(f"lib{n}" for n in ("xcb.so.1", "xcb-cursor.so.0")))
    assert check_xcb({"QT_QPA_PLATFORM": "offscreen", "DISPLAY": ":0"}, nothing) == ""
    assert check_xcb({"QT_QPA_PLATFORM": "wayland"}, nothing) == ""
    wayland_session = {
        "DISPLAY": ":0",
        "WAYLAND_DISPLAY": "wayland-0",
        "XDG_SESSION_TYPE": "wayland",
    }
    assert not uses_xcb(wayland_session)
    assert uses_xcb({"DISPLAY": ":0"})
    assert uses_xcb({"QT_QPA_PLATFORM": "xcb;wayland"})
    assert uses_xcb({"QT_QPA_PLATFORM": "xcb:display=:1"})
    assert not uses_xcb({})


def test_run_gui_prints_the_message_and_exits_before_qt(monkeypatch, capsys):
    import app.platform_check as platform_check
    from app.commands.gui import run_gui

    monkeypatch.delenv("QT_QPA_PLATFORM", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(platform_check, "_load", _loader_without("libxcb-icccm.so.4"))
    assert run_gui(build_parser().parse_args(["--demo"])) == 3
    err = capsys.readouterr().err
    assert err.count("motion-cockpit:") == 1  # one message, not Qt's abort
    assert "libxcb-icccm.so.4" in err and "apt-get install libxcb-icccm4" in err


def test_xcb_table_covers_what_the_installed_wheel_links():
    """Every system library the wheel's xcb plugin links against (ldd) is in the table, so a
    PySide6 upgrade that needs a new one fails here rather than on a user's first start."""
    import shutil

    import PySide6

    from app.platform_check import XCB_LIBRARIES

    ldd = shutil.which("ldd")
    assert ldd is not None, "ldd (libc-bin) is needed to check the table"
    qt = Path(PySide6.__file__).parent / "Qt"
    needed: set[str] = set()
    for binary in [
        qt / "plugins/platforms/libqxcb.so",
        *sorted((qt / "lib").glob("libQt6XcbQpa.so*")),
    ]:
        out = subprocess.run([ldd, str(binary)], capture_output=True, text=True, timeout=30).stdout
        for line in out.splitlines():
            name = line.strip().split(" ", 1)[0]
            target = line.split("=>", 1)[1].strip() if "=>" in line else ""
            if name.startswith("lib") and "PySide6" not in target and not name.startswith("libQt6"):
                needed.add(name)
    # The X11 / xcb / GL family is what a bare system lacks; libc and friends are everywhere.
    known = {lib.soname for lib in XCB_LIBRARIES}
    direct = {n for n in needed if n.startswith(("libxcb", "libxkb", "libX11", "libGL.", "libEGL"))}
    assert direct, out  # ldd did list them: the check above is not vacuous
    assert direct - known == set()


def test_size_option_parses_and_refuses_too_small(capsys):
    import pytest

    assert build_parser().parse_args(["--size", "1024x600"]).size == (1024, 600)
    assert build_parser().parse_args(["--size", "3840X2160"]).size == (3840, 2160)
    for bad in ("800x480", "wide", "1024"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["--size", bad])
        assert "at least 1024x600" in capsys.readouterr().err


def test_hidpi_screenshot_is_rendered_at_device_pixels(tmp_path):
    """QT_SCALE_FACTOR=2: a 1024x600 window gives a 2048x1200 picture drawn at that
    resolution (text and horizon edges vary inside 2x2 pixel blocks), not a blown-up one."""
    import numpy as np

    shot = tmp_path / "hidpi.png"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", QT_SCALE_FACTOR="2")
    command = [sys.executable, "-m", "app", "--demo", "--size", "1024x600", "--quit-after", "2"]
    proc = subprocess.run(
        [*command, "--settings", str(tmp_path / "s.json"), "--screenshot", str(shot)],
        cwd=TREE,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    image = QImage(str(shot)).convertToFormat(QImage.Format.Format_Grayscale8)
    assert (image.width(), image.height()) == (2048, 1200)
    rows = np.frombuffer(image.constBits(), dtype=np.uint8).reshape(1200, image.bytesPerLine())
    pixels = rows[:, :2048].astype(int)
    # Not a nearest-neighbour blow-up: detail inside 2x2 blocks (measured 0.06; a blow-up: 0).
    blocks = pixels.reshape(600, 2, 1024, 2)
    assert (blocks != blocks[:, :1, :, :1]).any(axis=(1, 3)).mean() > 0.01
    # Not a smooth (blurred) one: hard edges from one pixel to the next (measured 0.006 of the
    # neighbour pairs jump by > 120 grey levels; a bilinear 2x upscale of the 1x picture: 0).
    assert (np.abs(np.diff(pixels, axis=1)) > 120).mean() > 0.003
