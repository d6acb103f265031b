"""Input-to-wire latency: kernel-style event writes → the app's core → MAVLink datagrams on UDP.

A writer process puts real `struct input_event` records into a pipe (ramps at 1 kHz and 125 Hz
report rates, isolated steps after rest); the app's CockpitCore (input loop, pipeline, safety,
link — what `motion-cockpit bridge` runs) reads them through `EvdevSource` and sends MANUAL_CONTROL
to a vehicle process on loopback. Latency = datagram receive time − event write time (both
`time.monotonic_ns()`). Each datagram's y (roll·1000) identifies the raw value behind it, because
the benchmark profile has no filter, no dead zone, no spike rejection and a linear curve.

Policies compared in one run, interleaved round by round: on-change (the default, rate cap
250 Hz, keepalive 50 Hz), fixed 50 Hz, and a QGroundControl-style fixed 25 Hz loop. Then, apart:
the shipped default filter (1€) to show what filtering costs, and the default policy with the
real main window alive (offscreen, its 60 Hz refresh reading the same core). And the same steps
over a live evemu stream (`ssh pi evemu-record ... | motion-cockpit bridge --source evemu:-`):
the writer prints `E:` lines into a pipe that `EvemuSource` reads, with the recorder started 1 s
and 0.5 s before the app (its queued start-up reports wait in the pipe) or after it.

Run: python benchmarks/latency.py [--quick] [--json PATH] [--no-gui] [--rounds N]. It measures;
it never changes the app's defaults, and a missed target is printed as missed. The window-alive
run is part of every round. `--trace` runs isolated steps only (headless and with the window)
with checkpoints along read → pipeline → safety → encode → sendto, to show where a step's time
goes.
"""

from __future__ import annotations

import argparse
import bisect
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from app.core.processing.profiles import FilterConfig
from benchmarks import _harness as h

POLICIES: dict[str, dict[str, Any]] = {
    "on-change": {"send_mode": "on-change", "rate_cap_hz": 250.0, "keepalive_hz": 50.0},
    "fixed-50": {"send_mode": "fixed", "fixed_hz": 50.0},
    "qgc-25": {"send_mode": "fixed", "fixed_hz": 25.0},
    # Diagnostic, not a shipped setting: the default with keepalive off, to show what the
    # keepalive's hold on the rate-cap slot costs an isolated step.
    "on-change-no-keepalive": {"send_mode": "on-change", "rate_cap_hz": 250.0, "keepalive_hz": 0.0},
}
SCENARIOS = ("ramp-1k", "ramp-125", "steps")
GUI_SCENARIOS = ("ramp-1k", "steps")
# Issue 23's control-path targets (ms): headless steps, and the window alive.
STEPS_P50_MS = 0.3
STEPS_P99_MS = 1.0
GUI_STEPS_P99_MS = 2.0
GUI_ADDS_P99_MS = 1.0  # the window may add at most this at p99 (steps and the 1 kHz stick)
# evemu-stream runs: how long the recorder ran before the app read the pipe (None: after it).
EVEMU_STREAMS: dict[str, float | None] = {
    "evemu, recorder 1 s before": 1.0,
    "evemu, recorder 0.5 s before": 0.5,
    "evemu, recorder after": None,
}
EVEMU_TARGET_MS = 0.5  # steps p50 over an evemu stream: within this of the evdev path
_SEGMENT_SCENARIO = {0: "ramp-1k", 2: "ramp-125", 4: "steps"}
RAMP_LO, RAMP_HI = 12, 1011
STEP_LO, STEP_HI, STEP_MIN_DELTA = 312, 712, 10
STEP_REST_MS = (40.0, 120.0)
HOLD_S = 0.15
# The shipped stick default (profiles/*.json roll/pitch/yaw axes).
SHIPPED_FILTER = FilterConfig(type="one_euro", min_cutoff=2.0, beta=5.0, d_cutoff=1.0)


def make_plan(ramp_s: float, steps_s: float, seed: int, scenarios=SCENARIOS) -> dict:
    """Writer plan: ramp 1 kHz (1 count/report: full sweep in ~1 s), hold, ramp 125 Hz (8 counts/
    report: the same speed), hold, isolated steps after 40–120 ms of rest."""
    n_steps = max(3, int(steps_s / (sum(STEP_REST_MS) / 2000.0)))
    ramp = {"kind": "ramp", "lo": RAMP_LO, "hi": RAMP_HI}
    hold = {"kind": "hold", "duration_s": HOLD_S}
    off = {"kind": "hold", "duration_s": 0.0}
    return {
        "start": h.CENTRE,
        "segments": [
            {**ramp, "rate_hz": 1000, "step": 1, "duration_s": ramp_s}
            if "ramp-1k" in scenarios
            else off,
            hold,
            {**ramp, "rate_hz": 125, "step": 8, "duration_s": ramp_s}
            if "ramp-125" in scenarios
            else off,
            hold,
            {
                "kind": "steps",
                "count": n_steps,
                "rest_ms": list(STEP_REST_MS),
                "lo": STEP_LO,
                "hi": STEP_HI,
                "min_delta": STEP_MIN_DELTA,
                "seed": seed,
            }
            if "steps" in scenarios
            else off,
        ],
    }


# ------------------------------------------------------------------ matching
def _runs(writes: np.ndarray) -> dict[int, list[tuple[int, np.ndarray, np.ndarray, int]]]:
    """Monotone runs of the ramp writes, by direction: (start_t, times, values, segment)."""
    by_dir: dict[int, list] = {1: [], -1: []}
    ramp = writes[np.isin(writes[:, 3], (0, 2))]
    if ramp.size == 0:
        return by_dir
    cut = np.flatnonzero((np.diff(ramp[:, 2]) != 0) | (np.diff(ramp[:, 3]) != 0)) + 1
    for run in np.split(ramp, cut):
        d = int(run[0, 2])
        by_dir[d].append((int(run[0, 0]), run[:, 0], run[:, 1], int(run[0, 3])))
    return by_dir


def analyse(
    writes: np.ndarray, datagrams: np.ndarray, table: np.ndarray, t_end_ns: int, cap_ns: int
) -> dict[str, Any]:
    """Latency per scenario for one core's run (raw lists; `_finish` summarises them).

    Every datagram's y is turned back into the raw level r it shows (inverse of the app's own
    raw→y table). Two views of the ramps:
    - report → wire (the pilot's view): for each report written, the first datagram at or after
      it whose level has reached that report's value in the run's direction. A fixed-rate loop
      shows up here: a report waits for the next tick.
    - datagram age: for each datagram carrying a new value, how long ago the input first reached
      that level (unfiltered: exactly the write that produced it; filtered: the lag).
    Repeats (keepalive, fixed-rate ticks with nothing new) carry no new y and are skipped.
    Steps: per step, the first datagram after it at 50 %, 90 % and 100 % of the way there, and
    how long before the step the previous datagram left (a keepalive reserves the rate-cap slot).
    """
    t0 = int(writes[0, 0])
    dg = datagrams[(datagrams[:, 0] >= t0 - 200_000_000) & (datagrams[:, 0] <= t_end_ns)]
    dg = dg[np.argsort(dg[:, 0], kind="stable")]
    raws = np.arange(table.size, dtype=np.float64)
    dg_t = dg[:, 0]
    dg_r = np.interp(dg[:, 3], table, raws)
    runs = _runs(writes)
    step_writes = writes[writes[:, 3] == 4]
    t_steps = int(step_writes[0, 0]) if step_writes.size else t_end_ns
    out: dict[str, Any] = {}
    for name, seg in (("ramp-1k", 0), ("ramp-125", 2)):
        out[name] = {
            "report_to_wire_ns": [],
            "datagram_age_ns": [],
            "reports_written": int(np.count_nonzero(writes[:, 3] == seg)),
            "reports_never_reached": 0,
        }
    # report → wire
    for d, run_list in runs.items():
        for _start, times, values, seg in run_list:
            slot = out[_SEGMENT_SCENARIO[seg]]
            j_a = int(np.searchsorted(dg_t, times[0], "left"))
            j_b = int(np.searchsorted(dg_t, min(int(times[-1]) + 500_000_000, t_steps), "right"))
            t_win = dg_t[j_a:j_b]
            if t_win.size == 0:
                slot["reports_never_reached"] += int(times.size)
                continue
            if d > 0:
                reach = np.maximum.accumulate(dg_r[j_a:j_b])
                j1 = np.searchsorted(reach, values - 1e-6, "left")
            else:
                reach = np.minimum.accumulate(dg_r[j_a:j_b])
                j1 = np.searchsorted(-reach, -values - 1e-6, "left")
            j0 = np.searchsorted(t_win, times, "left")
            j = np.maximum(j0, j1)
            ok = j < t_win.size
            slot["report_to_wire_ns"] += (t_win[j[ok]] - times[ok]).tolist()
            slot["reports_never_reached"] += int(np.count_nonzero(~ok))
    # datagram age
    starts = {d: [r[0] for r in runs[d]] for d in runs}
    unmatched = 0
    before = dg[dg_t < t0]
    prev_y = int(before[-1, 3]) if before.size else int(table[h.CENTRE])
    for k in np.flatnonzero((dg_t >= t0) & (dg_t < t_steps)):
        t, y = int(dg_t[k]), int(dg[k, 3])
        if y == prev_y:
            continue  # a resend of what is already on the wire
        d = 1 if y > prev_y else -1
        prev_y = y
        r = float(dg_r[k])
        i = bisect.bisect_right(starts[d], t) - 1
        if i < 0:
            unmatched += 1
            continue
        _, times, values, seg = runs[d][i]
        idx = (
            int(np.searchsorted(values, r - 1e-6, "left"))
            if d > 0
            else int(np.searchsorted(-values, -r - 1e-6, "left"))
        )
        if idx >= values.size or times[idx] > t:
            unmatched += 1
            continue
        out[_SEGMENT_SCENARIO[seg]]["datagram_age_ns"].append(t - int(times[idx]))
    out["unmatched_datagrams"] = unmatched
    out["steps"] = _analyse_steps(step_writes, dg, table, t_end_ns, cap_ns)
    return out


def _analyse_steps(
    steps: np.ndarray, dg: np.ndarray, table: np.ndarray, t_end_ns: int, cap_ns: int
) -> dict[str, Any]:
    res: dict[str, Any] = {
        "steps_written": int(steps.shape[0]),
        "first_change_ns": [],
        "t50_ns": [],
        "t90_ns": [],
        "t100_ns": [],
        "final_progress": [],
        "after_recent_send_ns": [],  # t100 of steps that met a send's rate-cap slot
        "after_quiet_ns": [],  # t100 of the others
    }
    for k in range(steps.shape[0]):
        t_k = int(steps[k, 0])
        t_next = int(steps[k + 1, 0]) if k + 1 < steps.shape[0] else t_end_ns
        y1 = int(table[int(steps[k, 1])])
        seen = dg[dg[:, 0] < t_k]
        y0 = int(seen[-1, 3]) if seen.size else int(table[h.CENTRE])
        gap = t_k - int(seen[-1, 0]) if seen.size else None
        if y1 == y0:
            continue
        window = dg[(dg[:, 0] >= t_k) & (dg[:, 0] < t_next)]
        progress = (window[:, 3] - y0) / (y1 - y0)
        times = window[:, 0] - t_k
        for target, key in ((1e-9, "first_change_ns"), (0.5, "t50_ns"), (0.9, "t90_ns")):
            hit = np.flatnonzero(progress >= target)
            if hit.size:
                res[key].append(int(times[hit[0]]))
        hit = np.flatnonzero(progress >= 1.0 - 1e-9)
        if hit.size:
            res["t100_ns"].append(int(times[hit[0]]))
            # A send reserved the rate-cap slot just before the step: the previous datagram
            # arrived < 1/rate_cap before it, or one with the old value (a keepalive decided
            # just before the step) arrived after it.
            raced = bool(np.any(window[: hit[0], 3] == y0))
            recent = raced or (gap is not None and gap < cap_ns)
            res["after_recent_send_ns" if recent else "after_quiet_ns"].append(int(times[hit[0]]))
        res["final_progress"].append(float(progress[-1]) if progress.size else 0.0)
    return res


# ------------------------------------------------------------------ running
def run_headless(
    vehicle: h.UdpVehicle, profile_path: Path, policy: dict[str, Any], plan: dict
) -> tuple[np.ndarray, int, dict[str, Any]]:
    with h.headless_core(vehicle.url, profile_path, policy) as run:
        writer = h.EventWriter(run.device, plan)
        writes = writer.wait()
        time.sleep(0.1)  # the last deferred / fixed-rate send
        t_end = time.monotonic_ns()
        stats = run.core.link.stats()
    return writes, t_end, _link_view(stats)


def run_evemu_stream(
    vehicle: h.UdpVehicle,
    profile_path: Path,
    policy: dict[str, Any],
    plan: dict,
    head_start_s: float | None,
) -> tuple[np.ndarray, int, dict[str, Any]]:
    with h.headless_evemu_core(vehicle.url, profile_path, policy, head_start_s) as run:
        writer = h.EventWriter(run.device, plan)
        writes = writer.wait()
        time.sleep(0.1)  # the last deferred send
        t_end = time.monotonic_ns()
        stats = run.core.link.stats()
    return writes, t_end, _link_view(stats)


def run_with_gui(
    vehicle: h.UdpVehicle, profile_path: Path, policy: dict[str, Any], plan: dict
) -> tuple[np.ndarray, int, dict[str, Any]]:
    session = h.WindowSession(vehicle.url, profile_path, policy)
    try:
        session.engage()
        count0 = session.window.refresh_count
        t0 = time.monotonic()
        writer = h.EventWriter(session.device, plan)
        session.run_until(lambda: not writer.running())
        writes = writer.wait()
        t_settle = time.monotonic() + 0.1  # the last deferred / fixed-rate send
        session.run_until(lambda: time.monotonic() >= t_settle)
        t_end = time.monotonic_ns()
        elapsed = time.monotonic() - t0
        view = _link_view(session.core.link.stats())
        view["gui_refreshes"] = session.window.refresh_count - count0
        view["gui_refresh_hz"] = view["gui_refreshes"] / elapsed if elapsed > 0 else None
    finally:
        session.close()
    return writes, t_end, view


def _gui_view(views: list[dict[str, Any]]) -> dict[str, Any]:
    """The window-alive rounds' link views as one: refreshes summed, the rest per round."""
    hz = [v["gui_refresh_hz"] for v in views if v.get("gui_refresh_hz")]
    return {
        **views[-1],
        "gui_refreshes": sum(v["gui_refreshes"] for v in views),
        "gui_refresh_hz": sum(hz) / len(hz) if hz else None,
        "rounds": views,
    }


def _link_view(stats: Any) -> dict[str, Any]:
    """The app's own view: event read → sendto (LinkStats over its last 2000 frames)."""
    return {
        "app_read_to_send_p50_ms": stats.latency_p50_ms,
        "app_read_to_send_p99_ms": stats.latency_p99_ms,
        "frames_sent": stats.frames_sent,
        "keepalives_sent": stats.keepalives_sent,
        "frames_superseded": stats.frames_superseded,
    }


def _merge(acc: dict[str, Any], part: dict[str, Any]) -> None:
    """Add one run's raw lists and counts into `acc`."""
    for key, value in part.items():
        if isinstance(value, dict):
            _merge(acc.setdefault(key, {}), value)
        elif isinstance(value, list):
            acc[key] = acc.get(key, []) + value
        else:
            acc[key] = acc.get(key, 0) + value


def _finish(acc: dict[str, Any]) -> dict[str, Any]:
    """Raw lists → summaries (n, p50 / p99 / max / mean ms). The scenario's headline p50/p99 is
    report → wire for ramps and time to the full step for steps."""
    out: dict[str, Any] = {}
    for name in ("ramp-1k", "ramp-125"):
        slot = acc.get(name)
        if not slot or not slot.get("reports_written"):
            continue
        out[name] = {
            **h.summary_ms(slot["report_to_wire_ns"]),
            "reports_written": slot["reports_written"],
            "reports_never_reached": slot["reports_never_reached"],
            "datagram_age": h.summary_ms(slot["datagram_age_ns"]),
        }
    steps = acc.get("steps", {})
    if steps.get("steps_written"):
        final = np.asarray(steps["final_progress"], dtype=np.float64)
        n = steps["steps_written"]
        out["steps"] = {
            **h.summary_ms(steps["t100_ns"]),
            "steps_written": n,
            "first_change": h.summary_ms(steps["first_change_ns"]),
            "to_50pct": h.summary_ms(steps["t50_ns"]),
            "to_90pct": h.summary_ms(steps["t90_ns"]),
            "reached_90pct_fraction": len(steps["t90_ns"]) / n,
            "reached_100pct_fraction": len(steps["t100_ns"]) / n,
            "final_progress_p50": float(np.median(final)) if final.size else None,
            "after_recent_send": h.summary_ms(steps["after_recent_send_ns"]),
            "after_quiet": h.summary_ms(steps["after_quiet_ns"]),
        }
    out["unmatched_datagrams"] = acc.get("unmatched_datagrams", 0)
    return out


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


# ------------------------------------------------------------------ checkpoint trace (--trace)
TRACE_STAGES = (
    ("wake", "write → the input loop's wait returns (kernel wake-up + GIL)"),
    ("read", "wait returned → events read and stamped"),
    ("pipeline", "read stamp → the frame's decision starts (pipeline, batch, round flush)"),
    ("safety", "decision starts → link.submit (safety authority)"),
    ("schedule", "link.submit → send starts (wire key, send policy)"),
    ("encode", "send starts → write starts (payload encode, send lock)"),
    ("sendto", "write: pack + sendto (the kernel delivers and wakes the vehicle inside it)"),
    ("deliver", "sendto returned → vehicle's recvfrom returned (negative: woke inside sendto)"),
    ("total", "write → vehicle's recvfrom (what the latency tables measure)"),
    ("after_send", "sendto returned → the input thread waits again (rest of the round)"),
)


def run_traced(
    vehicle: h.UdpVehicle, profile_path: Path, policy: dict[str, Any], plan: dict
) -> tuple[np.ndarray, int, h.CheckpointProbes]:
    probes: list[h.CheckpointProbes] = []

    def install(core: Any) -> None:
        probes.append(h.CheckpointProbes(core))

    with h.headless_core(vehicle.url, profile_path, policy, setup=install) as run:
        writer = h.EventWriter(run.device, plan)
        writes = writer.wait()
        time.sleep(0.1)
        t_end = time.monotonic_ns()
    probes[0].close()
    return writes, t_end, probes[0]


def run_traced_with_gui(
    vehicle: h.UdpVehicle, profile_path: Path, policy: dict[str, Any], plan: dict
) -> tuple[np.ndarray, int, h.CheckpointProbes]:
    """As `run_with_gui`, with checkpoints on the window's core (installed once it runs)."""
    session = h.WindowSession(vehicle.url, profile_path, policy)
    try:
        session.engage()
        probes = h.CheckpointProbes(session.core)
        writer = h.EventWriter(session.device, plan)
        session.run_until(lambda: not writer.running())
        writes = writer.wait()
        t_settle = time.monotonic() + 0.1
        session.run_until(lambda: time.monotonic() >= t_settle)
        t_end = time.monotonic_ns()
    finally:
        session.close()
    probes.close()
    return writes, t_end, probes


def trace_breakdown(
    writes: np.ndarray, datagrams: np.ndarray, table: np.ndarray, p: h.CheckpointProbes
) -> dict[str, list[int]]:
    """Per isolated step, the time spent in each stage of TRACE_STAGES (ns), plus flags of what
    else happened meanwhile: a collection (`gc`), another thread's write (`other_write`)."""
    steps = writes[writes[:, 3] == 4]
    polls = np.asarray([r[1] for r in p.polls if r[2] > 0], dtype=np.int64)
    wait_starts = np.asarray([r[0] for r in p.polls], dtype=np.int64)
    by_event: dict[str, dict[int, tuple]] = {"decide": {}, "submit": {}, "send": {}}
    for t0, t1, ev in p.decides:
        by_event["decide"].setdefault(ev, (t0, t1))
    for t0, t1, ev in p.submits:
        by_event["submit"].setdefault(ev, (t0, t1))
    for t0, t1, keepalive, ev in p.sends:
        if not keepalive:
            by_event["send"].setdefault(ev, (t0, t1))
    reads = np.asarray(sorted({r[1] for r in p.batches}), dtype=np.int64)
    write_starts = np.asarray([w[0] for w in p.writes], dtype=np.int64)
    dg = datagrams[np.argsort(datagrams[:, 0], kind="stable")]
    out: dict[str, list[int]] = {name: [] for name, _ in TRACE_STAGES}
    out.update(gc=[], other_write=[], step_index=[])
    input_ident = None
    for k in range(steps.shape[0]):
        t_w, value = int(steps[k, 0]), int(steps[k, 1])
        i = int(np.searchsorted(polls, t_w))
        j = int(np.searchsorted(reads, t_w))
        if i >= polls.size or j >= reads.size:
            continue
        t_poll, t_read = int(polls[i]), int(reads[j])
        dec, sub, snd = (by_event[n].get(t_read) for n in ("decide", "submit", "send"))
        if dec is None or sub is None or snd is None:
            continue  # not sent on this event (deferred by the rate cap: the timer sent it)
        w = int(np.searchsorted(write_starts, snd[0]))
        if w >= write_starts.size:
            continue
        wr = p.writes[w]
        input_ident = wr[2] if input_ident is None else input_ident
        hit = np.flatnonzero((dg[:, 0] >= t_w) & (dg[:, 3] == table[value]))
        if hit.size == 0:
            continue
        t_recv = int(dg[hit[0], 0])
        n = int(np.searchsorted(wait_starts, wr[1]))
        t_wait = int(wait_starts[n]) if n < wait_starts.size else wr[1]
        for name, value_ns in (
            ("wake", t_poll - t_w),
            ("read", t_read - t_poll),
            ("pipeline", dec[0] - t_read),
            ("safety", sub[0] - dec[0]),
            ("schedule", snd[0] - sub[0]),
            ("encode", wr[0] - snd[0]),
            ("sendto", wr[1] - wr[0]),
            ("deliver", t_recv - wr[1]),
            ("total", t_recv - t_w),
            ("after_send", t_wait - wr[1]),
        ):
            out[name].append(int(value_ns))
        out["gc"].append(int(any(a < t_recv and b > t_w for a, b, _g in p.gc)))
        out["other_write"].append(
            int(any(a < t_recv and b > t_w and ident != wr[2] for a, b, ident in p.writes))
        )
        out["step_index"].append(k)
    return out


def _trace_summary(parts: dict[str, list[int]], n_steps: int) -> dict[str, Any]:
    total = np.asarray(parts["total"], dtype=np.float64)
    slow = total >= np.percentile(total, 95) if total.size else np.zeros(0, dtype=bool)
    stages = {}
    for name, text in TRACE_STAGES:
        values = np.asarray(parts[name], dtype=np.int64)
        stages[name] = {
            "what": text,
            **h.summary_us(values),
            "slowest_5pct_mean_us": float(values[slow].mean() / 1e3) if slow.any() else None,
        }
    gc_flags = np.asarray(parts["gc"], dtype=bool)
    other = np.asarray(parts["other_write"], dtype=bool)
    return {
        "steps_written": n_steps,
        "steps_traced": int(total.size),
        "stages": stages,
        "steps_with_gc": int(gc_flags.sum()),
        "steps_with_another_threads_write": int(other.sum()),
        "total_p99_with_gc_us": float(np.percentile(total[gc_flags], 99) / 1e3)
        if gc_flags.any()
        else None,
        "total_p50_with_another_write_us": float(np.median(total[other]) / 1e3)
        if other.any()
        else None,
        "total_p50_others_us": float(np.median(total[~other]) / 1e3) if (~other).any() else None,
    }


def run_trace(args: argparse.Namespace, switch_s: float) -> int:
    """Isolated steps only, on-change policy, a fresh core per round, with checkpoints."""
    rounds = args.rounds or (1 if args.quick else 5)
    steps_s = 0.5 if args.quick else 4.0
    machine = h.machine_info()
    info = h.bench_device_info()
    vehicle = h.UdpVehicle()
    started = time.monotonic()
    runs: dict[str, list[tuple[np.ndarray, h.CheckpointProbes]]] = {"headless": []}
    if not args.no_gui:
        runs["window alive"] = []
    with tempfile.TemporaryDirectory(prefix="mc-bench-") as tmp:
        plain = h.bench_profile()
        plain_path = h.write_profile(plain, Path(tmp))
        table = h.roll_table(info, plain)
        try:
            for r in range(rounds):
                plan = make_plan(0.0, steps_s, seed=100 * r + 9, scenarios=("steps",))
                for where, run in (("headless", run_traced), ("window alive", run_traced_with_gui)):
                    if where not in runs:
                        continue
                    writes, _t_end, probes = run(vehicle, plain_path, POLICIES["on-change"], plan)
                    runs[where].append((writes, probes))
                    print(f"trace round {r + 1}/{rounds} {where}: {writes.shape[0]} steps")
        finally:
            datagrams = vehicle.stop()
    summaries = {}
    for where, where_runs in runs.items():
        parts: dict[str, list[int]] = {}
        n_steps = 0
        for writes, probes in where_runs:
            n_steps += int(np.count_nonzero(writes[:, 3] == 4))
            for key, values in trace_breakdown(writes, datagrams, table, probes).items():
                parts[key] = parts.get(key, []) + values
        summary = _trace_summary(parts, n_steps)
        gcs = [g for _w, p in where_runs for g in p.gc]
        summary["collections"] = {
            "count": len(gcs),
            "by_generation": {str(g): sum(1 for c in gcs if c[2] == g) for g in (0, 1, 2)},
            "pause": h.summary_us([b - a for a, b, _g in gcs]),
        }
        summaries[where] = summary
    data = {
        "benchmark": "latency-trace",
        "quick": args.quick,
        "machine": machine,
        "wall_time_s": time.monotonic() - started,
        "switch_interval_s": switch_s,
        "config": {"rounds": rounds, "steps_s_per_round": steps_s, "policy": "on-change"},
        "trace": summaries,
    }
    path = h.write_json(data, args.json, "latency-trace")
    for where, summary in summaries.items():
        _print_trace(where, summary, switch_s)
    print(f"\nwrote {path}")
    return 0


def _print_trace(where: str, summary: dict[str, Any], switch_s: float) -> None:
    rows = [
        [
            name,
            str(s["n"]),
            h.fmt(s["p50_us"], 1),
            h.fmt(s["p99_us"], 1),
            h.fmt(s["max_us"], 1),
            h.fmt(s["slowest_5pct_mean_us"], 1),
            s["what"],
        ]
        for name, s in summary["stages"].items()
    ]
    h.print_table(
        f"Checkpoints of an isolated step, {where} (µs; {summary['steps_traced']} of "
        f"{summary['steps_written']} steps traced, switch interval {switch_s * 1000:g} ms)",
        ["stage", "n", "p50", "p99", "max", "slowest 5 % mean", "what"],
        rows,
    )
    c = summary["collections"]
    print(
        f"collections during the runs: {c['count']} (gen 0/1/2: "
        f"{'/'.join(str(v) for v in c['by_generation'].values())}), pause p50 "
        f"{h.fmt(c['pause']['p50_us'], 1)} µs, max {h.fmt(c['pause']['max_us'], 1)} µs; "
        f"steps with a collection in flight: {summary['steps_with_gc']}; steps with another "
        f"thread's write in flight: {summary['steps_with_another_threads_write']} (total p50 "
        f"{h.fmt(summary['total_p50_with_another_write_us'], 1)} µs against "
        f"{h.fmt(summary['total_p50_others_us'], 1)} µs)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="~1 s per scenario (smoke test)")
    parser.add_argument("--json", type=Path, help="output file (default benchmarks/results/)")
    parser.add_argument("--no-gui", action="store_true", help="skip the run with the window")
    parser.add_argument("--rounds", type=int, help="interleaved rounds (default 5, quick 1)")
    parser.add_argument(
        "--switch-interval",
        type=float,
        metavar="S",
        help="GIL switch interval in seconds (default: what motion-cockpit sets)",
    )
    parser.add_argument(
        "--trace",
        action="store_true",
        help="only isolated steps, headless, with checkpoints: where a step's time goes",
    )
    args = parser.parse_args(argv)
    switch_s = h.use_app_switch_interval(args.switch_interval)
    if args.trace:
        return run_trace(args, switch_s)
    rounds = args.rounds or (1 if args.quick else 5)
    ramp_s, steps_s = (0.4, 0.5) if args.quick else (2.0, 4.0)
    machine = h.machine_info()
    info = h.bench_device_info()
    vehicle = h.UdpVehicle()
    acc: dict[str, dict[str, Any]] = {name: {} for name in POLICIES}
    link_views: dict[str, list[dict[str, Any]]] = {name: [] for name in POLICIES}
    extra: dict[str, dict[str, Any]] = {}
    extra_views: dict[str, dict[str, Any]] = {}
    gui_error: str | None = None
    evemu_runs: dict[str, list[tuple[np.ndarray, int]]] = {}
    evemu_views: dict[str, list[dict[str, Any]]] = {}
    gui_views: list[dict[str, Any]] = []
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mc-bench-") as tmp:
        plain = h.bench_profile()
        plain_path = h.write_profile(plain, Path(tmp))
        filtered_path = h.write_profile(
            h.bench_profile(SHIPPED_FILTER, "benchmark-1euro"), Path(tmp)
        )
        table = h.roll_table(info, plain)
        if np.any(np.diff(table) <= 0):
            raise SystemExit("latency: raw→y table is not strictly increasing; cannot match")
        try:
            for r in range(rounds):
                order = list(POLICIES)
                order = order[r % len(order) :] + order[: r % len(order)]  # rotate who goes first
                for name in order:
                    plan = make_plan(ramp_s, steps_s, seed=100 * r + len(name))
                    writes, t_end, view = run_headless(vehicle, plain_path, POLICIES[name], plan)
                    link_views[name].append(view)
                    extra.setdefault(f"_{name}", []).append((writes, t_end))
                    print(f"round {r + 1}/{rounds} {name}: {writes.shape[0]} reports", flush=True)
                for k, (name, head_start) in enumerate(EVEMU_STREAMS.items()):
                    plan = make_plan(ramp_s, steps_s, seed=100 * r + 50 + k, scenarios=("steps",))
                    writes, t_end, view = run_evemu_stream(
                        vehicle, plain_path, POLICIES["on-change"], plan, head_start
                    )
                    evemu_runs.setdefault(name, []).append((writes, t_end))
                    evemu_views.setdefault(name, []).append(view)
                    print(f"round {r + 1}/{rounds} {name}: {writes.shape[0]} steps", flush=True)
                if not args.no_gui:
                    # The window alive in every round, so it meets the same minutes of the
                    # machine as the headless policies (the GUI-alive p99 needs the steps).
                    plan = make_plan(ramp_s, steps_s, seed=100 * r + 11, scenarios=GUI_SCENARIOS)
                    writes, t_end, view = run_with_gui(
                        vehicle, plain_path, POLICIES["on-change"], plan
                    )
                    extra.setdefault("_gui", []).append((writes, t_end))
                    gui_views.append(view)
                    print(f"round {r + 1}/{rounds} window alive: {writes.shape[0]} reports")
            plan = make_plan(ramp_s, steps_s, seed=7, scenarios=("ramp-1k", "steps"))
            writes, t_end, view = run_headless(vehicle, filtered_path, POLICIES["on-change"], plan)
            extra["_filtered"] = [(writes, t_end)]
            extra_views["filtered"] = view
            print("shipped 1€ filter run done", flush=True)
            if gui_views:
                extra_views["gui"] = _gui_view(gui_views)
        finally:
            datagrams = vehicle.stop()
    cap_ns = int(1e9 / POLICIES["on-change"]["rate_cap_hz"])
    for name in POLICIES:
        for writes, t_end in extra[f"_{name}"]:
            _merge(acc[name], analyse(writes, datagrams, table, t_end, cap_ns))
    results = {name: _finish(acc[name]) for name in POLICIES}
    side: dict[str, Any] = {}
    for key in ("filtered", "gui"):
        if f"_{key}" in extra:
            part: dict[str, Any] = {}
            for writes, t_end in extra[f"_{key}"]:
                _merge(part, analyse(writes, datagrams, table, t_end, cap_ns))
            side[key] = {**_finish(part), "link": extra_views[key]}
    evemu_results: dict[str, Any] = {}
    for name, runs in evemu_runs.items():
        part = {}
        for writes, t_end in runs:
            _merge(part, analyse(writes, datagrams, table, t_end, cap_ns))
        evemu_results[name] = {
            **_finish(part),
            "recorder_head_start_s": EVEMU_STREAMS[name],
            "link": evemu_views[name],
        }
    data = {
        "benchmark": "latency",
        "quick": args.quick,
        "machine": machine,
        "wall_time_s": time.monotonic() - started,
        "config": {
            "rounds": rounds,
            "ramp_s_per_round": ramp_s,
            "steps_s_per_round": steps_s,
            "policies": POLICIES,
            "profile": "no filter, no dead zone, no spike rejection, linear curve, absinfo range",
            "filtered_profile": "as above with the shipped 1€ filter "
            f"(min_cutoff {SHIPPED_FILTER.min_cutoff}, beta {SHIPPED_FILTER.beta}, "
            f"d_cutoff {SHIPPED_FILTER.d_cutoff})",
            "ramp": f"triangle {RAMP_LO}..{RAMP_HI} of 0..{h.AXIS_MAX}: 1 count/report at 1 kHz, "
            "8 counts/report at 125 Hz (a full sweep in ~1 s)",
            "steps": f"random {STEP_LO}..{STEP_HI} (≥{STEP_MIN_DELTA} counts) after "
            f"{STEP_REST_MS[0]:g}–{STEP_REST_MS[1]:g} ms of rest",
            "latency": "vehicle-process recvfrom return − writer-process pre-write "
            "monotonic_ns; only datagrams carrying a new value count",
        },
        "switch_interval_s": switch_s,
        "gui_error": gui_error,
        "policies": results,
        "link_stats": link_views,
        "evemu_stream": evemu_results,
        **side,
    }
    data["ratios"] = _ratios(results)
    data["targets"] = _targets(results, side, evemu_results)
    data["scenario_targets"] = _scenario_targets(results, side)
    path = h.write_json(data, args.json, "latency")
    _print(data)
    print(f"\nwrote {path}")
    return 0


def _ratios(results: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    base = results["on-change"]
    for scenario in SCENARIOS:
        if scenario not in base:
            continue
        row = {}
        for other in ("fixed-50", "qgc-25"):
            for q in ("p50_ms", "p99_ms"):
                row[f"{other}/on-change {q[:3]}"] = _ratio(
                    results[other].get(scenario, {}).get(q), base[scenario].get(q)
                )
        out[scenario] = row
    return out


def _targets(
    results: dict[str, Any], side: dict[str, Any], evemu_results: dict[str, Any]
) -> list[dict[str, Any]]:
    base = results["on-change"]
    cap_ms = 1000.0 / POLICIES["on-change"]["rate_cap_hz"]
    out = []

    def add(name: str, target: str, measured: float | None, met: bool | None) -> None:
        out.append({"target": name, "bound": target, "measured": measured, "met": met})

    p50 = base.get("steps", {}).get("p50_ms")
    add(
        "isolated steps p50 (on-change)",
        f"≤ {STEPS_P50_MS:g} ms",
        p50,
        None if p50 is None else p50 <= STEPS_P50_MS,
    )
    p99 = base.get("steps", {}).get("p99_ms")
    add(
        "isolated steps p99 (on-change)",
        f"≤ {STEPS_P99_MS:g} ms",
        p99,
        None if p99 is None else p99 <= STEPS_P99_MS,
    )
    for scenario in ("ramp-1k", "ramp-125"):
        p99 = base.get(scenario, {}).get("p99_ms")
        add(
            f"{scenario} p99 (on-change)",
            f"< {cap_ms + 1:g} ms (1/rate_cap + 1 ms)",
            p99,
            None if p99 is None else p99 < cap_ms + 1.0,
        )
    for scenario in SCENARIOS:
        ratio = _ratio(
            results["qgc-25"].get(scenario, {}).get("p50_ms"), base.get(scenario, {}).get("p50_ms")
        )
        add(
            f"{scenario}: 25 Hz loop p50 / on-change p50",
            "≥ 20×",
            ratio,
            None if ratio is None else ratio >= 20.0,
        )
    evdev_p50 = base.get("steps", {}).get("p50_ms")
    for name, res in evemu_results.items():
        p50 = res.get("steps", {}).get("p50_ms")
        diff = None if p50 is None or evdev_p50 is None else p50 - evdev_p50
        add(
            f"steps p50, {name}, minus evdev (on-change)",
            f"≤ {EVEMU_TARGET_MS:g} ms",
            diff,
            None if diff is None else diff <= EVEMU_TARGET_MS,
        )
    gui = side.get("gui")
    if gui is not None:
        g = gui.get("steps", {}).get("p99_ms")
        add(
            "isolated steps p99, window alive",
            f"≤ {GUI_STEPS_P99_MS:g} ms",
            g,
            None if g is None else g <= GUI_STEPS_P99_MS,
        )
        for scenario in GUI_SCENARIOS:
            g = gui.get(scenario, {}).get("p99_ms")
            b = base.get(scenario, {}).get("p99_ms")
            diff = None if g is None or b is None else g - b
            add(
                f"{scenario} p99, window alive minus headless",
                f"≤ {GUI_ADDS_P99_MS:g} ms (the window adds at most that)",
                diff,
                None if diff is None else diff <= GUI_ADDS_P99_MS,
            )
    return out


def _scenario_targets(results: dict[str, Any], side: dict[str, Any]) -> list[dict[str, Any]]:
    """p50 / p99 per control-path scenario against its issue-23 bound (None: no bound)."""
    base = results["on-change"]
    cap_ms = 1000.0 / POLICIES["on-change"]["rate_cap_hz"]
    rows = [
        ("headless", "steps", base.get("steps"), STEPS_P50_MS, STEPS_P99_MS),
        ("headless", "ramp-1k", base.get("ramp-1k"), None, cap_ms + 1.0),
        ("headless", "ramp-125", base.get("ramp-125"), None, cap_ms + 1.0),
    ]
    gui = side.get("gui")
    if gui is not None:
        b = base.get("ramp-1k", {}).get("p99_ms")
        rows += [
            ("window alive", "steps", gui.get("steps"), None, GUI_STEPS_P99_MS),
            (
                "window alive",
                "ramp-1k",
                gui.get("ramp-1k"),
                None,
                None if b is None else b + GUI_ADDS_P99_MS,
            ),
        ]
    out = []
    for where, scenario, res, p50_bound, p99_bound in rows:
        if not res:
            continue
        p50, p99 = res.get("p50_ms"), res.get("p99_ms")
        checks = [
            v <= bound
            for v, bound in ((p50, p50_bound), (p99, p99_bound))
            if bound is not None and v is not None
        ]
        out.append(
            {
                "where": where,
                "scenario": scenario,
                "n": res.get("n"),
                "p50_ms": p50,
                "p99_ms": p99,
                "p50_bound_ms": p50_bound,
                "p99_bound_ms": p99_bound,
                "met": all(checks) if checks else None,
            }
        )
    return out


def _rows(label: str, res: dict[str, Any]) -> list[list[str]]:
    rows = []
    for scenario in SCENARIOS:
        s = res.get(scenario)
        if s is None:
            continue
        age = s.get("datagram_age", {})
        rows.append(
            [
                label,
                scenario,
                str(s["n"]),
                h.fmt(s["p50_ms"]),
                h.fmt(s["p99_ms"]),
                h.fmt(s["max_ms"]),
                h.fmt(s["mean_ms"]),
                h.fmt(age.get("p50_ms")),
                h.fmt(age.get("p99_ms")),
            ]
        )
    return rows


def _print(data: dict[str, Any]) -> None:
    print(f"\nGIL switch interval: {data['switch_interval_s'] * 1000:g} ms")
    if data.get("gui_error"):
        print(f"no run with the window alive: {data['gui_error']}")
    rows = []
    for name, res in data["policies"].items():
        rows += _rows(name, res)
    for key, label in (("filtered", "1€ shipped"), ("gui", "on-change+GUI")):
        if key in data:
            rows += _rows(label, data[key])
    for name, res in data.get("evemu_stream", {}).items():
        rows += _rows(name, res)
    headers = ["policy", "scenario", "n", "p50 ms", "p99 ms", "max ms", "mean ms"]
    headers += ["age p50", "age p99"]
    h.print_table(
        "Input-to-wire latency: report written → datagram received showing it "
        "(ramps: every report; steps: time to the full step; age: of each new datagram's value)",
        headers,
        rows,
    )
    st = data["policies"]["on-change"].get("steps")
    if st:
        print(
            "\non-change steps that met a send's rate-cap slot (a datagram < 1/rate_cap before, "
            "or a keepalive in flight): "
            f"n={st['after_recent_send']['n']} p50 {h.fmt(st['after_recent_send']['p50_ms'])} ms; "
            f"others n={st['after_quiet']['n']} p50 {h.fmt(st['after_quiet']['p50_ms'])} ms"
        )
    f = data.get("filtered", {}).get("steps")
    if f:
        print(
            f"1€ steps: first change p50 {h.fmt(f['first_change']['p50_ms'])} ms; "
            f"50 % reached in {f['to_50pct']['n']}/{f['steps_written']}, "
            f"90 % in {f['to_90pct']['n']}/{f['steps_written']} steps; after a single-report step "
            f"the output stops at {f['final_progress_p50'] or 0.0:.0%} of it (median)"
        )
    rrows = [[s, *(h.fmt(v, 1) for v in r.values())] for s, r in data["ratios"].items()]
    if rrows:
        first = next(iter(data["ratios"].values()))
        h.print_table("Ratios (higher = on-change faster)", ["scenario", *first.keys()], rrows)
    verdict = {True: "met", False: "MISSED"}
    trows = [
        [t["target"], t["bound"], h.fmt(t["measured"]), verdict.get(t["met"], "—")]
        for t in data["targets"]
    ]
    h.print_table("Targets", ["target", "bound", "measured", "result"], trows)
    srows = [
        [
            t["where"],
            t["scenario"],
            str(t["n"]),
            h.fmt(t["p50_ms"]),
            "—" if t["p50_bound_ms"] is None else f"≤ {t['p50_bound_ms']:g}",
            h.fmt(t["p99_ms"]),
            "—" if t["p99_bound_ms"] is None else f"≤ {t['p99_bound_ms']:.3g}",
            verdict.get(t["met"], "—"),
        ]
        for t in data.get("scenario_targets", [])
    ]
    h.print_table(
        f"Control path per scenario (on-change; load {data['machine']['loadavg_at_start'][0]:.2f}"
        " at the start)",
        ["where", "scenario", "n", "p50 ms", "p50 target", "p99 ms", "p99 target", "result"],
        srows,
    )


if __name__ == "__main__":
    sys.exit(main())
