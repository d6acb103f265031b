"""Fuzz every path option with paths that are not what they seem (issue 21).

Each option that names a file or folder (bridge --signing-key, --log, --motion-config,
--profile, --source evemu:, analyze LOG, analyze --report, calibrate evemu:, calibrate -o, and
in-process the GUI's settings file, signing key and log folder) is handed a FIFO, a folder,
/dev/zero, /dev/full, a dangling symlink, a 4,000-character name and a 2,000-deep path. Each
must end within 5 s with one line on stderr and its documented exit code (bridge and calibrate
2, analyze 1; a folder given to --log is a good log folder: exit 0). A FIFO named as an evemu
source is the documented stream: that case is tests/hostile/test_evemu_paths.py (it says it waits
for a writer, and a signal ends the wait). CI runs hypothesis derandomized (tests/conftest.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.core.link import LinkError, read_signing_key
from app.core.logs.session_log import COLUMNS, SessionLog, SessionLogError
from app.settings import GuiSettings, load_settings

REPO = Path(__file__).resolve().parents[2]
KINDS = ("fifo", "folder", "dev_zero", "dev_full", "dangling", "long_name", "deep_path")
BUDGET_S = 5.0


@pytest.fixture(scope="module")
def paths(tmp_path_factory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("paths")
    os.mkfifo(root / "fifo")
    (root / "dangling").symlink_to(root / "nowhere" / "x")
    log = root / "session.csv"
    rows = [",".join([f"0.{i}", str(i), "frame", *[""] * (len(COLUMNS) - 3)]) for i in range(4)]
    log.write_text(",".join(COLUMNS) + "\n" + "\n".join(rows) + "\n")
    return {
        "fifo": str(root / "fifo"),
        "folder": str(root / "folder-that-exists"),
        "dev_zero": "/dev/zero",
        "dev_full": "/dev/full",
        "dangling": str(root / "dangling"),
        "long_name": str(root / ("n" * 4000)),
        "deep_path": str(root.joinpath(*(["d"] * 2000), "x")),
        "log": str(log),
    }


# option -> (argv for a path X, exit code when X is refused, exit code when X is fine)
OPTIONS = {
    "bridge --signing-key": (
        lambda x, p: ["bridge", "--mavlink", "udpout:127.0.0.1:9", "--signing-key", x],
        2,
    ),
    "bridge --log": (lambda x, p: ["bridge", "--duration", "1", "--quiet", "--log", x], 2),
    "bridge --motion-config": (
        lambda x, p: ["bridge", "--motion-out", "udp:127.0.0.1:9", "--motion-config", x],
        2,
    ),
    "bridge --profile": (lambda x, p: ["bridge", "--profile", x], 2),
    "bridge --source evemu:": (lambda x, p: ["bridge", "--source", f"evemu:{x}"], 2),
    "analyze LOG": (lambda x, p: ["analyze", x], 1),
    "analyze --report": (lambda x, p: ["analyze", p["log"], "--report", x], 1),
    "calibrate evemu:": (lambda x, p: ["calibrate", f"evemu:{x}"], 2),
    "calibrate -o": (lambda x, p: ["calibrate", "demo", "-o", x], 2),
}
STREAMS = {"bridge --source evemu:", "calibrate evemu:"}
CASES = [(o, k) for o in OPTIONS for k in KINDS if not (o in STREAMS and k == "fifo")]


def _prepare(kind: str, paths: dict[str, str]) -> str:
    if kind == "folder":
        Path(paths["folder"]).mkdir(exist_ok=True)
    return paths[kind]


@settings(
    max_examples=45,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(case=st.sampled_from(CASES))
def test_fuzz_every_cli_path_option(paths, case):
    option, kind = case
    argv, refused = OPTIONS[option]
    target = _prepare(kind, paths)
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "app", *argv(target, paths)],
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=30,
    )
    elapsed = time.monotonic() - start
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    fine = option == "bridge --log" and kind == "folder"
    assert elapsed < BUDGET_S, (option, kind, elapsed)
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    if fine:
        assert proc.returncode == 0 and not lines, proc.stderr
        return
    assert proc.returncode == refused, (option, kind, proc.returncode, proc.stderr)
    assert len(lines) == 1, (option, kind, proc.stderr)


def _gui_settings_file(path: str) -> str:
    loaded, problems = load_settings(Path(path))
    assert loaded == GuiSettings()
    assert len(problems) <= 1  # a missing file is a first start: defaults, nothing to say
    return problems[0] if problems else ""


def _gui_signing_key(path: str) -> str:
    problem = GuiSettings(mavlink="udpin:127.0.0.1:14550", signing_key_file=path)
    return problem.signing_key_problem()


def _key(path: str) -> str:
    with pytest.raises(LinkError) as caught:
        read_signing_key(path)
    return str(caught.value)


def _log_folder(path: str) -> str:
    log = SessionLog(Path(path))
    try:
        log.open({})
    except SessionLogError as exc:
        return str(exc)
    log.close()
    return ""


READERS = {
    "GUI settings file": _gui_settings_file,
    "GUI signing key": _gui_signing_key,
    "link signing key": _key,
    "GUI / bridge log folder": _log_folder,
}


@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("kind", KINDS)
def test_every_in_process_reader_answers_each_kind_in_one_line(paths, reader, kind):
    target = _prepare(kind, paths)
    start = time.monotonic()
    message = READERS[reader](target)
    assert time.monotonic() - start < BUDGET_S
    assert "\n" not in message
    if reader == "GUI / bridge log folder" and kind == "folder":
        assert message == ""
    elif reader != "GUI settings file" or kind not in ("dangling", "deep_path"):
        assert message, (reader, kind)
