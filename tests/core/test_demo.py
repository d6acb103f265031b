"""The demo pilot: deterministic, starts neutral, flies the whole circuit, noise and spikes."""

from __future__ import annotations

import itertools

import pytest

from app.core.input import demo
from app.core.types import EV_ABS, EV_SYN, SYN_REPORT

RATE = 250
STEP_NS = 1_000_000_000 // RATE


def fly(seconds: float, seed: int = 0) -> dict[str, list]:
    """Drive the demo with a fake clock; returns per device id the (t_s, code, value) changes."""
    now = [0]
    sources = demo.demo_sources(seed=seed, rate_hz=RATE, clock=lambda: now[0])
    out: dict[str, list] = {s.device_id: [] for s in sources}
    for s in sources:
        s.next_due_ns()  # anchors the shared time base at 0
    for step in range(int(seconds * RATE) + 1):
        now[0] = step * STEP_NS
        for s in sources:
            for e in s.read(now[0]):
                out[s.device_id].append((e.t_kernel_ns / 1e9, e.type, e.code, e.value))
    out["_sources"] = sources
    return out


@pytest.fixture(scope="module")
def cycle():
    return fly(demo.CYCLE_S)


def _values(events, code, t0=0.0, t1=1e9):
    return [v for t, ty, c, v in events if ty == EV_ABS and c == code and t0 <= t < t1]


def _low(vals):  # 5th percentile: ignores the odd one-sample spike
    return sorted(vals)[len(vals) // 20]


def _high(vals):
    return sorted(vals)[-1 - len(vals) // 20]


def test_same_seed_same_flight_other_seed_other_noise():
    a, b, c = fly(3.0, seed=1), fly(3.0, seed=1), fly(3.0, seed=2)
    assert a["demo:stick"] == b["demo:stick"]
    assert a["demo:stick"] != c["demo:stick"]


def test_starts_at_rest_with_throttle_closed_long_enough_to_engage(cycle):
    stick, throttle = cycle["demo:stick"], cycle["demo:throttle"]
    assert _values(throttle, 6, 0, 4.5) == []  # never leaves 0 (its initial value)
    for code, rest in demo.STICK_REST.items():
        vals = _values(stick, code, 0, 4.5) or [rest]
        assert max(abs(v - rest) for v in vals) <= 8, code  # noise only, no spike
    assert _values(stick, 0, 0, 4.5), "noise should reach past the fuzz now and then"
    assert _values(cycle["demo:pedals"], 0, 0, 4.5) == []  # toe brakes rest on their stop


def test_flies_take_off_turns_both_ways_and_lands(cycle):
    stick, thr, ped = cycle["demo:stick"], cycle["demo:throttle"], cycle["demo:pedals"]
    assert _high(_values(thr, 6, 7, 13)) > 140  # take-off and climb
    assert _high(_values(stick, 1, 53.5, 58)) > 520  # a touch of back stick in the flare
    right_roll = _values(stick, 0, 22, 26)
    left_roll = _values(stick, 0, 34, 38)
    assert _low(right_roll) > 650 and _high(left_roll) < 420
    assert _low(_values(ped, 7, 22, 26)) > 600  # coordinated right rudder
    assert _high(_values(ped, 7, 34, 38)) < 420
    assert _values(thr, 6, 58.5, 61)[-1] == 0  # landed, throttle closed
    assert min(_values(ped, 0, 61, 63)) > 350  # toe brakes on roll-out


def test_spikes_are_single_sample_excursions(cycle):
    sources = cycle["_sources"]
    assert sum(s.spikes for s in sources) >= 3
    stick = [(t, v) for t, ty, c, v in cycle["demo:stick"] if ty == EV_ABS and c == 0]
    jumps = [
        i
        for i in range(1, len(stick) - 1)
        if abs(stick[i][1] - stick[i - 1][1]) > 200 and abs(stick[i + 1][1] - stick[i - 1][1]) < 30
    ]
    assert jumps, "expected a spike on ABS_X that returns on the next report"
    for i in jumps:
        assert stick[i + 1][0] - stick[i][0] == pytest.approx(1 / RATE, abs=1e-6)


def test_one_syn_report_per_report_and_never_an_empty_one(cycle):
    for device_id in ("demo:stick", "demo:throttle", "demo:pedals"):
        events = cycle[device_id]
        prev_syn = True
        for _t, ty, code, _v in events:
            if ty == EV_SYN:
                assert code == SYN_REPORT and not prev_syn
                prev_syn = True
            else:
                prev_syn = False
        assert events[-1][1] == EV_SYN
    times = sorted({t for t, ty, *_ in cycle["demo:stick"] if ty == EV_SYN})
    assert min(b - a for a, b in itertools.pairwise(times)) == pytest.approx(0.004)


def test_timed_source_follows_the_clock_and_skips_after_a_stall():
    now = [0]
    stick = demo.demo_sources(rate_hz=RATE, clock=lambda: now[0])[0]
    assert stick.fileno() is None
    assert stick.next_due_ns() == 0
    stick.read(0)
    assert stick.next_due_ns() == STEP_NS
    now[0] = 10_000_000_000  # the loop was stalled for 10 s
    events = stick.read(now[0])
    syns = [e for e in events if e.type == EV_SYN]
    assert len(syns) <= demo.MAX_CATCH_UP_NS // STEP_NS + 1  # no 10 s burst
    assert all(e.t_read_ns == now[0] for e in events)
    assert stick.next_due_ns() > now[0]


def test_script_is_continuous():
    step = 0.001
    prev = demo.script_pose(0.0)
    for i in range(1, int(demo.CYCLE_S / step) + 5):
        pose = demo.script_pose(i * step)
        for f in demo.Pose.__slots__:
            assert abs(getattr(pose, f) - getattr(prev, f)) < 0.01, (i * step, f)
        prev = pose


def test_kernel_defuzz_holds_small_moves():
    assert demo.defuzz(101, 100, 3) == 100
    assert demo.defuzz(104, 100, 3) == 102
    assert demo.defuzz(200, 100, 3) == 200
    assert demo.defuzz(101, 100, 0) == 101
