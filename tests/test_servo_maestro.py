"""Pololu Maestro bytes, read back from the other end of a pseudo-terminal."""

from __future__ import annotations

import os
import select
import threading
import time
import tty

import numpy as np
import pytest

from animatronic.servo.maestro import MaestroBus, set_multiple_targets, set_target
from animatronic.show.model import Channel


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
    chans = [Channel(string="a", id=0), Channel(string="b", id=1), Channel(string="e", id=5)]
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
        bus.configure([Channel(string="a", id=3), Channel(string="b", id=4), Channel(string="c", id=6)])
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
            bus.configure([Channel(string="a", id=30)])
    finally:
        bus.close()
