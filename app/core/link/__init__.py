"""Link layer: the MAVLink ground-station link and what it is made of (connection strings,
payload encoding, send policy, command retries, telemetry parsing, statistics).

Owns the MAVLink socket: sends frames, heartbeats and commands, parses telemetry into
`VehicleState`. May import `app.core.types` only. Never imports input, processing, control,
sim, logs, motion or engine, and never Qt.
"""
