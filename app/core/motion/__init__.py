"""Motion-platform output: washout cues, platform kinematics, UDP / serial output. No Qt.

Modules: `pose` (sign conventions), `cues` (specific force from telemetry), `washout`
(classical washout + presets), `platforms` (Stewart / seat models, geometry files, workspace
fit), `limiter` (velocity / acceleration limits on the pose), `packets` (MCMO and templates),
`sinks` (UDP / serial), `config` (`--motion-config`), `output` (`MotionOutput`, the thread).
Nothing here may run on, or wait for, the control path. May import `app.core.types` and
`app.core.xdg` only. See docs/motion-output.md.
"""
