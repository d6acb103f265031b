"""Test-wide settings: Qt renders offscreen (no screen on CI), XDG dirs point at a temp dir."""

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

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
