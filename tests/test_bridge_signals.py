"""Issue 19 case 6, signals from the first instant: a SIGUSR1 (the wired e-stop) or SIGTERM that
reaches the bridge while it is still loading or starting is kept and acted on — e-stop latched and
force-disarm sent once the vehicle is heard, SIGTERM exit 0 — never the kernel's default action
(the old bridge: exit -10 / -15 in its first 0.4-1.0 s).

The bridge is launched as docs/safety.md says a wired switch's bridge is, under
`env --block-signal=INT,TERM,USR1,USR2`: the four signals stay pending across exec and the
interpreter's start, and `app.signal_pipe.install_early` (app/cli.py's first statement) unblocks
them after installing its handlers. A plain launch is covered from the first line of app/cli.py:
the handlers are there before numpy or pymavlink is loaded.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.core.vehicle_double import VehicleDouble
from tests.test_bridge import REPO, LineReader, wait_until

LAUNCHER = ["env", "--block-signal=INT,TERM,USR1,USR2"]
ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
FORCE_DISARM = 21196

pytestmark = pytest.mark.skipif(
    subprocess.run(["env", "--block-signal=USR1", "true"], capture_output=True).returncode != 0,
    reason="this env has no --block-signal (GNU coreutils 8.31 or later)",
)


def _bridge_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "app", "bridge", *args]


def _spawn(cmd: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _at(t0: float, delay_s: float) -> None:
    """Wait until `delay_s` after exec: the moment under test, not a synchronisation."""
    remaining = t0 + delay_s - time.monotonic()
    if remaining > 0:
        time.sleep(remaining)


def _force_disarms(vehicle: VehicleDouble, since_ns: int = 0) -> list:
    return [
        m
        for m in vehicle.of_type("COMMAND_LONG", since_ns)
        if m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM
        and m.param1 == 0
        and round(m.param2) == FORCE_DISARM
    ]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [0.01, 0.1, 0.4, 1.0])
def test_estop_signal_during_start_is_kept_and_carried_out_when_the_vehicle_appears(delay_s):
    # A silent vehicle at first: the e-stop comes before anything of the vehicle is known.
    vehicle = VehicleDouble(heartbeat=False, base_mode=ARMED)
    proc = None
    try:
        t0 = time.monotonic()
        proc = _spawn(
            LAUNCHER
            + _bridge_cmd(
                "--source",
                "demo",
                "--mavlink",
                f"udpout:127.0.0.1:{vehicle.port}",
                "--connect-timeout",
                "60",
            )
        )
        _at(t0, delay_s)
        proc.send_signal(signal.SIGUSR1)
        reader = LineReader(proc.stdout)
        # The bridge is up (its GCS heartbeat arrives) and has not died of the signal.
        assert wait_until(lambda: vehicle.of_type("HEARTBEAT") or proc.poll() is not None, 60)
        assert proc.poll() is None, (proc.returncode, proc.stderr.read())
        appeared_ns = time.monotonic_ns()
        vehicle.heartbeat = True  # the vehicle appears, armed
        # Kept: force-disarm goes to the vehicle once it is heard (not only into the void).
        assert wait_until(lambda: _force_disarms(vehicle, appeared_ns + 50_000_000), 10.0), (
            "\n".join(reader.lines)
        )
        assert reader.wait_for(r"-> ESTOP", 10.0), "\n".join(reader.lines)
        vehicle.base_mode = 0  # it obeys; the bridge sees it disarmed in its heartbeat
        assert reader.wait_for(r"ESTOP.*vehicle disarmed \(seen in its heartbeat\)", 10.0), (
            "\n".join(reader.lines)
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0, proc.stderr.read()
        assert not vehicle.of_type("MANUAL_CONTROL")  # e-stopped: never a stick frame
    finally:
        if proc is not None:
            _stop(proc)
        vehicle.close()


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("delay_s", [0.01, 0.4, 1.0])
def test_sigterm_or_sigint_during_start_exits_0(signum, delay_s):
    t0 = time.monotonic()
    proc = _spawn(LAUNCHER + _bridge_cmd("--source", "demo", "--quiet"))
    try:
        _at(t0, delay_s)
        proc.send_signal(signum)
        _out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert "Traceback" not in err, err
    finally:
        _stop(proc)


def _caught(pid: int) -> int:
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("SigCgt:"):
                return int(line.split()[1], 16)
    return 0


def _maps(pid: int) -> str:
    with open(f"/proc/{pid}/maps") as maps:
        return maps.read()


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_plain_launch_installs_the_handlers_before_anything_slow_is_loaded():
    """Without a launcher, the handlers are in place before numpy (and with it the engine, the
    link, pymavlink) is loaded: watched from outside through /proc, no help from the bridge."""
    bits = sum(1 << (s - 1) for s in (signal.SIGUSR1, signal.SIGUSR2, signal.SIGTERM))
    proc = _spawn(_bridge_cmd("--source", "demo", "--quiet"))
    try:
        assert wait_until(lambda: (_caught(proc.pid) & bits) == bits or proc.poll() is not None, 60)
        loaded_then = _maps(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert "_multiarray_umath" not in loaded_then, "handlers installed after numpy loaded"
    finally:
        _stop(proc)


def test_only_our_program_running_bridge_takes_the_signals_early():
    from app.signal_pipe import is_bridge_command

    assert is_bridge_command(["/venv/bin/motion-cockpit", "bridge", "--engage"])
    assert is_bridge_command(["/src/app/__main__.py", "bridge"])
    assert not is_bridge_command(["/venv/bin/motion-cockpit"])  # the GUI
    assert not is_bridge_command(["/venv/bin/motion-cockpit", "analyze", "bridge.csv"])
    assert not is_bridge_command(["/venv/bin/pytest", "-k", "bridge"])  # not our program
    assert not is_bridge_command([])


def test_not_a_bridge_command_gets_its_signals_back():
    """`analyze`, `--help`, the GUI: the early handlers are only the bridge's."""
    code = (
        "import signal, sys; sys.argv = ['/venv/bin/motion-cockpit', 'bridge', '--bogus'];"
        "import app.cli as cli; "
        "assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL;"
        "cli.signal_pipe.release_early();"
        "assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL;"
        "assert signal.getsignal(signal.SIGINT) is signal.default_int_handler;"
        "print('ok')"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_a_burst_is_one_signal_and_the_last_word_is_the_last_signal():
    """USR1 ×100 is one e-stop; USR1, USR2, USR1 stays three, so an e-stop sent after a reset
    is never folded into the earlier one (the old pipe kept each kind once: e-stop, reset)."""
    from app.signal_pipe import SignalPipe

    pipe = SignalPipe()
    try:
        for _ in range(100):
            os.kill(os.getpid(), signal.SIGUSR1)
        assert pipe.wait(2.0) == [signal.SIGUSR1]
        for sig in (signal.SIGUSR1, signal.SIGUSR2, signal.SIGUSR1):
            os.kill(os.getpid(), sig)
        got: list[int] = []
        assert wait_until(lambda: got.extend(pipe.wait(0.1)) or len(got) >= 3, 5.0), got
        assert got == [signal.SIGUSR1, signal.SIGUSR2, signal.SIGUSR1]
    finally:
        pipe.release()
    assert signal.getsignal(signal.SIGUSR1) is signal.SIG_DFL
