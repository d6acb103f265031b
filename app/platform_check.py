"""First start: find the system libraries Qt's xcb platform plugin needs before Qt tries to load it.

The PySide6 wheels bring Qt but not the X11 helper libraries its xcb plugin links against. When
one is missing, Qt aborts with its own text ("could not load the Qt platform plugin xcb"), which
names neither the library nor the package. `missing_xcb_libraries()` tries each library the way
the dynamic loader will (`ctypes.CDLL` by soname) and `missing_libraries_message()` turns the
missing ones into one message with the install line for Debian/Ubuntu, Fedora and Arch.

The set is the direct dependencies of PySide6's `plugins/platforms/libqxcb.so` and
`lib/libQt6XcbQpa.so.6` outside the wheel (`ldd` on PySide6 6.x); `tests/test_platform_check.py`
compares it with `ldd` on the installed wheel so an upgrade that needs a new library is noticed.
Never imports Qt.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SystemLibrary:
    soname: str
    debian: str  # Debian / Ubuntu package
    fedora: str
    arch: str


XCB_LIBRARIES: tuple[SystemLibrary, ...] = (
    SystemLibrary("libxcb.so.1", "libxcb1", "libxcb", "libxcb"),
    SystemLibrary("libxcb-cursor.so.0", "libxcb-cursor0", "xcb-util-cursor", "xcb-util-cursor"),
    SystemLibrary("libxcb-icccm.so.4", "libxcb-icccm4", "xcb-util-wm", "xcb-util-wm"),
    SystemLibrary("libxcb-image.so.0", "libxcb-image0", "xcb-util-image", "xcb-util-image"),
    SystemLibrary("libxcb-keysyms.so.1", "libxcb-keysyms1", "xcb-util-keysyms", "xcb-util-keysyms"),
    SystemLibrary("libxcb-randr.so.0", "libxcb-randr0", "libxcb", "libxcb"),
    SystemLibrary("libxcb-render.so.0", "libxcb-render0", "libxcb", "libxcb"),
    SystemLibrary(
        "libxcb-render-util.so.0",
        "libxcb-render-util0",
        "xcb-util-renderutil",
        "xcb-util-renderutil",
    ),
    SystemLibrary("libxcb-shape.so.0", "libxcb-shape0", "libxcb", "libxcb"),
    SystemLibrary("libxcb-shm.so.0", "libxcb-shm0", "libxcb", "libxcb"),
    SystemLibrary("libxcb-sync.so.1", "libxcb-sync1", "libxcb", "libxcb"),
    SystemLibrary("libxcb-util.so.1", "libxcb-util1", "xcb-util", "xcb-util"),
    SystemLibrary("libxcb-xfixes.so.0", "libxcb-xfixes0", "libxcb", "libxcb"),
    SystemLibrary("libxcb-xkb.so.1", "libxcb-xkb1", "libxcb", "libxcb"),
    SystemLibrary("libxkbcommon.so.0", "libxkbcommon0", "libxkbcommon", "libxkbcommon"),
    SystemLibrary(
        "libxkbcommon-x11.so.0", "libxkbcommon-x11-0", "libxkbcommon-x11", "libxkbcommon-x11"
    ),
    SystemLibrary("libX11.so.6", "libx11-6", "libX11", "libx11"),
    SystemLibrary("libX11-xcb.so.1", "libx11-xcb1", "libX11-xcb", "libx11"),
    SystemLibrary("libGL.so.1", "libgl1", "libglvnd-glx", "libglvnd"),
    SystemLibrary("libEGL.so.1", "libegl1", "libglvnd-egl", "libglvnd"),
    SystemLibrary("libfontconfig.so.1", "libfontconfig1", "fontconfig", "fontconfig"),
    SystemLibrary("libfreetype.so.6", "libfreetype6", "freetype", "freetype2"),
    SystemLibrary("libglib-2.0.so.0", "libglib2.0-0", "glib2", "glib2"),
    SystemLibrary("libgthread-2.0.so.0", "libglib2.0-0", "glib2", "glib2"),
    SystemLibrary("libdbus-1.so.3", "libdbus-1-3", "dbus-libs", "dbus"),
)


def _load(soname: str) -> object:
    return ctypes.CDLL(soname)


def uses_xcb(environ: Mapping[str, str] | None = None) -> bool:
    """True when Qt will load the xcb plugin: QT_QPA_PLATFORM says xcb (first choice), or it is
    unset, an X display is set and this is not a Wayland session (where Qt 6 picks wayland)."""
    env = os.environ if environ is None else environ
    platform = env.get("QT_QPA_PLATFORM", "").strip()
    if platform:
        # "xcb", "xcb:display=:1" or a fallback list "xcb;wayland": the first entry wins.
        return platform.split(";")[0].split(":")[0].strip() == "xcb"
    wayland = bool(env.get("WAYLAND_DISPLAY")) and env.get("XDG_SESSION_TYPE") == "wayland"
    return bool(env.get("DISPLAY")) and not wayland


def missing_xcb_libraries(loader: Callable[[str], object] | None = None) -> list[SystemLibrary]:
    """The libraries of `XCB_LIBRARIES` that `loader` (default: `ctypes.CDLL`) cannot load."""
    loader = loader or _load
    missing = []
    for library in XCB_LIBRARIES:
        try:
            loader(library.soname)
        except OSError:
            missing.append(library)
    return missing


def _unique(names: list[str]) -> str:
    return " ".join(dict.fromkeys(names))


def missing_libraries_message(missing: list[SystemLibrary]) -> str:
    """One message: which libraries are missing and the install line for each distribution."""
    sonames = ", ".join(lib.soname for lib in missing)
    return (
        f"motion-cockpit: the cockpit window needs system libraries that are not installed: "
        f"{sonames} (Qt's xcb platform plugin cannot load without them).\n"
        f"  Debian / Ubuntu: sudo apt-get install {_unique([m.debian for m in missing])}\n"
        f"  Fedora:          sudo dnf install {_unique([m.fedora for m in missing])}\n"
        f"  Arch:            sudo pacman -S {_unique([m.arch for m in missing])}\n"
        "Headless, `motion-cockpit bridge` flies without the window."
    )


def check_xcb(
    environ: Mapping[str, str] | None = None,
    loader: Callable[[str], object] | None = None,
) -> str:
    """The message to print when Qt's xcb plugin would fail to load; "" when all is there or
    Qt will not use xcb (offscreen, wayland)."""
    if not uses_xcb(environ):
        return ""
    missing = missing_xcb_libraries(loader)
    return missing_libraries_message(missing) if missing else ""
