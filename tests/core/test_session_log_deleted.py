"""A session log whose file or folder disappears mid-run (issue 21 case 3).

On main every row then went on into an unlinked inode: exit 0, no log_error, and the final line
named a file that no longer existed. Now the writer asks the open file (st_nlink == 0) on each
flush and before the sidecar, stops like a full disk, and keeps the rows in the default session
folder (or the temporary folder), saying where."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

from app.core import xdg
from app.core.logs.analysis import read_log
from app.core.logs.session_log import SessionLog
from tests.core.test_session_log import make_frame, wait_for

REPO = Path(__file__).resolve().parents[2]


def test_folder_removed_mid_run_stops_the_log_and_keeps_the_rows_elsewhere(tmp_path):
    folder = tmp_path / "logs"
    errors: list[str] = []
    log = SessionLog(folder, flush_interval_s=0.05, on_error=errors.append)
    first = log.open({})
    for i in range(50):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert wait_for(lambda: log.status().rows_written == 50)
    shutil.rmtree(folder)
    for i in range(50, 80):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert wait_for(lambda: bool(errors))
    log.close({"estops": 0})
    status = log.status()
    assert not status.active
    kept = status.path
    assert kept is not None and kept != first and kept.exists()
    assert kept.parent == xdg.data_dir() / "sessions"
    assert len(errors) == 1 and "\n" not in errors[0]
    assert str(first) in errors[0] and "deleted" in errors[0] and str(kept) in errors[0]
    assert status.error == errors[0]
    data = read_log(kept)
    assert data.frames == 80  # every row the deleted file held, the last batch included
    sidecar = kept.with_suffix(".json")
    assert sidecar.exists() and "log file deleted at row 80" in sidecar.read_text()


def test_file_deleted_just_before_close_is_kept_too(tmp_path):
    log = SessionLog(tmp_path / "logs", flush_interval_s=60)
    first = log.open({})
    for i in range(10):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    first.unlink()
    log.close()
    kept = log.status().path
    assert kept is not None and kept != first and read_log(kept).frames == 10
    assert "deleted" in (log.status().error or "")


def test_bridge_says_its_log_folder_went_and_names_a_file_that_exists(tmp_path):
    folder = tmp_path / "logs"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "app",
            "bridge",
            "--source",
            "demo",
            "--duration",
            "30",
            "--log",
            str(folder),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        assert wait_for(lambda: any(folder.glob("session-*.csv")), 20)
        csv_file = next(folder.glob("session-*.csv"))
        assert wait_for(lambda: csv_file.stat().st_size > 2000, 20)
        shutil.rmtree(folder)
        assert wait_for(lambda: any("log_error" in line for line in lines), 10), lines
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
        reader.join(5)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = "".join(lines)
    assert proc.returncode == 0, err
    errors = [line for line in out.splitlines() if line.startswith("bridge: log_error:")]
    assert len(errors) == 1 and "deleted" in errors[0], out
    final = [line for line in out.splitlines() if line.startswith("bridge: session log ")][-1]
    kept = Path(final.removeprefix("bridge: session log ").rsplit(" (", 1)[0])
    assert kept.exists() and kept.parent != folder
    assert read_log(kept).frames > 0
