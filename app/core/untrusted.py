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
Errors are `UntrustedInputError` (a ValueError) with a message that names no file: each reader
prefixes its own file name and field and re-raises its own error type. Linear time throughout.
Pure standard library; imports nothing from the app, so every layer may use it.
"""

from __future__ import annotations

import errno
import itertools
import json
import os
import re
import stat
from pathlib import Path
from typing import Any

MAX_INT_DIGITS = 20  # |int| < 10**20 covers every raw value, id and count the app writes
DEFAULT_MAX_DEPTH = 32
_READ_CHUNK = 1 << 16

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
        return text.decode("utf-8", "replace")
    if text.isascii():
        return text
    return text.encode("utf-8", "surrogateescape").decode("utf-8", "replace")


def is_regular_file(path: str | os.PathLike[str]) -> bool:
    """True for a regular file (symlinks followed); never opens it."""
    try:
        return stat.S_ISREG(Path(path).stat().st_mode)
    except (OSError, ValueError):
        return False
