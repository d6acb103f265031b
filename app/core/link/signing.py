"""MAVLink 2 message signing: the key file and switching it on for a connection.

A key file holds either exactly 32 raw bytes (the secret key itself) or a passphrase (UTF-8
text of at least 8 characters, surrounding whitespace stripped) that is hashed with SHA-256 into
the key, as MAVProxy's `signing setup PASSPHRASE` and pymavlink's examples do; anything else (a
31-byte key, a 3-letter word) is refused with that rule. The file is read as every user file is
(`app.core.untrusted`): a regular file of at most MAX_KEY_FILE_BYTES, opened without blocking,
so a FIFO or /dev/zero named as the key is refused at once instead of hanging start-up.

A signed link signs what it sends and drops every incoming message that is unsigned or carries a
bad signature (pymavlink checks the signature, the link id and the timestamp against replay);
`SignatureDrops` counts what was dropped per sender, so the link can say once why nothing
connects."""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path
from typing import Any

from app.core import untrusted
from app.core.link.errors import LinkError

KEY_LEN = 32
MIN_PASSPHRASE_CHARS = 8
MAX_KEY_FILE_BYTES = 4096  # 32 raw bytes or a passphrase: anything bigger is the wrong file
KEY_RULE = (
    f"a key file holds exactly {KEY_LEN} raw bytes or a passphrase of at least "
    f"{MIN_PASSPHRASE_CHARS} characters"
)
_EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 µs units since 2015-01-01


def key_from_bytes(data: bytes) -> bytes:
    """32 bytes are the key; printable UTF-8 text of at least 8 characters (stripped) is a
    passphrase hashed with SHA-256; anything else raises LinkError stating the rule."""
    if len(data) == KEY_LEN:
        return bytes(data)
    passphrase = data.strip()
    if not passphrase:
        raise LinkError(f"signing key is empty: {KEY_RULE}")
    try:
        text = passphrase.decode("utf-8")
    except UnicodeDecodeError:
        text = ""
    if not text or not text.isprintable():  # 31 raw bytes are not a passphrase
        raise LinkError(f"signing key is {len(data)} bytes that are not printable text: {KEY_RULE}")
    if len(text) < MIN_PASSPHRASE_CHARS:
        raise LinkError(
            f"signing key is {len(data)} bytes, a passphrase of {len(text)} characters: {KEY_RULE}"
        )
    return hashlib.sha256(passphrase).digest()


def read_signing_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte secret from a key file. Raises LinkError naming the file and the problem
    (never blocks: a FIFO or a device is refused unread, a file over 4 KiB by its size)."""
    where = untrusted.short_path(Path(path))
    try:
        data = untrusted.read_regular_bytes(path, MAX_KEY_FILE_BYTES)
    except untrusted.UntrustedInputError as exc:
        raise LinkError(f"signing key file {where}: {exc.message}; {KEY_RULE}") from None
    except OSError as exc:
        raise LinkError(f"signing key file {where}: {exc.strerror or exc}") from None
    except ValueError as exc:  # a NUL in the name
        raise LinkError(f"signing key file {where}: {exc}") from None
    try:
        return key_from_bytes(data)
    except LinkError as exc:
        raise LinkError(f"signing key file {where}: {exc}") from None


def enable_signing(mav: Any, key: bytes, *, link_id: int = 0) -> None:
    """Sign outgoing messages and accept only correctly signed ones (no unsigned callback)."""
    if len(key) != KEY_LEN:
        raise LinkError(f"signing key must be {KEY_LEN} bytes, got {len(key)}")
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = None
    mav.signing.link_id = link_id
    mav.signing.timestamp = int((max(time.time(), _EPOCH_2015) - _EPOCH_2015) * 100_000)


UNSIGNED = "unsigned"
BADLY_SIGNED = "badly signed"
_MAVLINK2_MAGIC = 0xFD
_MAVLINK1_MAGIC = 0xFE
_IFLAG_SIGNED = 0x01
_HEARTBEAT_ID = 0
MAX_SENDERS_COUNTED = 256  # a flood of made-up senders costs bounded memory


def dropped_sender(raw: bytes) -> tuple[int, int, bool] | None:
    """(system id, message id, signed) from the header of a message pymavlink dropped for its
    signature (its CRC was good, so the header is what the sender wrote); None if unreadable."""
    if len(raw) >= 10 and raw[0] == _MAVLINK2_MAGIC:
        return raw[5], raw[7] | raw[8] << 8 | raw[9] << 16, bool(raw[2] & _IFLAG_SIGNED)
    if len(raw) >= 6 and raw[0] == _MAVLINK1_MAGIC:
        return raw[3], raw[5], False
    return None


class SignatureDrops:
    """What a signed link dropped, counted per sender (system id and address) and kind
    (unsigned / badly signed). `note` returns the sentence to say the first time a sender's
    heartbeat is dropped for a reason, and None after that: said once, counted always."""

    def __init__(self) -> None:
        self._counts: dict[tuple[int, str, str], int] = {}
        self._said: set[tuple[int, str, str]] = set()
        self.other = 0  # dropped messages whose sender is not counted (unreadable, too many)

    def note(self, raw: bytes, addr: tuple[str, int] | None) -> str | None:
        header = dropped_sender(bytes(raw))
        if header is None:
            self.other += 1
            return None
        system, msg_id, signed = header
        where = f"{addr[0]}:{addr[1]}" if addr else "the link"
        kind = BADLY_SIGNED if signed else UNSIGNED
        key = (system, where, kind)
        if key not in self._counts and len(self._counts) >= MAX_SENDERS_COUNTED:
            self.other += 1
            return None
        self._counts[key] = self._counts.get(key, 0) + 1
        if msg_id != _HEARTBEAT_ID or key in self._said:
            return None
        self._said.add(key)
        why = (
            "the vehicle is not signing, or uses another key"
            if kind == UNSIGNED
            else "the vehicle signs with another key"
        )
        return f"{kind} heartbeats from system {system} at {where} are dropped: {why}"

    def counts(self) -> dict[str, int]:
        """'unsigned from system 1 at 127.0.0.1:14555' -> messages dropped."""
        return {
            f"{kind} from system {system} at {where}": n
            for (system, where, kind), n in sorted(self._counts.items())
        }
