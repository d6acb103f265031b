"""The latency benchmark's checkpoint trace (`latency.py --trace`, issue 23): the stage split of
a step is computed from the probes as stated, and the script runs and writes its JSON. No
speed assertions: the figures belong in docs/benchmarks.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from benchmarks import latency as latency_bench

REPO = Path(__file__).resolve().parent.parent


def test_trace_breakdown_splits_a_step_into_its_stages():
    table = np.arange(1024, dtype=np.int64) * 2  # raw r -> y = 2r
    writes = np.asarray([[1_000, 700, 1, 4]], dtype=np.int64)  # one step to raw 700
    probes = SimpleNamespace(
        polls=[(900, 1_100, 1), (2_500, 9_000, 0)],  # (wait start, return, ready)
        batches=[(1_150, 1_200)],  # (enter, t_read_ns)
        decides=[(1_300, 1_800, 1_200)],
        submits=[(1_400, 1_700, 1_200)],
        sends=[(1_450, 1_650, False, 1_200), (5_000, 5_100, True, 1_200)],  # + a keepalive
        writes=[(1_500, 1_600, 7), (5_020, 5_080, 8)],
        gc=[(1_520, 1_530, 0)],
    )
    datagrams = np.asarray(
        [[900, 0, 0, 1_024, 0, 0], [1_550, 0, 0, 1_400, 0, 0], [5_090, 0, 0, 1_400, 0, 0]],
        dtype=np.int64,
    )
    parts = latency_bench.trace_breakdown(writes, datagrams, table, probes)
    got = {name: parts[name] for name, _ in latency_bench.TRACE_STAGES}
    assert got == {
        "wake": [100],
        "read": [100],
        "pipeline": [100],
        "safety": [100],
        "schedule": [50],
        "encode": [50],
        "sendto": [100],
        "deliver": [-50],  # the vehicle's recvfrom returned before our sendto did
        "total": [550],
        "after_send": [900],
    }
    stages = ("wake", "read", "pipeline", "safety", "schedule", "encode", "sendto", "deliver")
    assert sum(got[s][0] for s in stages) == got["total"][0]
    assert parts["gc"] == [1] and parts["other_write"] == [0]


def test_trace_quick_writes_both_scenarios(tmp_path):
    out = tmp_path / "trace.json"
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "latency.py"),
            "--trace",
            "--quick",
            "--json",
            str(out),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = json.loads(out.read_text())
    assert data["benchmark"] == "latency-trace" and data["quick"] is True
    assert set(data["trace"]) == {"headless", "window alive"}
    for where, summary in data["trace"].items():
        assert 0 < summary["steps_traced"] <= summary["steps_written"], where
        stages = summary["stages"]
        assert set(stages) == {name for name, _ in latency_bench.TRACE_STAGES}
        assert all(s["n"] == summary["steps_traced"] for s in stages.values()), where
        assert stages["total"]["p50_us"] > 0 and stages["sendto"]["p50_us"] > 0
    assert "Checkpoints of an isolated step, window alive" in proc.stdout
