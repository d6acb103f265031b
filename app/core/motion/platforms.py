"""Platform models: pose → actuator values, workspace limits, geometry files (JSON).

Models (all share `PlatformModel`):

- `StewartLinear` — 6-DOF Stewart platform with linear actuators. Leg vector
  l_i = T + R·p_i − b_i (T, R from the pose in the FLU geometry frame, home height added to
  T_z); actuator value = |l_i| in metres, limited by the stroke [min_length, max_length].
- `StewartRotary` — 6-DOF with rotary servos: crank of length a in a vertical plane at angle
  β_i, rod of length s. With d = l_i: L = |d|² − (s² − a²), M = 2a·d_z,
  N = 2a(d_x·cos β_i + d_y·sin β_i); servo angle α_i = asin(L / √(M² + N²)) − atan2(N, M)
  (radians, + = crank tip up); unreachable when |L| > √(M² + N²).
- `SeatPlatform` — 2-DOF (pitch, roll) or 3-DOF (pitch, roll, heave) seat on vertical
  actuators at (x_i, y_i) around the pivot: displacement
  dz_i = heave + x_i·sin θ + y_i·sin φ·cos θ (metres from mid-stroke).

A pose outside the workspace is scaled towards neutral (`fit_pose`, bisection on the scale
factor) until every actuator is within its limits. Geometry is validated on load with
`FILE: FIELD: problem` messages. Pure maths and file parsing only: no Qt, no sockets, no clocks.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from app.core import untrusted
from app.core.motion.pose import DOFS, Pose, Vec3, mat_vec, pose_to_flu
from app.core.xdg import resources_dir

KIND_STEWART_LINEAR = "stewart-linear"
KIND_STEWART_ROTARY = "stewart-rotary"
KIND_SEAT_2DOF = "seat-2dof"
KIND_SEAT_3DOF = "seat-3dof"
PLATFORM_KINDS: tuple[str, ...] = (
    KIND_STEWART_LINEAR,
    KIND_STEWART_ROTARY,
    KIND_SEAT_2DOF,
    KIND_SEAT_3DOF,
)

# Bisection steps in fit_pose: 2^-16 of the pose, far below any actuator's resolution.
FIT_ITERATIONS = 16


class PlatformError(ValueError):
    """A geometry file or object is invalid. `problems` are 'FILE: FIELD: what is wrong'."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


class PlatformModel(ABC):
    """Pose → actuator values for one platform. Subclasses set the attributes in __init__."""

    name: str
    kind: str
    dofs: frozenset[str]  # degrees of freedom the platform reproduces; others are dropped
    unit: str  # "m" (lengths / displacements) or "rad" (servo angles)
    limits: tuple[tuple[float, float], ...]  # per actuator (low, high) in `unit`

    @property
    def actuator_count(self) -> int:
        return len(self.limits)

    @abstractmethod
    def solve(self, pose: Pose) -> tuple[float, ...] | None:
        """Actuator values for the pose in `unit`, or None if the geometry cannot reach it."""

    def within_limits(self, values: Sequence[float] | None, margin: float = 0.0) -> bool:
        """All values within limits, each limit moved inwards by `margin` × its range."""
        if values is None:
            return False
        if margin == 0.0:
            return all(lo <= v <= hi for v, (lo, hi) in zip(values, self.limits, strict=True))
        for v, (lo, hi) in zip(values, self.limits, strict=True):
            m = margin * (hi - lo)
            if not lo + m <= v <= hi - m:
                return False
        return True

    def reachable(self, pose: Pose, margin: float = 0.0) -> bool:
        return self.within_limits(self.solve(pose.only(self.dofs)), margin)

    def normalise(self, values: Sequence[float]) -> tuple[float, ...]:
        """Actuator values as 0..1 of their range (not clamped: the output stage clamps)."""
        return tuple((v - lo) / (hi - lo) for v, (lo, hi) in zip(values, self.limits, strict=True))

    def clamp(self, values: Sequence[float]) -> tuple[tuple[float, ...], int]:
        """Values clamped into limits and how many needed it (the output's last guard)."""
        out: list[float] = []
        clamped = 0
        for v, (lo, hi) in zip(values, self.limits, strict=True):
            if v < lo or v > hi or v != v:  # v != v: NaN
                clamped += 1
                v = lo if v < lo else hi if v > hi else (lo + hi) / 2.0
            out.append(v)
        return tuple(out), clamped

    def describe(self) -> str:
        return f"{self.name} ({self.kind}, {self.actuator_count} actuators)"


class StewartLinear(PlatformModel):
    def __init__(
        self,
        name: str,
        base_anchors: Sequence[Vec3],
        platform_anchors: Sequence[Vec3],
        home_height: float,
        min_lengths: Sequence[float],
        max_lengths: Sequence[float],
    ) -> None:
        self.name = name
        self.kind = KIND_STEWART_LINEAR
        self.dofs = frozenset(DOFS)
        self.unit = "m"
        self.base = tuple(tuple(float(c) for c in b) for b in base_anchors)
        self.platform = tuple(tuple(float(c) for c in p) for p in platform_anchors)
        self.home_height = float(home_height)
        self.limits = tuple(
            (float(lo), float(hi)) for lo, hi in zip(min_lengths, max_lengths, strict=True)
        )

    def leg_vectors(self, pose: Pose) -> list[Vec3]:
        """l_i = T + R·p_i − b_i in the FLU frame (T includes the home height)."""
        t, r = pose_to_flu(pose)
        tz = t[2] + self.home_height
        legs: list[Vec3] = []
        for b, p in zip(self.base, self.platform, strict=True):
            rp = mat_vec(r, p)
            legs.append((t[0] + rp[0] - b[0], t[1] + rp[1] - b[1], tz + rp[2] - b[2]))
        return legs

    def solve(self, pose: Pose) -> tuple[float, ...]:
        return tuple(math.sqrt(x * x + y * y + z * z) for x, y, z in self.leg_vectors(pose))


class StewartRotary(StewartLinear):
    def __init__(
        self,
        name: str,
        base_anchors: Sequence[Vec3],
        platform_anchors: Sequence[Vec3],
        home_height: float,
        crank_length: float,
        rod_length: float,
        crank_directions: Sequence[float],
        min_angles: Sequence[float],
        max_angles: Sequence[float],
    ) -> None:
        super().__init__(name, base_anchors, platform_anchors, home_height, min_angles, max_angles)
        self.kind = KIND_STEWART_ROTARY
        self.unit = "rad"
        self.crank_length = float(crank_length)
        self.rod_length = float(rod_length)
        self.crank_directions = tuple(float(b) for b in crank_directions)
        self._trig = tuple((math.cos(b), math.sin(b)) for b in self.crank_directions)

    def solve(self, pose: Pose) -> tuple[float, ...] | None:
        a = self.crank_length
        k = self.rod_length * self.rod_length - a * a
        angles: list[float] = []
        for (dx, dy, dz), (cb, sb) in zip(self.leg_vectors(pose), self._trig, strict=True):
            big_l = dx * dx + dy * dy + dz * dz - k
            m = 2.0 * a * dz
            n = 2.0 * a * (dx * cb + dy * sb)
            norm = math.sqrt(m * m + n * n)
            if norm == 0.0 or abs(big_l) > norm:
                return None
            angles.append(math.asin(big_l / norm) - math.atan2(n, m))
        return tuple(angles)

    def crank_tip(self, leg: int, angle: float) -> Vec3:
        """Where the crank of `leg` ends at servo angle `angle` (FLU, for checks and drawing)."""
        bx, by, bz = self.base[leg]
        cb, sb = self._trig[leg]
        a = self.crank_length
        return (
            bx + a * math.cos(angle) * cb,
            by + a * math.cos(angle) * sb,
            bz + a * math.sin(angle),
        )

    @staticmethod
    def home_height_for(
        base: Sequence[Vec3],
        platform: Sequence[Vec3],
        crank_length: float,
        rod_length: float,
        crank_directions: Sequence[float],
    ) -> float:
        """The height at which every crank is level (angle 0), averaged over the legs."""
        heights = []
        for (bx, by, bz), (px, py, pz), beta in zip(base, platform, crank_directions, strict=True):
            ax = bx + crank_length * math.cos(beta)
            ay = by + crank_length * math.sin(beta)
            horizontal = (px - ax) ** 2 + (py - ay) ** 2
            if horizontal >= rod_length**2:
                raise ValueError("rod too short to reach the platform anchor")
            heights.append(math.sqrt(rod_length**2 - horizontal) - pz + bz)
        return sum(heights) / len(heights)


class SeatPlatform(PlatformModel):
    def __init__(
        self,
        name: str,
        kind: str,
        positions: Sequence[tuple[float, float]],
        strokes: Sequence[float],
    ) -> None:
        self.name = name
        self.kind = kind
        self.dofs = (
            frozenset({"roll", "pitch", "heave"})
            if kind == KIND_SEAT_3DOF
            else frozenset({"roll", "pitch"})
        )
        self.unit = "m"
        self.positions = tuple((float(x), float(y)) for x, y in positions)
        self.limits = tuple((-s / 2.0, s / 2.0) for s in strokes)

    def solve(self, pose: Pose) -> tuple[float, ...]:
        heave = pose.heave if "heave" in self.dofs else 0.0
        st = math.sin(pose.pitch)
        sr_ct = math.sin(pose.roll) * math.cos(pose.pitch)
        # FLU y is left: +roll (right side down) lowers points with y < 0.
        return tuple(heave + x * st + y * sr_ct for x, y in self.positions)


def fit_pose(model: PlatformModel, pose: Pose, margin: float = 0.0) -> tuple[Pose, float]:
    """The pose restricted to the model's DOFs and, if out of reach, scaled towards neutral.

    Returns (pose, scale) with scale in [0, 1]; every actuator of the returned pose is within
    its limits shrunk by `margin` × range (neutral must be within those: checked on load for
    margin 0, and MotionConfig keeps the margin small)."""
    pose = pose.only(model.dofs)
    if model.reachable(pose, margin):
        return pose, 1.0
    lo, hi = 0.0, 1.0
    for _ in range(FIT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if model.reachable(pose.scaled(mid), margin):
            lo = mid
        else:
            hi = mid
    return pose.scaled(lo), lo


# --- geometry files -------------------------------------------------------------------------


def platforms_dir() -> Path:
    """Shipped example geometries."""
    return resources_dir() / "platforms"


def shipped_platforms() -> dict[str, Path]:
    """Shipped geometry name (file stem) → path."""
    return {p.stem: p for p in sorted(platforms_dir().glob("*.json"))}


def load_platform(path: str | Path) -> PlatformModel:
    """Read and validate a geometry file; raises PlatformError naming the file and field."""
    path = Path(path)
    where = untrusted.display_path(path)
    try:
        # The same limits as the motion config that names the file (config.py).
        data = untrusted.read_json_file(path, max_bytes=1 << 20, max_depth=16)
    except FileNotFoundError:
        raise PlatformError([f"{where}: file not found"]) from None
    except OSError as exc:
        raise PlatformError([f"{where}: cannot read: {untrusted.os_error_text(exc)}"]) from None
    except untrusted.UntrustedInputError as exc:
        line = f"line {exc.line}" if exc.line is not None else "(file)"
        raise PlatformError([f"{where}: {line}: {exc.message}"]) from None
    return platform_from_dict(data, source=where)


def platform_from_dict(data: Any, source: str = "<platform>") -> PlatformModel:
    """Build a model from a geometry object (the JSON file's content)."""
    problems: list[str] = []
    if not isinstance(data, dict):
        raise PlatformError([f"{source}: expected a JSON object at the top level"])
    kind = data.get("kind")
    if kind not in PLATFORM_KINDS:
        raise PlatformError(
            [f"{source}: kind: must be one of {', '.join(PLATFORM_KINDS)}, got {kind!r}"]
        )
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        problems.append(f"{source}: name: must be a non-empty string")
        name = "platform"
    reader = _Reader(data, source, problems)
    known = {"kind", "name", "description"}
    model: PlatformModel | None = None
    if kind in (KIND_STEWART_LINEAR, KIND_STEWART_ROTARY):
        base = reader.points("base_anchors", 6)
        plat = reader.points("platform_anchors", 6)
        known |= {"base_anchors", "platform_anchors", "home_height"}
        if kind == KIND_STEWART_LINEAR:
            known |= {"min_length", "max_length"}
            home = reader.number("home_height", positive=True)
            lo = reader.per_leg("min_length", 6, positive=True)
            hi = reader.per_leg("max_length", 6, positive=True)
            if not problems:
                for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
                    if a >= b:
                        problems.append(
                            f"{source}: min_length[{i}]: {a} m is not below max_length {b} m"
                        )
            if not problems:
                model = StewartLinear(name, base, plat, home, lo, hi)
        else:
            known |= {
                "crank_length",
                "rod_length",
                "crank_directions_deg",
                "servo_min_deg",
                "servo_max_deg",
            }
            crank = reader.number("crank_length", positive=True)
            rod = reader.number("rod_length", positive=True)
            betas = [math.radians(b) for b in reader.per_leg("crank_directions_deg", 6)]
            lo = [math.radians(v) for v in reader.per_leg("servo_min_deg", 6)]
            hi = [math.radians(v) for v in reader.per_leg("servo_max_deg", 6)]
            if not problems and any(a >= b for a, b in zip(lo, hi, strict=True)):
                problems.append(
                    f"{source}: servo_min_deg: must be below servo_max_deg for every leg"
                )
            if not problems and rod <= crank:
                problems.append(
                    f"{source}: rod_length: must be longer than crank_length ({crank} m)"
                )
            home = 0.0
            if not problems:
                if "home_height" in data:
                    home = reader.number("home_height", positive=True)
                else:
                    try:
                        home = StewartRotary.home_height_for(base, plat, crank, rod, betas)
                    except ValueError:
                        problems.append(
                            f"{source}: rod_length: {rod} m cannot reach the platform anchors "
                            "with the cranks level; lengthen the rods or give home_height"
                        )
            if not problems:
                model = StewartRotary(name, base, plat, home, crank, rod, betas, lo, hi)
    else:
        count = 3 if kind == KIND_SEAT_3DOF else 2
        known |= {"actuators", "stroke"}
        positions = reader.planar_points("actuators", count)
        strokes = reader.per_leg("stroke", count, positive=True)
        if not problems:
            model = SeatPlatform(name, kind, positions, strokes)
    for key in data:
        if key not in known:
            problems.append(f"{source}: {key}: unknown field (known: {', '.join(sorted(known))})")
    if problems or model is None:
        raise PlatformError(problems or [f"{source}: invalid geometry"])
    values = model.solve(Pose())
    if not model.within_limits(values):
        shown = "unreachable" if values is None else ", ".join(f"{v:.4f}" for v in values)
        raise PlatformError(
            [
                f"{source}: home_height: the neutral pose is outside the actuator limits "
                f"(actuators at {shown} {model.unit}); adjust home_height or the limits"
            ]
        )
    return model


class _Reader:
    """Field readers that collect 'FILE: FIELD: problem' messages instead of raising."""

    def __init__(self, data: dict[str, Any], source: str, problems: list[str]) -> None:
        self.data, self.source, self.problems = data, source, problems

    def _bad(self, field: str, what: str) -> None:
        self.problems.append(f"{self.source}: {field}: {what}")

    @staticmethod
    def _is_number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    def number(self, field: str, *, positive: bool = False) -> float:
        v = self.data.get(field)
        if not self._is_number(v):
            self._bad(field, f"must be a number, got {v!r}")
            return 1.0
        if positive and v <= 0:
            self._bad(field, f"must be > 0, got {v}")
        return float(v)

    def per_leg(self, field: str, count: int, *, positive: bool = False) -> list[float]:
        """A number for every leg, or a list of `count` numbers."""
        v = self.data.get(field)
        values = [v] * count if self._is_number(v) else v
        if not isinstance(values, list) or len(values) != count:
            self._bad(field, f"must be a number or a list of {count} numbers, got {v!r}")
            return [1.0] * count
        out = []
        for i, x in enumerate(values):
            if not self._is_number(x):
                self._bad(f"{field}[{i}]", f"must be a number, got {x!r}")
                x = 1.0
            elif positive and x <= 0:
                self._bad(f"{field}[{i}]", f"must be > 0, got {x}")
            out.append(float(x))
        return out

    def points(self, field: str, count: int) -> list[Vec3]:
        v = self.data.get(field)
        if not isinstance(v, list) or len(v) != count:
            self._bad(field, f"must be a list of {count} [x, y, z] points in metres")
            return [(0.0, 0.0, 0.0)] * count
        out: list[Vec3] = []
        for i, p in enumerate(v):
            if not (isinstance(p, list) and len(p) == 3 and all(self._is_number(c) for c in p)):
                self._bad(f"{field}[{i}]", f"must be [x, y, z] numbers in metres, got {p!r}")
                out.append((0.0, 0.0, 0.0))
            else:
                out.append((float(p[0]), float(p[1]), float(p[2])))
        return out

    def planar_points(self, field: str, count: int) -> list[tuple[float, float]]:
        v = self.data.get(field)
        if not isinstance(v, list) or len(v) != count:
            self._bad(field, f'must be a list of {count} objects {{"x": m, "y": m}}')
            return [(0.0, 0.0)] * count
        out = []
        for i, p in enumerate(v):
            if not (
                isinstance(p, dict)
                and set(p) <= {"x", "y", "name"}
                and self._is_number(p.get("x"))
                and self._is_number(p.get("y"))
            ):
                self._bad(
                    f"{field}[{i}]", f'must be {{"x": m, "y": m}} (FLU, from the pivot), got {p!r}'
                )
                out.append((0.0, 0.0))
            else:
                out.append((float(p["x"]), float(p["y"])))
        return out
