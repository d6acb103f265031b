"""The bridge's signals, from the first instant: SIGUSR1 (e-stop), SIGUSR2 (reset), SIGINT and
SIGTERM (clean exit 0) become bytes on a pipe the bridge's main loop reads and acts on.

`app.cli` calls `install_early(sys.argv)` as its very first statement, before argparse, the
command modules, numpy or pymavlink are imported (≈0.5 s on a loaded machine): for a `bridge`
command line the handlers are installed then, and a signal that arrives while the rest loads,
while the core starts, or before the vehicle is heard is kept in the pipe. The bridge takes the
pipe over (`take_early()`) and acts on what is in it once its core exists: an e-stop is latched
and carried out when the vehicle appears (force-disarm), SIGTERM / SIGINT end the run with exit 0.

The one window Python cannot close itself is the interpreter's own start (exec → the first line
of app/cli.py): a signal then meets the kernel's default action. A launcher that blocks the four
signals across exec closes it — `env --block-signal=INT,TERM,USR1,USR2 motion-cockpit bridge ...`
(GNU coreutils ≥ 8.31): a blocked signal stays pending, and `install_early` unblocks them right
after installing the handlers, so it lands in the pipe (docs/safety.md, "Signals").

Signals only write to the pipe (`signal.set_wakeup_fd`); the Python-level handler is a C function
that runs no bytecode. So a bouncing switch (thousands of SIGUSR1 in a few ms) cannot interrupt
the main thread inside a lock it holds or nest handlers until a RecursionError.

Imports only what the interpreter has loaded at start-up anyway (os, signal) and two builtin
modules, so installing costs microseconds. Signal dispositions are process-wide by nature: the
one early pipe is module state for that reason only.
"""

from __future__ import annotations

import operator
import os
import select
import signal

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2)
# The Python-level handler: a C function taking (signum, frame) that does nothing. Python code
# as a handler would run between any two bytecodes of the main thread (inside a lock it holds)
# and nest under a burst; a C function runs no bytecode, so neither can happen. The work is
# done by the main loop, woken through the wakeup fd the C-level handler writes to.
_NO_PYTHON_HANDLER = operator.is_

_early: SignalPipe | None = None


class SignalPipe:
    """The bridge's signals as bytes on a pipe the main loop waits on (`wait`)."""

    def __init__(self) -> None:
        self._read_fd, self._write_fd = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
        self._previous = {sig: signal.getsignal(sig) for sig in HANDLED_SIGNALS}
        self._previous_wakeup = signal.set_wakeup_fd(self._write_fd, warn_on_full_buffer=False)
        # Full pipe under a burst: further bytes are dropped, which is what we want.
        for sig in HANDLED_SIGNALS:
            signal.signal(sig, _NO_PYTHON_HANDLER)
        self._closed = False

    def wait(self, timeout_s: float) -> list[int]:
        """Signals that arrived, in arrival order, waiting up to timeout_s. A run of the same
        signal is one (a burst of SIGUSR1 is one e-stop); USR1, USR2, USR1 stays all three, so
        the last word is always the last signal sent."""
        readable, _, _ = select.select([self._read_fd], [], [], max(0.0, timeout_s))
        if not readable:
            return []
        seen: list[int] = []
        while True:
            try:
                data = os.read(self._read_fd, 65536)
            except BlockingIOError:
                break
            if not data:
                break
            for signum in data:
                if not seen or seen[-1] != signum:
                    seen.append(signum)
        return seen

    def close(self) -> None:
        """From now on these signals are ignored: the bridge is on its way out and exits 0
        (the interpreter's shutdown would otherwise restore the default, fatal action)."""
        if self._closed:
            return
        self._closed = True
        for sig in HANDLED_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        signal.set_wakeup_fd(-1)
        os.close(self._read_fd)
        os.close(self._write_fd)

    def release(self) -> None:
        """Give the signals back as they were before this pipe (not a bridge after all)."""
        if self._closed:
            return
        self._closed = True
        for sig, handler in self._previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        signal.set_wakeup_fd(self._previous_wakeup)
        os.close(self._read_fd)
        os.close(self._write_fd)


def is_bridge_command(argv: list[str]) -> bool:
    """True when this process is `motion-cockpit bridge ...` or `python -m app bridge ...`: the
    program is ours (not, say, pytest importing app.cli with `-k bridge`) and its first word
    that is not an option is `bridge`."""
    if not argv:
        return False
    name = os.path.basename(argv[0])
    ours = name.startswith("motion-cockpit") or (
        name == "__main__.py" and os.path.basename(os.path.dirname(argv[0])) == "app"
    )
    if not ours:
        return False
    for word in argv[1:]:
        if not word.startswith("-"):
            return word == "bridge"
    return False


def install_early(argv: list[str]) -> SignalPipe | None:
    """For a bridge command line: the handlers now, then unblock the four signals (a launcher
    may have blocked them across exec; what arrived meanwhile is pending and lands in the pipe).
    Does nothing for any other command, or when this process already has one."""
    global _early
    if _early is not None or not is_bridge_command(argv):
        return None
    _early = SignalPipe()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HANDLED_SIGNALS)
    return _early


def take_early() -> SignalPipe | None:
    """The pipe `install_early` made (with every signal since), handed over once."""
    global _early
    pipe, _early = _early, None
    return pipe


def release_early() -> None:
    """Not a bridge after all (argparse found another command): give the signals back."""
    pipe = take_early()
    if pipe is not None:
        pipe.release()
