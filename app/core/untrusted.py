"""Reading files a user (or an attacker) wrote, within stated limits.

Every reader of a user file (profiles, settings, motion config, session logs and their sidecars)
reads through here, so they all keep the same rules:
- regular files only: the file is opened with O_NONBLOCK and checked with fstat before a byte is
  read, so a FIFO, a device (/dev/zero) or a directory named like a profile never blocks or
  floods a command;
- a size limit, checked on the open file (a file growing while read is cut at the limit + 1);
- JSON within a nesting depth (checked in one linear pass before decoding, so 200,000 nested `[`
  never reach the recursive decoder), integers of at most `MAX_INT_DIGITS` digits (Python refuses
  long ones slowly and with a ValueError), finite floats only (no NaN / Infinity, no 1e400), and
  text that is valid Unicode (no lone surrogates from `\\ud800` escapes, which cannot be printed).
- streams only where a stream is the documented point (`open_stream`: a FIFO for evemu
  replay; `open_for_writing`: a FIFO a recording streams into), opened without blocking, so a
  FIFO with no writer (or no reader) never hangs a command: the wait is bounded and said;
- folders a user names for output (`prepare_directory`) are checked to be writable directories
  and created level by level within a bounded depth (never the recursion of
  `mkdir(parents=True)`), and output files (`write_regular_file`) replace only a regular file;
- every wait for data (`wait_readable`) lets SIGINT / SIGTERM end it on the main thread, even
  where the process's own handler does nothing but wake its main loop.
Errors are `UntrustedInputError` (a ValueError) with a message that names no file: each reader
prefixes its own file name and field and re-raises its own error type. Linear time throughout.
Pure standard library; imports nothing from the app, so every layer may use it.
"""

from __future__ import annotations

import errno
import itertools
import json
import math
import os
import re
import select
import signal
import stat
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

MAX_INT_DIGITS = 20  # |int| < 10**20 covers every raw value, id and count the app writes
DEFAULT_MAX_DEPTH = 32
_READ_CHUNK = 1 << 16
# Output folders: at most this many missing levels are created, and no path is longer than the
# kernel's PATH_MAX (a longer one fails in every call anyway, ENAMETOOLONG).
MAX_NEW_DIR_LEVELS = 16
MAX_PATH_CHARS = 4095
MAX_SHOWN_PATH_CHARS = 160  # a longer name is shown shortened in the middle

# A JSON string (escapes included; unterminated ones run to the end of the text), so brackets in
# strings do not count. Possessive and always matching at a quote: each character is scanned once.
_STRING = re.compile(r'"(?:[^"\\]|\\.|\\\Z)*+(?:"|\Z)', re.DOTALL)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
_DELTA = {"[": 1, "{": 1, "]": -1, "}": -1}


class UntrustedInputError(ValueError):
    """A file or document broke one of the limits. `line` is 1-based when known."""

    def __init__(self, message: str, line: int | None = None, column: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line
        self.column = column

    def where(self, default: str = "(file)") -> str:
        """'line 3 column 7', 'line 3', or `default` when the position is not known."""
        if self.line is None:
            return default
        return f"line {self.line}" + (f" column {self.column}" if self.column else "")


def describe_limit(n_bytes: int) -> str:
    """'1 MiB' for 1 << 20: sizes as the docs state them."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n_bytes >= size and n_bytes % size == 0:
            return f"{n_bytes // size} {unit}"
    return f"{n_bytes} bytes"


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


class PathError(OSError):
    """An OSError whose text is its message alone (no "[Errno 22]" in front of a user's line)."""

    def __str__(self) -> str:
        return str(self.strerror)


class WaitInterrupted(OSError):
    """SIGINT or SIGTERM arrived while waiting for data (`wait_readable`); `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(errno.EINTR, f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


class WaitCancelled(OSError):
    """The wait for data was called off by its owner (`wait_readable`'s `cancel` was set)."""

    def __init__(self) -> None:
        super().__init__(errno.ECANCELED, "the wait for data was called off")


def open_regular(path: str | os.PathLike[str], max_bytes: int) -> int:
    """Open `path` for reading without blocking and return the fd, or raise: OSError when it
    cannot be opened (the caller's usual message), UntrustedInputError when it is not a regular
    file or is larger than `max_bytes`. The fd is blocking again for regular reads."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | getattr(os, "O_NOCTTY", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise UntrustedInputError(f"is {_kind(info.st_mode)}, not a regular file")
        if info.st_size > max_bytes:
            raise UntrustedInputError(
                f"is {info.st_size} bytes, larger than the limit of {describe_limit(max_bytes)}"
            )
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_regular_bytes(path: str | os.PathLike[str], max_bytes: int) -> bytes:
    """The whole content of a regular file of at most `max_bytes` (see `open_regular`)."""
    fd = open_regular(path, max_bytes)
    try:
        chunks: list[bytes] = []
        total = 0
        while True:
            chunk = os.read(fd, min(_READ_CHUNK, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:  # grew while we read it
                raise UntrustedInputError(
                    f"is larger than the limit of {describe_limit(max_bytes)}"
                )
    finally:
        os.close(fd)
    return b"".join(chunks)


def decode_utf8(data: bytes) -> str:
    """Strict UTF-8; the error names the line of the first bad byte."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise UntrustedInputError(f"not UTF-8 text (byte {exc.start})", line) from None


def read_regular_text(path: str | os.PathLike[str], max_bytes: int) -> str:
    return decode_utf8(read_regular_bytes(path, max_bytes))


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def check_depth(text: str, max_depth: int) -> None:
    """Raise when `text` (JSON) nests arrays/objects deeper than `max_depth`. Linear: strings
    and everything but brackets are removed by the regex engine, the running depth is summed in
    C; only a file that is too deep is walked again, to name the line."""
    brackets = _NOT_BRACKET.sub("", _STRING.sub("", text))
    if not brackets or max(itertools.accumulate(map(_DELTA.__getitem__, brackets))) <= max_depth:
        return
    depth = 0
    pos = 0
    while pos < len(text):
        char = text[pos]
        if char == '"':
            match = _STRING.match(text, pos)
            pos = match.end() if match else pos + 1
            continue
        if char in "[{":
            depth += 1
            if depth > max_depth:
                raise UntrustedInputError(
                    f"nested deeper than {max_depth} levels", _line_of(text, pos)
                )
        elif char in "]}":
            depth -= 1
        pos += 1
    raise UntrustedInputError(f"nested deeper than {max_depth} levels")  # pragma: no cover


def _parse_int(token: str) -> int:
    digits = len(token) - (token[0] == "-")
    if digits > MAX_INT_DIGITS:
        raise UntrustedInputError(
            f"an integer of {digits} digits (the limit is {MAX_INT_DIGITS} digits)"
        )
    return int(token)


def _parse_float(token: str) -> float:
    value = float(token)
    if value in (float("inf"), float("-inf")):
        shown = token if len(token) <= 24 else token[:20] + "..."
        raise UntrustedInputError(f"the number {shown} is too large (not a finite number)")
    return value


def _parse_constant(token: str) -> Any:
    raise UntrustedInputError(f"{token} is not a number JSON allows (finite numbers only)")


def _check_text(data: Any) -> None:
    # Iterative walk (depth is already bounded, but no recursion is needed at all).
    stack = [data]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            _check_str(item)
        elif isinstance(item, dict):
            for key, value in item.items():
                _check_str(key)
                stack.append(value)
        elif isinstance(item, list):
            stack.extend(item)


def _check_str(text: str) -> None:
    if text.isascii():
        return
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        start = max(0, exc.start - 20)
        shown = text[start : exc.start].encode("utf-8", "backslashreplace").decode("ascii")
        raise UntrustedInputError(
            f"text with a lone surrogate (\\u{ord(text[exc.start]):04x}) after {shown!r}; "
            "write the character itself or a valid surrogate pair"
        ) from None


def loads_json(text: str, *, max_depth: int = DEFAULT_MAX_DEPTH) -> Any:
    """json.loads within the limits above. Raises UntrustedInputError for a limit and for
    invalid JSON (with its line), never RecursionError / OverflowError / another ValueError."""
    check_depth(text, max_depth)
    try:
        data = json.loads(
            text,
            parse_int=_parse_int,
            parse_float=_parse_float,
            parse_constant=_parse_constant,
        )
    except UntrustedInputError:
        raise
    except json.JSONDecodeError as exc:
        raise UntrustedInputError(f"invalid JSON: {exc.msg}", exc.lineno, exc.colno) from None
    except (RecursionError, ValueError) as exc:  # belt and braces: the checks above prevent it
        raise UntrustedInputError(f"invalid JSON: {exc}") from None
    _check_text(data)
    return data


def read_json_file(
    path: str | os.PathLike[str], *, max_bytes: int, max_depth: int = DEFAULT_MAX_DEPTH
) -> Any:
    """A regular JSON file within the limits. OSError when it cannot be opened or read (callers
    word it: not found, permission denied), UntrustedInputError for everything else."""
    return loads_json(read_regular_text(path, max_bytes), max_depth=max_depth)


def os_error_text(exc: OSError) -> str:
    """'no such file', 'permission denied', ...: an OSError as a short phrase."""
    if exc.errno == errno.ENOENT:
        return "no such file"
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    return (exc.strerror or str(exc)).lower()


def display_path(path: str | os.PathLike[str]) -> str:
    """A path as printable text: bytes that are not UTF-8 in a file name (surrogate-escaped by
    os.listdir) become U+FFFD, so naming a badly named file never raises UnicodeEncodeError."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    elif not text.isascii():
        text = text.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    if len(text) > MAX_SHOWN_PATH_CHARS:  # a 4,000-character name stays a readable line
        half = MAX_SHOWN_PATH_CHARS // 2 - 2
        text = f"{text[:half]}...{text[-half:]} ({len(text)} characters)"
    return text


def is_regular_file(path: str | os.PathLike[str]) -> bool:
    """True for a regular file (symlinks followed); never opens it."""
    try:
        return stat.S_ISREG(Path(path).stat().st_mode)
    except (OSError, ValueError):
        return False


def short_path(path: str | os.PathLike[str]) -> str:
    """`display_path` (shortened in the middle past MAX_SHOWN_PATH_CHARS) with control
    characters shown escaped, so a name with a newline stays one line."""
    text = display_path(path)
    if not text.isprintable():
        text = text.encode("unicode_escape").decode("ascii")
    return text


def _check_path_text(path: str | os.PathLike[str]) -> Path:
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = text.decode("utf-8", "surrogateescape")
    if not text.strip():
        raise UntrustedInputError("is an empty path; give a file or folder name")
    if "\0" in text:
        raise UntrustedInputError("contains a NUL character, which no path can hold")
    if len(text.encode("utf-8", "surrogateescape")) > MAX_PATH_CHARS:
        raise UntrustedInputError(
            f"is longer than the system's limit of {MAX_PATH_CHARS} bytes for a path"
        )
    return Path(text)


def open_stream(path: str | os.PathLike[str], max_bytes: int) -> tuple[int, bool]:
    """Open a regular file (at most `max_bytes`) or a FIFO for reading, without blocking (a FIFO
    with no writer opens at once; wait for its data with `wait_readable`). Returns (fd, is_fifo);
    a FIFO's fd stays non-blocking. Devices, directories and sockets are refused (raise
    UntrustedInputError); OSError when it cannot be opened at all."""
    _check_path_text(path)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | getattr(os, "O_NOCTTY", 0))
    try:
        info = os.fstat(fd)
        if stat.S_ISFIFO(info.st_mode):
            return fd, True
        if not stat.S_ISREG(info.st_mode):
            raise UntrustedInputError(
                f"is {_kind(info.st_mode)}, not a regular file or a FIFO (named pipe)"
            )
        if info.st_size > max_bytes:
            raise UntrustedInputError(
                f"is {info.st_size} bytes, larger than the limit of {describe_limit(max_bytes)}"
            )
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd, False


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_WAIT_SLICE_S = 0.25


def wait_readable(
    fd: int,
    timeout_s: float,
    *,
    announce: Callable[[], None] | None = None,
    cancel: threading.Event | None = None,
) -> bool:
    """Wait up to `timeout_s` for `fd` to have data (or its end); True when it has. `cancel` set
    (by another thread) ends the wait within a slice (0.25 s) with WaitCancelled. On the main
    thread SIGINT and SIGTERM end the wait: as they would anyway with the default handlers, and
    with WaitInterrupted where the process's handler only wakes its main loop (the bridge),
    which would otherwise sit out the whole timeout. Such a process still gets the signal's
    byte on its signal.set_wakeup_fd pipe (the C handler writes it). `announce` is called once
    when there is nothing to read yet, after those handlers are in place: a signal sent on
    seeing what it says ends the wait."""
    deadline = time.monotonic() + max(0.0, timeout_s)
    main = threading.current_thread() is threading.main_thread()
    saved: dict[int, Any] = {}
    arrived: list[int] = []
    in_poll = [False]  # raise only out of poll(), never out of `announce` (logging eats it)

    def interrupted(signum: int, _frame: object) -> None:
        arrived.append(signum)
        if in_poll[0]:
            raise WaitInterrupted(signum)

    def check() -> None:
        if arrived:
            raise WaitInterrupted(arrived[0])
        if cancel is not None and cancel.is_set():
            raise WaitCancelled()

    try:
        if main:
            for sig in _STOP_SIGNALS:
                current = signal.getsignal(sig)
                # Only a handler that lets the wait go on is replaced: the default SIGINT
                # (KeyboardInterrupt) and SIGTERM (exit) already end it, SIG_IGN is a choice.
                if callable(current) and current is not signal.default_int_handler:
                    saved[sig] = signal.signal(sig, interrupted)
        poller = select.poll()  # not select(): an fd above 1023 is fine
        poller.register(fd, select.POLLIN | select.POLLPRI)
        if announce is not None and not poller.poll(0):
            announce()
        while True:
            check()
            left = deadline - time.monotonic()
            in_poll[0] = True
            try:
                check()
                # In slices: a signal landing just before the syscall (no EINTR) waits 0.25 s.
                ready = poller.poll(max(0, math.ceil(min(left, _WAIT_SLICE_S) * 1000)))
            finally:
                in_poll[0] = False
            if ready:
                check()
                return True  # data, or its end (POLLHUP / POLLERR come with any mask)
            if left <= 0:
                check()
                return False
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


_READER_POLL_S = 0.05


def open_for_writing(
    path: str | os.PathLike[str],
    reader_timeout_s: float,
    *,
    announce: Callable[[], None] | None = None,
) -> int:
    """Open `path` to write a stream into, never blocking in open(): a FIFO (a named pipe, or the
    pipe /dev/stdout names) is opened once a program has it open for reading, waiting at most
    `reader_timeout_s` (the kernel cannot be asked to wake us for a reader: tried every 50 ms;
    `announce` is called once when there is none yet); anything else is opened as
    open(path, "w") opens it (created or truncated). Returns a blocking fd. Raises
    UntrustedInputError when no reader came in time, OSError as open() does; on the main thread
    Ctrl-C ends the wait (KeyboardInterrupt), as it does any wait."""
    target = _check_path_text(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NONBLOCK | os.O_CLOEXEC
    flags |= getattr(os, "O_NOCTTY", 0)
    deadline = time.monotonic() + max(0.0, reader_timeout_s)
    said = False
    while True:
        try:
            fd = os.open(target, flags, 0o666)
        except OSError as exc:
            if exc.errno != errno.ENXIO:  # ENXIO: a FIFO nobody reads (yet)
                raise
            left = deadline - time.monotonic()
            if left <= 0:
                raise UntrustedInputError(
                    f"is a FIFO (named pipe) and no program opened it for reading within "
                    f"{reader_timeout_s:g} s"
                ) from None
            if not said and announce is not None:
                said = True
                announce()
            time.sleep(min(left, _READER_POLL_S))
            continue
        try:
            os.set_blocking(fd, True)  # written like any file from here on
        except BaseException:
            os.close(fd)
            raise
        return fd


def prepare_directory(
    path: str | os.PathLike[str], *, max_new_levels: int = MAX_NEW_DIR_LEVELS
) -> Path:
    """The folder `path` as a writable directory, creating missing levels (at most
    `max_new_levels`, one at a time: no recursion). Raises UntrustedInputError with a one-line
    reason (not a directory, not writable, too deep, too long, empty)."""
    target = _check_path_text(path)
    missing: list[Path] = []
    probe = target
    while True:
        try:
            info = os.stat(probe)
        except FileNotFoundError:
            if os.path.islink(probe):
                where = "" if probe == target else f" ({short_path(probe)})"
                raise UntrustedInputError(
                    f"is a dangling symbolic link{where}, not a folder"
                ) from None
            missing.append(probe)
            parent = probe.parent
            if parent == probe or len(missing) > max_new_levels:
                break
            probe = parent
            continue
        except OSError as exc:
            raise UntrustedInputError(f"cannot be used: {os_error_text(exc)}") from None
        if not stat.S_ISDIR(info.st_mode):
            where = "" if probe == target else f" ({short_path(probe)})"
            raise UntrustedInputError(f"is {_kind_or_file(info.st_mode)}{where}, not a folder")
        break
    if len(missing) > max_new_levels:
        raise UntrustedInputError(
            f"needs more than {max_new_levels} new folder levels; create it first or give a "
            "shorter path"
        )
    for level in reversed(missing):
        try:
            os.mkdir(level)
        except FileExistsError:
            if not os.path.isdir(level):
                raise UntrustedInputError(f"{short_path(level)} is a file, not a folder") from None
        except OSError as exc:
            raise UntrustedInputError(
                f"cannot be created ({short_path(level)}: {os_error_text(exc)})"
            ) from None
    if not os.access(target, os.W_OK | os.X_OK):
        raise UntrustedInputError("is a folder we cannot write to (permission denied)")
    return target


def _kind_or_file(mode: int) -> str:
    return "a regular file" if stat.S_ISREG(mode) else _kind(mode)


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """`path` as a file we may create or replace: missing, or a regular file (never opened
    here). Raises UntrustedInputError for a FIFO, a device, a folder, a dangling symlink, an
    empty or over-long name."""
    target = _check_path_text(path)
    try:
        info = os.stat(target)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise UntrustedInputError(f"cannot be used: {os_error_text(exc)}") from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise UntrustedInputError(f"is {_kind(info.st_mode)}; give a regular file name")
    if info is None and os.path.islink(target):
        raise UntrustedInputError("is a dangling symbolic link; give a regular file name")
    if len(target.name.encode("utf-8", "surrogateescape")) > 255:
        raise UntrustedInputError("has a file name longer than 255 bytes (the system's limit)")
    missing = 0
    probe = target.parent
    while missing <= MAX_NEW_DIR_LEVELS and not os.path.lexists(probe):
        missing += 1
        probe = probe.parent
    if missing > MAX_NEW_DIR_LEVELS:
        raise UntrustedInputError(
            f"needs more than {MAX_NEW_DIR_LEVELS} new folder levels; create its folder first"
        )
    return target


def write_regular_file(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` through a temporary file and a rename, so what is there is replaced
    whole or not at all. Only a missing path or a regular file is replaced: a FIFO, a device
    (/dev/full) or a folder is refused unopened (UntrustedInputError); OSError when the write
    fails. The folder is made as `prepare_directory` makes it."""
    target = check_output_file(path)
    parent = target.parent
    try:
        prepare_directory(parent)
    except UntrustedInputError as exc:
        raise UntrustedInputError(f"its folder {short_path(parent)} {exc.message}") from None
    tmp = parent / f".{target.name}.{os.getpid()}.tmp"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(tmp, flags, 0o644)
    except FileExistsError:
        os.unlink(tmp)
        fd = os.open(tmp, flags, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.close(fd)
        fd = -1
        os.replace(tmp, target)
    except BaseException:
        if fd >= 0:
            os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    return target
