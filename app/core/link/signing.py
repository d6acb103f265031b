"""MAVLink 2 message signing: the key file and switching it on for a connection.

A key file holds either exactly 32 raw bytes (the secret key itself) or a passphrase (UTF-8
text, surrounding whitespace stripped) that is hashed with SHA-256 into the key, as MAVProxy's
`signing setup PASSPHRASE` and pymavlink's examples do. A signed link signs what it sends and
drops every incoming message that is unsigned or carries a bad signature (pymavlink checks the
signature, the link id and the timestamp against replay)."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Any

from app.core.link.errors import LinkError

KEY_LEN = 32
_EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 µs units since 2015-01-01


def key_from_bytes(data: bytes) -> bytes:
    """32 bytes are the key; anything else is a passphrase hashed with SHA-256."""
    if len(data) == KEY_LEN:
        return bytes(data)
    passphrase = data.strip()
    if not passphrase:
        raise LinkError("signing key is empty: write 32 raw bytes or a passphrase")
    return hashlib.sha256(passphrase).digest()


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte secret from a key file. Raises LinkError naming the file and the problem."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LinkError(f"signing key file {path}: {exc.strerror or exc}") from None
    try:
        return key_from_bytes(data)
    except LinkError as exc:
        raise LinkError(f"signing key file {path}: {exc}") from None


def enable_signing(mav: Any, key: bytes, *, link_id: int = 0) -> None:
    """Sign outgoing messages and accept only correctly signed ones (no unsigned callback)."""
    if len(key) != KEY_LEN:
        raise LinkError(f"signing key must be {KEY_LEN} bytes, got {len(key)}")
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = None
    mav.signing.link_id = link_id
    mav.signing.timestamp = int((max(time.time(), _EPOCH_2015) - _EPOCH_2015) * 100_000)
