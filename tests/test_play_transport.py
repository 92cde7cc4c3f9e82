"""The transport (audio out and its clock) and the clocks themselves."""

from __future__ import annotations

import time

import numpy as np
import pytest

from animatronic.playback.audio import Transport, load_audio
from animatronic.playback.clock import AudioClock, FakeTimer, WallClock
from animatronic.playback.player import Player


def test_audio_clock_takes_the_least_delayed_callback():
    c = AudioClock(1000, latency=0.02)
    c.start(5.0)
    c.callback(0, now=100.000)       # on time: sample 0 heard at 100.02
    c.callback(10, now=100.013)      # 3 ms late: must not move the clock back
    assert c.when(5.0) == pytest.approx(100.02)
    assert c.position(100.02) == pytest.approx(5.0)
    c.callback(20, now=100.019)      # 1 ms early compared with the first: the clock follows
    assert c.when(5.0) == pytest.approx(100.019)


def test_audio_clock_follows_a_slow_device_at_the_decay_rate():
    c = AudioClock(1000, latency=0.0, decay_ppm=200)
    c.start(0.0)
    # A device 100 ppm slow: each 10-ms period takes 10.001 ms.
    for i in range(10_001):
        c.callback(10 * i, now=i * 0.010001)
    assert c.position(100.01) == pytest.approx(100.0, abs=0.0005)


def test_wall_clock():
    w = WallClock()
    assert w.position() is None and w.when(1.0) is None
    w.start(2.0, now=50.0)
    assert w.position(51.5) == 3.5 and w.when(3.5) == 51.5


def until(cond, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


@pytest.mark.realtime
def test_null_device_keeps_real_time_and_can_restart_anywhere():
    sr = 8000
    tr = Transport(np.zeros((sr * 2, 1), np.float32), sr, device="null", record=True)
    try:
        t0 = time.monotonic()
        tr.start(at=1.0)
        assert tr.backend == "Null"
        # Wait for the work (the device pulling samples), not for a time: a loaded machine
        # runs the device's thread late. The clock moves on and never runs ahead of the wall
        # (its rate against the wall: bench/playback.py's drift).
        until(lambda: len(tr.callback_log) > 10)
        p = tr.position()
        elapsed = time.monotonic() - t0
        assert 1.0 < p < 1.0 + elapsed + 0.05
        tr.stop()
        held = tr.position()
        time.sleep(0.05)
        assert tr.position() == held  # stopped: the playhead stays
        assert tr.when(2.0) is None
        t0 = time.monotonic()
        tr.start(at=0.25)
        until(lambda: tr.position() > 0.25)
        assert 0.25 < tr.position() < 0.25 + (time.monotonic() - t0) + 0.05
    finally:
        tr.close()


def test_default_device_falls_back_to_null_with_a_warning():
    tr = Transport(np.zeros((800, 1), np.float32), 8000, device="default")
    try:
        tr.open()
        if tr.backend.lower() == "null":
            assert tr.warnings == ["no sound device found; playing on the null audio device (silent, real time)"]
        else:  # a machine with a sound card
            assert tr.warnings == []
    finally:
        tr.close()


@pytest.mark.realtime
def test_player_without_a_bus_plays_the_audio_to_its_end():
    sr = 8000
    tr = Transport(np.zeros((int(sr * 0.3), 1), np.float32), sr, device="null")
    player = Player(tr)
    player.start(at=0.1)
    assert player.running
    assert player.wait(5)
    assert player.result.fault is None and not player.result.stopped
    assert player.position() >= 0.3
    tr.close()


def test_player_stop_ends_the_play_where_it_is():
    timer = FakeTimer()
    tr = Transport(None, device=None, timer=timer)
    player = Player(tr, timer=timer, realtime=False)
    timer.after(0.25, player.stop)  # stop() only asks: the sending thread ends on its next turn
    res = player.run(at=2.0)
    assert res.stopped and player.done.is_set() and res.fault is None
    # Polled every 10 ms: it ended on the first turn after the stop, playhead held there.
    assert timer.now() == pytest.approx(1000.25, abs=0.0101)
    assert player.position() == pytest.approx(2.25, abs=0.0101)


def test_wall_clock_transport_on_a_fake_timer_runs_at_its_rate():
    timer = FakeTimer(50.0)
    tr = Transport(None, device=None, timer=timer)
    tr.start(at=3.0, preroll=0.5)
    assert tr.when(3.0) == pytest.approx(50.5)
    timer.advance(2.0)
    assert tr.position() == pytest.approx(4.5)
    tr.stop()
    timer.advance(1.0)
    assert tr.position() == pytest.approx(4.5) and tr.when(5.0) is None


def test_load_audio_errors_name_the_file(tmp_path):
    from animatronic.errors import UserError

    with pytest.raises(UserError, match="not found"):
        load_audio(tmp_path / "none.wav")
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"not audio at all")
    with pytest.raises(UserError, match="cannot read audio"):
        load_audio(bad)


def test_audio_clock_waits_for_the_start_up_burst():
    # A device with a 3-period buffer asks for all three at once when it starts; only
    # the third request has the steady-state latency of 2 periods.
    c = AudioClock(1000, latency=0.020, warmup=3)
    c.start(0.0)
    c.callback(0, now=10.0000)
    c.callback(10, now=10.0001)
    assert c.when(0.0) is None
    c.callback(20, now=10.0002)
    assert c.when(0.0) == pytest.approx(10.0002)  # sample 0 plays once the burst is queued
    c.callback(30, now=10.0102)  # steady state: one period later, same answer
    assert c.when(0.0) == pytest.approx(10.0002)
