"""Fixtures of the real-autopilot tests (tests/sitl/autopilots.py has the machinery): every
test here is marked `sitl` and skips, saying why, where ../shared/sitl is absent."""

from __future__ import annotations

import pytest

from tests.sitl.autopilots import KINDS, AutopilotPool, sitl_missing_reason


def pytest_collection_modifyitems(config, items):
    reason = sitl_missing_reason()
    for item in items:
        if "tests/sitl/" in item.nodeid.replace("\\", "/"):
            item.add_marker(pytest.mark.sitl)
            if reason is not None:
                item.add_marker(pytest.mark.skip(reason=reason))


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """The module's running autopilot(s); always stopped at the end, also after a failure."""
    autopilots = AutopilotPool(tmp_path_factory.mktemp("sitl"))
    try:
        yield autopilots
    finally:
        autopilots.stop_all()


@pytest.fixture(scope="module", params=KINDS)
def kind(request):
    """The autopilot a scenario runs against: tests are grouped by it, so one running
    autopilot serves every test of the module that can reuse it."""
    return request.param
