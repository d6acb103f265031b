"""Test-wide settings: Qt renders offscreen (no screen on CI), XDG dirs point at a temp dir."""

import os
import signal

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

# A runner started in the background by a non-interactive shell (`cmd &`) ignores SIGINT, and
# every program a test starts would inherit that (Python then installs no Ctrl-C handler): the
# tests of Ctrl-C and of the signals a command gets back need the terminal's default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import pytest
from hypothesis import settings

# On CI the property and fuzz tests try the same examples on every run, so a red run is a
# regression, never the luck of the draw; elsewhere they draw new ones each run and keep
# finding (a failure found either way is pinned with @example and fixed).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(autouse=True)
def isolated_xdg(tmp_path, monkeypatch):
    """Keep user profiles, settings and logs of a test out of the real home directory."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg-config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg-data"))
    return tmp_path
