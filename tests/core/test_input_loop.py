"""The select loop over real pipe fds: batching, SYN_DROPPED, loss/replug, stale, hotplug,
shutdown, and a recording replayed through loop + pipeline."""

from __future__ import annotations

import errno
import os
import threading
import time
from pathlib import Path

import pytest
from evdev_fakes import fake_pedals, fake_stick

from app.core.input import demo, evemu
from app.core.input.evdev_source import EvdevSource
from app.core.input.loop import HeadlessInputThread, InputLoop, RescanHotplug
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_DROPPED, SYN_REPORT

FIXTURES = Path(__file__).parents[1] / "fixtures"


class Recorder:
    def __init__(self):
        self.batches = []
        self.events = []

    def on_batch(self, batch):
        self.batches.append(batch)

    def on_event(self, ev):
        self.events.append(ev)

    def kinds(self):
        return [(e.kind, e.device_id) for e in self.events]


def make_loop(rec=None, **kw):
    rec = rec or Recorder()
    return InputLoop(rec.on_batch, rec.on_event, **kw), rec


def spin(loop, until, timeout_s=2.0):
    deadline = time.monotonic() + timeout_s
    while not until() and time.monotonic() < deadline:
        loop.run_once(0.05)
    return until()


def test_batches_per_syn_report_across_several_sources():
    loop, rec = make_loop()
    stick_dev, pedal_dev = fake_stick(), fake_pedals()
    stick, pedals = EvdevSource(stick_dev), EvdevSource(pedal_dev)
    loop.add_source(stick)
    loop.add_source(pedals)
    assert [k for k, _ in rec.kinds()] == ["added", "added"]
    stick_dev.send(
        (EV_ABS, 0, 600),
        (EV_ABS, 1, 400),
        (EV_SYN, SYN_REPORT, 0),
        (EV_KEY, 0x120, 1),
        (EV_SYN, SYN_REPORT, 0),
        (EV_ABS, 0, 610),
    )
    pedal_dev.send((EV_ABS, 2, 700), (EV_SYN, SYN_REPORT, 0))
    t0 = time.monotonic_ns()
    assert spin(loop, lambda: len(rec.batches) >= 3)
    by_dev = {}
    for b in rec.batches:
        by_dev.setdefault(b.device_id, []).append([(e.code, e.value) for e in b.events])
        assert b.t_read_ns >= t0 and b.resync is None
    assert by_dev[stick.device_id] == [[(0, 600), (1, 400)], [(0x120, 1)]]
    assert by_dev[pedals.device_id] == [[(2, 700)]]
    stick_dev.send((EV_SYN, SYN_REPORT, 0))  # completes the batch left open above
    assert spin(loop, lambda: len(rec.batches) == 4)
    assert [(e.code, e.value) for e in rec.batches[-1].events] == [(0, 610)]
    loop.close()
    assert stick_dev.closed and pedal_dev.closed


def test_syn_dropped_discards_up_to_next_report_then_resyncs_from_device():
    loop, rec = make_loop()
    dev = fake_stick()
    loop.add_source(EvdevSource(dev))
    dev.set_value(0, 333)
    dev.active = {0x121}
    dev.send(
        (EV_ABS, 0, 100),
        (EV_SYN, SYN_DROPPED, 0),
        (EV_ABS, 0, 200),
        (EV_SYN, SYN_REPORT, 0),
        (EV_ABS, 1, 900),
        (EV_SYN, SYN_REPORT, 0),
    )
    assert spin(loop, lambda: len(rec.batches) >= 2)
    resync, after = rec.batches
    assert resync.events == [] and resync.resync[0] == 333 and resync.resync[1] == 512
    assert resync.resync_keys[0x121] == 1 and resync.resync_keys[0x120] == 0
    assert [(e.code, e.value) for e in after.events] == [(1, 900)]
    assert all(e.value not in (100, 200) for b in rec.batches for e in b.events)
    loop.close()


def test_lost_device_is_reported_others_keep_running_and_replug_reattaches():
    loop, rec = make_loop()
    gone, alive = fake_pedals(), fake_stick()
    gone_src, alive_src = EvdevSource(gone), EvdevSource(alive)
    loop.add_source(gone_src)
    loop.add_source(alive_src)
    gone.fail_with = OSError(errno.ENODEV, "No such device")
    gone.send((EV_ABS, 0, 1), (EV_SYN, SYN_REPORT, 0))  # makes its fd readable
    alive.send((EV_ABS, 0, 700), (EV_SYN, SYN_REPORT, 0))
    assert spin(loop, lambda: any(e.kind == "lost" for e in rec.events) and rec.batches)
    lost = next(e for e in rec.events if e.kind == "lost")
    assert lost.device_id == gone_src.device_id and "errno 19" in lost.reason
    assert loop.device_ids() == [alive_src.device_id]
    assert gone.closed
    alive.send((EV_ABS, 0, 710), (EV_SYN, SYN_REPORT, 0))
    assert spin(loop, lambda: len(rec.batches) == 2)
    # Same pedals plugged in again (new node, same vendor:product and phys): same device_id.
    replug = EvdevSource(fake_pedals(path="/dev/input/event42"))
    assert replug.device_id == gone_src.device_id  # ids are stable already...
    replug.device_id = "something-else"  # ...but the loop matches on the replug key
    loop.add_source(replug)
    assert rec.events[-1].kind == "reattached"
    assert rec.events[-1].device_id == gone_src.device_id == replug.device_id
    loop.close()


def test_source_and_callback_exceptions_do_not_kill_the_loop(caplog):
    def bad_batch(batch):
        raise RuntimeError("pipeline bug")

    rec = Recorder()
    loop = InputLoop(bad_batch, rec.on_event)
    broken, ok = fake_stick(), fake_pedals()
    broken.fail_with = RuntimeError("driver bug")
    loop.add_source(EvdevSource(broken))
    loop.add_source(EvdevSource(ok))
    broken.send((EV_SYN, SYN_REPORT, 0))
    ok.send((EV_ABS, 2, 5), (EV_SYN, SYN_REPORT, 0))
    assert spin(loop, lambda: loop.batches >= 1 and any(e.kind == "lost" for e in rec.events))
    assert loop.errors >= 2
    assert "pipeline bug" in caplog.text or "on_batch failed" in caplog.text
    assert "driver bug" in next(e.reason for e in rec.events if e.kind == "lost")
    loop.close()


class Stream:
    """A live evemu stream (`evemu:-`): the recorder writes into a pipe, the app reads it. The
    header is the Extreme 3D Pro fixture's; `report()` writes one report stamped `t_s`."""

    def __init__(self):
        text = (FIXTURES / "logitech-extreme-3d-pro.evemu").read_text()
        header = "".join(line for line in text.splitlines(keepends=True) if line[:2] != "E:")
        self.read_fd, self.write_fd = os.pipe()
        os.write(self.write_fd, header.encode())
        self.source = evemu.EvemuSource(self.read_fd, name="-")
        self.t_s = 0.0

    def report(self, x: int, dt_s: float = 0.01) -> None:
        self.t_s += dt_s
        stamp = f"{self.t_s:.6f}"
        lines = [
            f"E: {stamp} 0003 {code:04x} {value:04d}\n"
            for code, value in ((0, x), (1, 512), (5, 128))
        ]  # X as given, Y and twist centred
        os.write(self.write_fd, "".join([*lines, f"E: {stamp} 0000 0000 0000\n"]).encode())

    def close(self) -> None:
        os.close(self.write_fd)


def test_an_evdev_device_held_off_centre_is_never_stale():
    """Issue 24: evdev reports only changes; a stick held hard over sends nothing, and the
    kernel says when the device is gone. Silence is a steady hand, not a stale device."""
    loop, rec = make_loop(stale_after_s=0.05)
    dev = fake_stick()
    src = EvdevSource(dev)
    loop.add_source(src)
    dev.send((EV_ABS, 0, 1000), (EV_SYN, SYN_REPORT, 0))  # held hard right, then nothing
    loop.set_centred_axes(src.device_id, {0, 1})  # even where a profile names centred roles
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        loop.run_once(0.05)
    assert loop.batches == 1
    assert "stale" not in [k for k, _ in rec.kinds()]
    assert not loop.is_stale(src.device_id)
    loop.close()


def test_a_stream_silent_off_centre_goes_stale_and_fresh_when_reporting_again():
    loop, rec = make_loop(stale_after_s=0.1)
    stream = Stream()
    loop.add_source(stream.source)
    stream.report(512)
    t_end = time.monotonic() + 0.3
    while time.monotonic() < t_end:
        loop.run_once(0.05)
    assert "stale" not in [k for k, _ in rec.kinds()]  # centred and silent is fine
    stream.report(900)  # held hard right, and the stream stalls
    t_sent = time.monotonic()
    assert spin(loop, lambda: any(e.kind == "stale" for e in rec.events), timeout_s=2.0)
    assert time.monotonic() - t_sent >= 0.09
    assert loop.is_stale(stream.source.device_id)
    assert "off-centre" in next(e.reason for e in rec.events if e.kind == "stale")
    stream.report(905)
    assert spin(loop, lambda: rec.events[-1].kind == "fresh")
    kinds = [k for k, _ in rec.kinds()]
    assert kinds.index("fresh") > kinds.index("stale")
    stream.close()
    loop.close()


def test_stale_after_zero_switches_the_check_off():
    loop, rec = make_loop(stale_after_s=0.0)
    stream = Stream()
    loop.add_source(stream.source)
    stream.report(1000)
    t_end = time.monotonic() + 0.3
    while time.monotonic() < t_end:
        loop.run_once(0.05)
    assert loop.batches >= 1
    assert "stale" not in [k for k, _ in rec.kinds()]
    stream.close()
    loop.close()


@pytest.mark.parametrize("position", [512, 1000])
def test_a_silent_stream_past_its_stale_deadline_sleeps_instead_of_spinning(position):
    """Issue 24: a deadline in the past is handled once. Before the fix a centred stream silent
    past `stale_after` made every round poll with a zero timeout: 100 % of a core."""
    loop, rec = make_loop(stale_after_s=0.05)
    stream = Stream()
    loop.add_source(stream.source)
    stream.report(position)
    assert spin(loop, lambda: loop.batches >= 1)
    t_end = time.monotonic() + 0.15  # past the deadline: the one check happens here
    while time.monotonic() < t_end:
        loop.run_once(0.05)
    rounds, cpu0, wall0 = 0, time.process_time(), time.monotonic()
    while time.monotonic() - wall0 < 0.6:
        loop.run_once(0.2)
        rounds += 1
    cpu = time.process_time() - cpu0
    assert rounds <= 6, f"{rounds} rounds in 0.6 s: the loop is not waiting"
    assert cpu < 0.3, f"{cpu:.2f} s of CPU in 0.6 s"
    assert [k for k, _ in rec.kinds()].count("stale") == (1 if position == 1000 else 0)
    stream.close()
    loop.close()


def test_hotplug_rescan_adds_new_nodes_and_reopens_a_recreated_one(tmp_path):
    input_dir = tmp_path / "input"
    input_dir.mkdir()
    opened = []

    def opener(path):
        if path.endswith("event7"):
            return None  # a keyboard: discovery does not accept it
        src = EvdevSource(fake_stick(path=path, phys=path))
        opened.append(path)
        return src

    hotplug = RescanHotplug(input_dir, opener, interval_s=0.05)
    loop, rec = make_loop(hotplug=hotplug)
    (input_dir / "event3").touch()
    (input_dir / "event7").touch()
    assert spin(loop, lambda: opened == [str(input_dir / "event3")])
    assert rec.kinds()[0][0] == "added"
    (input_dir / "event3").unlink()
    loop.run_once(0.1)
    loop.run_once(0.1)
    (input_dir / "event3").touch()
    assert spin(loop, lambda: len(opened) == 2)
    loop.close()


def test_run_returns_promptly_when_stopped_and_woken():
    loop, _rec = make_loop()
    loop.add_source(EvdevSource(fake_stick()))
    stop = threading.Event()
    runner = threading.Thread(target=loop.run, args=(stop,))
    runner.start()
    time.sleep(0.1)
    t0 = time.monotonic()
    stop.set()
    loop.wake()
    runner.join(2.0)
    assert not runner.is_alive()
    assert time.monotonic() - t0 < 0.5
    loop.close()


def test_add_source_from_another_thread_while_running():
    loop, rec = make_loop()
    thread = HeadlessInputThread(loop.run, wake=loop.wake)
    thread.start()
    dev = fake_stick()
    loop.add_source(EvdevSource(dev))
    dev.send((EV_ABS, 0, 800), (EV_SYN, SYN_REPORT, 0))
    deadline = time.monotonic() + 2
    while not rec.batches and time.monotonic() < deadline:
        time.sleep(0.01)
    assert thread.stop(2.0)
    assert rec.batches and rec.batches[0].events[0].value == 800
    assert thread.error is None
    loop.close()


def test_demo_sources_through_the_loop_give_batches_for_all_three():
    loop, rec = make_loop()
    for src in demo.demo_sources():
        loop.add_source(src)
    t_end = time.monotonic() + 0.4
    while time.monotonic() < t_end:
        loop.run_once(0.05)
    ids = {b.device_id for b in rec.batches}
    assert {"demo:stick"} <= ids  # the stick's noise passes the fuzz within 0.4 s
    stick_batches = [b for b in rec.batches if b.device_id == "demo:stick"]
    assert 5 <= len(stick_batches) <= 0.4 * 250 + 10
    loop.close()


def test_recording_ends_as_lost():
    loop, rec = make_loop()
    src = evemu.open_evemu_source(str(FIXTURES / "tfrp-t-rudder.evemu"), speed=None)
    loop.add_source(src)
    assert spin(loop, lambda: any(e.kind == "lost" for e in rec.events))
    n_reports = sum(
        1
        for line in (FIXTURES / "tfrp-t-rudder.evemu").read_text().splitlines()
        if line.startswith("E:") and " 0000 0000 0000" in line
    )
    assert len(rec.batches) == n_reports
    assert "recording ended" in rec.events[-1].reason
    loop.close()


def test_replay_a_recording_through_loop_and_pipeline():
    from app.core import xdg
    from app.core.processing.pipeline import Pipeline
    from app.core.processing.profiles import ProfileStore

    store = ProfileStore(xdg.shipped_profiles_dir(), xdg.user_profiles_dir())
    pipeline = Pipeline()
    frames = []

    def on_batch(batch):
        frame = pipeline.process(batch)
        if frame is not None:
            frames.append(frame)

    rec = Recorder()
    loop = InputLoop(on_batch, rec.on_event)
    # Real time (0.3 s): the filters are time-aware, so they need the recording's real gaps.
    src = evemu.open_evemu_source(str(FIXTURES / "logitech-extreme-3d-pro.evemu"), speed=1.0)
    pipeline.attach(src.device_id, src.info, store.match(src.info))
    loop.add_source(src)
    assert spin(loop, lambda: any(e.kind == "lost" for e in rec.events))
    assert len(frames) >= 20
    # The recording pushes the stick right (ABS_X 512 -> 962): roll ends clearly positive.
    assert frames[-1].roll > 0.5
    assert all(-1.0 <= f.roll <= 1.0 and 0.0 <= f.throttle <= 1.0 for f in frames)
    assert [f.seq for f in frames] == sorted(f.seq for f in frames)
    loop.close()


@pytest.mark.parametrize("centred", [True, False])
def test_centred_axes_can_be_set_from_roles(centred):
    loop, rec = make_loop(stale_after_s=0.05)
    stream = Stream()
    loop.add_source(stream.source)
    # e.g. the profile says ABS_X is a throttle (rests at one end): no longer a centred axis
    loop.set_centred_axes(stream.source.device_id, {0} if centred else {1})
    stream.report(1000)
    found = spin(loop, lambda: any(e.kind == "stale" for e in rec.events), timeout_s=0.5)
    assert found is centred
    stream.close()
    loop.close()
