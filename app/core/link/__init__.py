"""Link layer: the MAVLink ground-station link and what it is made of: `connection`
(connection strings, opening pymavlink), `payload` (stick encoding), `send_policy` (when stick
datagrams go out), `commands` (retries, acks), `telemetry` (messages into VehicleState, mode
names), `stats` (LinkStats) and `mavlink_link` (the MavlinkLink class composing them).
Callers import public names from `app.core.link` only.

Owns the MAVLink socket: sends frames, heartbeats and commands, parses telemetry into
`VehicleState`. May import `app.core.types` only. Never imports input, processing, control,
sim, logs, motion or engine, and never Qt.
"""

from app.core.link.commands import FORCE_DISARM_MAGIC, CommandHandle, CommandResult
from app.core.link.connection import (
    is_serial,
    open_mavlink2,
    parse_connection,
    reset_parser,
    validate_connection,
)
from app.core.link.errors import LinkError
from app.core.link.mavlink_link import (
    DEFAULT_TARGET_COMPONENT,
    DEFAULT_TARGET_SYSTEM,
    HEARTBEAT_PERIOD_S,
    LINK_LOST_AFTER_S,
    MavlinkLink,
)
from app.core.link.payload import (
    MANUAL_CONTROL,
    PROTOCOLS,
    RC_OVERRIDE,
    RcChannelMap,
    manual_control_payload,
    rc_override_payload,
)
from app.core.link.send_policy import SEND_MODES, SendPolicy
from app.core.link.signing import key_from_bytes, read_signing_key
from app.core.link.stats import LinkStats
from app.core.link.telemetry import (
    MANUAL_THROTTLE,
    mode_names,
    mode_params,
    px4_mode_names,
    statustext_detail,
)

__all__ = [
    "DEFAULT_TARGET_COMPONENT",
    "DEFAULT_TARGET_SYSTEM",
    "FORCE_DISARM_MAGIC",
    "HEARTBEAT_PERIOD_S",
    "LINK_LOST_AFTER_S",
    "MANUAL_CONTROL",
    "MANUAL_THROTTLE",
    "PROTOCOLS",
    "RC_OVERRIDE",
    "SEND_MODES",
    "CommandHandle",
    "CommandResult",
    "LinkError",
    "LinkStats",
    "MavlinkLink",
    "RcChannelMap",
    "SendPolicy",
    "is_serial",
    "key_from_bytes",
    "manual_control_payload",
    "mode_names",
    "mode_params",
    "open_mavlink2",
    "parse_connection",
    "px4_mode_names",
    "rc_override_payload",
    "read_signing_key",
    "reset_parser",
    "statustext_detail",
    "validate_connection",
]
