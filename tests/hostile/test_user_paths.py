"""Paths that are not what they seem (issue 21 cases 4-8, 10, 11): each option that names a
file or folder, given the wrong kind of thing, says so in one line with a documented exit code.

Each test here failed on main: a 2,000-deep --log ended in a RecursionError, --report FIFO
blocked in open, --log FIFO / file / /dev/null exited 0 with a doubled message, --log '' logged
into the current folder, --motion-config without --motion-out was ignored, analyze took a BOM
for a missing header, a doubled t_s silently, NUL bytes for an empty file and "" for ".".
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.core.logs.analysis import LogReadError, read_log
from app.core.logs.session_log import COLUMNS

REPO = Path(__file__).resolve().parents[2]


def run_cli(*args: str, timeout: float = 30.0, **kwargs) -> subprocess.CompletedProcess:
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "app", *args],
        cwd=kwargs.pop("cwd", REPO),
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,
    )
    proc.elapsed = time.monotonic() - start  # type: ignore[attr-defined]
    return proc


def one_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


# ---------------------------------------------------------------------- case 4, 6: --log


def test_a_2000_deep_log_path_is_one_line_not_990_tracebacks(tmp_path):
    deep = tmp_path.joinpath(*(["d"] * 2000))
    proc = run_cli("bridge", "--source", "demo", "--duration", "1", "--log", str(deep))
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert line.startswith("bridge: --log ") and "RecursionError" not in line
    assert "more than 16 new folder levels" in line


def test_a_log_path_needing_too_many_new_folders_is_refused(tmp_path):
    deep = tmp_path.joinpath(*(["d"] * 40))
    proc = run_cli("bridge", "--source", "demo", "--duration", "1", "--log", str(deep))
    assert proc.returncode == 2
    assert "more than 16 new folder levels" in one_line(proc.stderr)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("kind", ["fifo", "file", "devnull", "empty"])
def test_log_that_is_not_a_folder_fails_before_start_with_one_line(tmp_path, kind):
    if kind == "fifo":
        target = tmp_path / "fifo"
        os.mkfifo(target)
        words = "is a FIFO (named pipe), not a folder"
    elif kind == "file":
        target = tmp_path / "file"
        target.write_text("x")
        words = "is a regular file, not a folder"
    elif kind == "devnull":
        target = Path("/dev/null")
        words = "is a character device, not a folder"
    else:
        target = ""
        words = "is an empty path"
    proc = run_cli(
        "bridge", "--source", "demo", "--duration", "1", "--log", str(target), cwd=tmp_path
    )
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert words in line and line.count("not started") <= 1
    assert not list(tmp_path.glob("session-*.csv"))  # '' never logs into the current folder


# ---------------------------------------------------------------------- case 5: --report


def _session_log(tmp_path: Path) -> Path:
    proc = run_cli(
        "bridge", "--source", "demo", "--duration", "1.5", "--quiet", "--log", str(tmp_path)
    )
    assert proc.returncode == 0, proc.stderr
    return next(tmp_path.glob("session-*.csv"))


@pytest.mark.parametrize("kind", ["fifo", "dev_full", "folder", "dangling"])
def test_report_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path, kind):
    log = _session_log(tmp_path)
    target = {
        "fifo": tmp_path / "report.png",
        "dev_full": Path("/dev/full"),
        "folder": tmp_path,
        "dangling": tmp_path / "link.png",
    }[kind]
    if kind == "fifo":
        os.mkfifo(target)
    if kind == "dangling":
        target.symlink_to(tmp_path / "nowhere" / "x.png")
    proc = run_cli("analyze", str(log), "--report", str(target), timeout=20)
    assert proc.returncode == 1
    line = one_line(proc.stderr)
    assert line.startswith("analyze: report not written: ")
    assert proc.elapsed < 10  # type: ignore[attr-defined]


# ---------------------------------------------------------------------- case 7: motion config


def test_motion_config_without_motion_out_is_said_not_ignored(tmp_path):
    fifo = tmp_path / "motion.fifo"
    os.mkfifo(fifo)
    proc = run_cli("bridge", "--source", "demo", "--duration", "1", "--motion-config", str(fifo))
    assert proc.returncode == 2
    assert "needs --motion-out" in one_line(proc.stderr)


def test_motion_config_fifo_with_motion_out_is_refused_at_once(tmp_path):
    fifo = tmp_path / "motion.fifo"
    os.mkfifo(fifo)
    proc = run_cli(
        "bridge",
        "--source",
        "demo",
        "--duration",
        "1",
        "--motion-out",
        "udp:127.0.0.1:9",
        "--motion-config",
        str(fifo),
    )
    assert proc.returncode == 2
    assert "FIFO" in one_line(proc.stderr)


# ---------------------------------------------------------------------- case 10: analyze reader


def _header() -> str:
    return ",".join(COLUMNS) + "\n"


def _row(t: float) -> str:
    cells = [""] * len(COLUMNS)
    cells[COLUMNS.index("t_s")] = f"{t:.6f}"
    cells[COLUMNS.index("row")] = "frame"
    return ",".join(cells) + "\n"


def test_a_utf8_bom_before_the_header_is_read_as_a_header(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + (_header() + _row(0.0) + _row(0.1)).encode())
    assert read_log(path).frames == 2


def test_a_doubled_t_s_column_is_refused_by_name(tmp_path):
    path = tmp_path / "twice.csv"
    path.write_text(_header().rstrip("\n") + ",t_s\n" + _row(0.0).rstrip("\n") + ",9\n")
    with pytest.raises(LogReadError) as caught:
        read_log(path)
    text = str(caught.value)
    assert f"t_s in columns 1 and {len(COLUMNS) + 1}" in text and "\n" not in text


def test_a_file_of_nul_bytes_is_not_called_empty_and_is_not_read_to_its_end(tmp_path):
    path = tmp_path / "zeros.csv"
    with open(path, "wb") as fh:
        fh.truncate(2 << 30)  # 2 GiB of NUL bytes (sparse)
    start = time.monotonic()
    with pytest.raises(LogReadError) as caught:
        read_log(path)
    assert time.monotonic() - start < 5
    assert "NUL bytes" in str(caught.value) and "empty" not in str(caught.value)


def test_analyze_of_an_empty_name_says_so(tmp_path):
    proc = run_cli("analyze", "", cwd=tmp_path)
    assert proc.returncode == 1
    line = one_line(proc.stderr)
    assert "empty" in line and "directory" not in line


# ---------------------------------------------------------------------- case 11: CLI odds


def test_an_empty_mode_is_refused_not_ignored():
    proc = run_cli("bridge", "--source", "demo", "--duration", "1", "--mode", "")
    assert proc.returncode == 2
    assert "--mode ''" in one_line(proc.stderr)


def test_a_mode_no_autopilot_has_fails_before_connect_with_the_list():
    proc = run_cli(
        "bridge", "--mavlink", "udpout:127.0.0.1:9", "--connect-timeout", "20", "--mode", "FOO"
    )
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert "neither PX4 nor ArduPilot has this mode" in line
    assert "POSCTL" in line and "ALT_HOLD" in line
    assert proc.elapsed < 10  # type: ignore[attr-defined]  # not after the 20 s connect wait


def test_a_mode_the_connected_autopilot_lacks_fails_once_the_vehicle_is_known():
    # ALT_HOLD is ArduPilot's; the built-in vehicle speaks as PX4.
    proc = run_cli("bridge", "--source", "demo", "--duration", "20", "--mode", "ALT_HOLD")
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert "vehicle system 1 (px4) has no such mode; its modes:" in line and "POSCTL" in line
    assert proc.elapsed < 15  # type: ignore[attr-defined]


def test_sim_vehicle_on_port_0_is_refused_like_the_motion_output():
    proc = run_cli("sim-vehicle", "--mavlink", "udpin:127.0.0.1:0", "--duration", "1")
    assert proc.returncode == 2
    assert "port 0" in one_line(proc.stderr)


def test_refusals_and_command_results_are_printed_once(tmp_path):
    from app.core.input import demo, evemu

    recording = tmp_path / "off-centre.evemu"
    head = evemu.format_description(evemu.device_from_info(demo.DEMO_STICK))
    body = "".join(
        f"E: 0.{i:06d} 0003 0000 0900\nE: 0.{i:06d} 0000 0000 0000\n"
        for i in range(0, 900000, 4000)
    )
    recording.write_text(head + body)
    proc = run_cli(
        "bridge",
        "--source",
        f"evemu:{recording}",
        "--engage",
        "--duration",
        "3",
        "--mode",
        "ACRO",  # PX4 has ACRO, the built-in vehicle refuses it: a failed command
    )
    text = proc.stdout + proc.stderr
    waiting = [line for line in text.splitlines() if "auto-engage waiting: roll at" in line]
    assert len(waiting) == 1, text
    results = [line for line in text.splitlines() if "mode ACRO not supported" in line]
    assert len(results) == 1, text
