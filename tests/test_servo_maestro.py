"""Pololu Maestro bytes, read back from the other end of a pseudo-terminal."""

from __future__ import annotations

import fcntl
import os
import select
import struct
import termios
import threading
import time
import tty

import numpy as np
import pytest

from animatronic.servo.maestro import MaestroBus, set_multiple_targets, set_target
from animatronic.servo.bus import ServoChannel


class FakeMaestro:
    """The controller's side of the wire: records every byte, answers Get Position."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self.data = bytearray()
        self.positions: dict[int, int] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            self.data += chunk
            # Answer every Get Position (0x90 ch) with the 2-byte position.
            for i in range(len(chunk) - 1):
                if chunk[i] == 0x90 and chunk[i + 1] in self.positions:
                    q = self.positions[chunk[i + 1]]
                    os.write(self.master, bytes([q & 0xFF, q >> 8]))

    def wait_for(self, n: int, timeout: float = 2.0) -> bytes:
        deadline = time.monotonic() + timeout
        while len(self.data) < n and time.monotonic() < deadline:
            time.sleep(0.005)
        return bytes(self.data)

    def drain(self, timeout: float = 10.0) -> bytes:
        """Everything written so far (the writer is done): wait until nothing is left unread
        on the pseudo-terminal, then stop the reader, so its last chunk is in too."""
        deadline = time.monotonic() + timeout
        while struct.unpack("i", fcntl.ioctl(self.master, termios.FIONREAD, b"\0" * 4))[0] and time.monotonic() < deadline:
            time.sleep(0.005)
        self._stop = True
        self._thread.join()
        return bytes(self.data)

    def close(self) -> None:
        self._stop = True
        self._thread.join()
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def maestro():
    m = FakeMaestro()
    yield m
    m.close()


def test_compact_protocol_vectors():
    assert set_target(2, 1500) == bytes.fromhex("84 02 70 2E")
    assert set_multiple_targets(0, [1500, 1000, 2000]) == bytes.fromhex("9F 03 00 70 2E 20 1F 40 3E")


def test_frames_are_set_multiple_targets_per_run_of_channels(maestro):
    bus = MaestroBus(maestro.port)
    bus.open()
    chans = [ServoChannel(name="a", id=0), ServoChannel(name="b", id=1), ServoChannel(name="e", id=5)]
    bus.configure(chans, speeds=np.array([1000.0, np.inf, 250.0]))
    setup = maestro.wait_for(24)
    # Set Speed (quarter-µs per 10 ms) and Set Acceleration 0 for each channel.
    assert setup == bytes.fromhex("87 00 28 00 89 00 00 00  87 01 00 00 89 01 00 00  87 05 0A 00 89 05 00 00")
    bus.send(np.array([1500.0, 1000.25, 2000.0]))
    got = maestro.wait_for(24 + 12)[24:]
    assert got == bytes.fromhex("9F 02 00 70 2E 21 1F") + bytes.fromhex("9F 01 05 40 3E")
    bus.close(torque_off=True)
    off = maestro.wait_for(24 + 12 + 12)[36:]
    assert off == bytes.fromhex("84 00 00 00 84 01 00 00 84 05 00 00")


def test_present_reads_get_position(maestro):
    maestro.positions = {3: 6000, 4: 0}
    bus = MaestroBus(maestro.port)
    bus.open()
    try:
        bus.configure([ServoChannel(name="a", id=3), ServoChannel(name="b", id=4), ServoChannel(name="c", id=6)])
        p = bus.present()
    finally:
        bus.close()
    assert p[0] == 1500.0
    assert np.isnan(p[1]) and np.isnan(p[2])  # 0 = no pulses; no answer = unknown


def test_channel_out_of_range_is_a_bus_error(maestro):
    from animatronic.servo.bus import BusError

    bus = MaestroBus(maestro.port)
    bus.open()
    try:
        with pytest.raises(BusError, match="channel 30"):
            bus.configure([ServoChannel(name="a", id=30)])
    finally:
        bus.close()


def _frames_from_wire(data: bytes) -> list[dict[int, float]]:
    """Decode the compact-protocol byte stream into one {channel: µs} per 9F command."""
    out, i = [], 0
    while i < len(data):
        op = data[i]
        if op in (0x84, 0x87, 0x89):
            i += 4
        elif op == 0x90:
            i += 2
        elif op == 0x9F:
            n, first = data[i + 1], data[i + 2]
            vals = data[i + 3 : i + 3 + 2 * n]
            out.append({first + j: (vals[2 * j] | vals[2 * j + 1] << 7) / 4.0 for j in range(n)})
            i += 3 + 2 * n
        else:
            raise AssertionError(f"unexpected byte {op:#x} at {i}")
    return out


def test_a_show_played_on_a_maestro_sends_every_frame_in_quarter_microseconds(maestro, tmp_path):
    from test_play import write_show

    from animatronic.pipeline import render_show
    from animatronic.playback.audio import Transport
    from animatronic.playback.clock import FakeTimer
    from animatronic.playback.player import Player, bus_frames
    from animatronic.render import channels_for
    from animatronic.show import load_show

    show, rig = load_show(write_show(tmp_path, 0.6, audio=False))
    channels = channels_for(show, rig)
    maestro.positions = {ch.id: int(ch.zero_us * 4) for ch in channels}
    bus = MaestroBus(maestro.port)
    bus.open()
    fr = bus_frames(show, rig, render_show(show, rig).frames, bus.units)
    bus.configure(channels, speeds=fr.speeds)
    # The frames on an injected clock (the player's timing is test_player_core.py's): on the
    # real one a loaded machine skips late frames by design.
    timer = FakeTimer()
    res = Player(Transport(None, device=None, timer=timer), bus, fr, timer=timer, realtime=False).run()
    bus.close()
    sent = _frames_from_wire(maestro.drain())
    ids = [ch.id for ch in channels]
    wire = np.array([[f[i] for i in ids] for f in sent])
    expect = np.round(fr.values * 4) / 4
    i0 = res.sends_before_show
    assert res.fault is None and (res.frames_sent, res.skipped) == (len(expect), 0)
    assert np.array_equal(wire[i0 : i0 + len(expect)], expect)
    assert np.array_equal(wire[-1], np.round(fr.rest * 4) / 4)  # ends at rest
