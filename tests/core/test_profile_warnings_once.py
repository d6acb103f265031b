"""A profile that does not fit its device (an axis the device lacks, a calibration outside its
range) is said once, not at every replug: a loose USB cable that drops the stick ten times in a
flight must not bury the log and the GUI's stderr under ten copies of the same line. A new
problem (another profile, another device) is still said."""

from __future__ import annotations

import logging

from test_pipeline_hotas import HOTAS, INFO, _profile

from app.core.engine import CockpitCore, CoreConfig


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records
            if r.name == "app.core.engine" and r.levelno >= logging.WARNING]


def test_the_same_profile_problem_is_said_once_across_replugs(caplog):
    axes = dict(HOTAS["axes"])
    axes["ABS_THROTTLE"] = {"role": "aux5"}  # the test HOTAS has no ABS_THROTTLE
    misfit = _profile(axes=axes)
    core = CockpitCore(CoreConfig(sources=[]))
    core._forced.append(misfit)
    caplog.set_level(logging.INFO, logger="app.core.engine")
    core._attach("h", INFO)
    first = _warnings(caplog)
    assert len(first) == 1 and "ABS_THROTTLE" in first[0] and "no such axis" in first[0], first
    # Unplugged and plugged in again (a new node, the same device), three times.
    for _ in range(3):
        core.pipeline.detach("h")
        core._attach("h", INFO)
    assert _warnings(caplog) == first
    assert core.pipeline.devices() == ["h"]  # still attached each time, using what fits


def test_a_new_problem_is_still_said(caplog):
    axes = dict(HOTAS["axes"])
    axes["ABS_THROTTLE"] = {"role": "aux5"}
    core = CockpitCore(CoreConfig(sources=[]))
    core._forced.append(_profile(axes=axes))
    caplog.set_level(logging.INFO, logger="app.core.engine")
    core._attach("h", INFO)
    # The user's edited profile now also lacks ABS_BRAKE: that one is new and is said.
    axes["ABS_BRAKE"] = {"role": "aux6"}
    core._forced[0] = _profile(axes=axes)
    core._attach("h", INFO)
    said = _warnings(caplog)
    assert len(said) == 2, said
    assert "ABS_BRAKE" in said[1] and "ABS_THROTTLE" not in said[1], said
