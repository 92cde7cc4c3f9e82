"""The virtual Dynamixel bus on its pseudo-terminal, driven by the real dynamixel-sdk: the
transport end to end (bytes on a real tty, the server in its own process, a port that
vanishes). The protocol and the servo model are tested without it (test_servo_model.py,
test_servo_client.py)."""

from __future__ import annotations

import os
import socket
import threading
import time

import numpy as np
import pytest
from dynamixel_sdk import COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncWrite

from animatronic.servo import controltable as ct
from animatronic.servo.bus import ServoChannel
from animatronic.servo.dynamixel import DynamixelBus
from animatronic.servo.protocol import crc16, make_packet
from animatronic.servo.sim import VirtualBus
from ptyhelp import sdk_port

pytestmark = pytest.mark.realtime


@pytest.fixture
def vb():
    with VirtualBus({1: 1200, 2: 1020, 3: 1060}, positions={1: 2048, 2: 1000, 3: 3000}) as bus:
        yield bus


@pytest.fixture
def sdk(vb):
    port, ph = sdk_port(vb.port)
    yield port, ph
    port.closePort()


# -- instructions through the real SDK ---------------------------------------------------------


def test_sync_write_bytes_equal_the_emanual_example(vb, sdk):
    port, ph = sdk
    gw = GroupSyncWrite(port, ph, 116, 4)
    gw.addParam(1, (150).to_bytes(4, "little"))
    gw.addParam(2, (170).to_bytes(4, "little"))
    assert gw.txPacket() == COMM_SUCCESS
    time.sleep(0.05)
    rec = vb.records()[-1]
    assert rec.raw == bytes.fromhex("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
    # The sim applied it (servo 3 was not in the packet).
    assert vb.get(1, "goal_position") == 150
    assert vb.get(2, "goal_position") == 170
    assert vb.get(3, "goal_position") == 3000


def test_ping_and_broadcast_ping(vb, sdk):
    port, ph = sdk
    assert ph.ping(port, 2)[:2] == (1020, COMM_SUCCESS)
    assert ph.ping(port, 9)[1] == COMM_RX_TIMEOUT
    found, result = ph.broadcastPing(port)
    assert result == COMM_SUCCESS
    assert found == {1: [1200, 46], 2: [1020, 45], 3: [1060, 45]}


def test_stuffed_values_survive_both_directions(vb, sdk):
    port, ph = sdk
    addr = ct.item("goal_velocity").address
    value = 0x00FDFFFF  # little-endian bytes FF FF FD 00: the pattern stuffing protects
    assert ph.write4ByteTxRx(port, 2, addr, value) == (COMM_SUCCESS, 0)
    # dynamixel-sdk 4.1 loses its own stuffing on the way out (addStuffing rebinds a
    # local list); the virtual bus takes the packet by its length all the same.
    raw = [r.raw for r in vb.records() if r.inst == 0x03][-1]
    assert raw[10:14] == b"\xff\xff\xfd\x00"
    # The status packet coming back is stuffed, and the SDK unstuffs it.
    assert ph.read4ByteTxRx(port, 2, addr) == (value, COMM_SUCCESS, 0)
    port.ser.write(make_packet(2, 0x02, bytes([addr, 0, 4, 0])))
    got, deadline = b"", time.monotonic() + 1.0
    while len(got) < 16 and time.monotonic() < deadline:
        got += port.ser.read(64)
    assert got == bytes.fromhex("FF FF FD 00 02 09 00 55 00 FF FF FD FD 00") + got[-2:]
    assert crc16(got[:-2]) == got[-2] | got[-1] << 8


def test_corrupt_status_packets_are_reported_by_the_sdk(vb, sdk):
    port, ph = sdk
    vb.corrupt(2)
    results = [ph.ping(port, 1)[1] for _ in range(4)]
    assert results == [COMM_SUCCESS, COMM_RX_CORRUPT, COMM_SUCCESS, COMM_RX_CORRUPT]


def test_port_vanishing_raises_port_gone(vb):
    from animatronic.servo.bus import PortGone

    bus = DynamixelBus(vb.port)
    bus.open()
    bus.configure([ServoChannel(name="a", id=1)])
    vb.close()
    with pytest.raises(PortGone, match="went away"):
        for _ in range(50):
            bus.send(np.array([2000]))
            bus.poll(time.monotonic())
            time.sleep(0.01)
    bus.close()


def test_missing_serial_port_is_a_clear_user_error(tmp_path):
    from animatronic.errors import UserError

    bus = DynamixelBus(str(tmp_path / "ttyUSB9"))
    with pytest.raises(UserError, match="not found") as info:
        bus.open()
    assert info.value.where == "--port"


def test_virtual_bus_in_a_thread_speaks_the_same(tmp_path):
    with VirtualBus([5], process=False) as vb:
        port, ph = sdk_port(vb.port)
        try:
            assert ph.ping(port, 5)[:2] == (1200, COMM_SUCCESS)
        finally:
            port.closePort()
        assert os.path.exists(vb.port)




def _serve_in_thread(parent_gone_at: str) -> tuple[threading.Thread, list[BaseException]]:
    """The virtual bus's serving loop, with a parent that goes away (``"ready"``: before the
    bus reports its port; ``"reply"``: after sending a call, before reading its answer)."""
    from multiprocessing.connection import Connection

    from animatronic.servo.sim.pty import _child_main

    a, b = socket.socketpair()
    parent = Connection(os.dup(a.fileno()))
    parent.send(VirtualBus([1], process=False, wire=False).config)
    errors: list[BaseException] = []

    def run() -> None:
        try:
            _child_main(Connection(b.detach()))
        except BaseException as exc:  # noqa: BLE001 - what would be a traceback on the terminal
            errors.append(exc)

    if parent_gone_at == "ready":
        a.shutdown(socket.SHUT_RD)  # the bus's "ready" now meets a closed reader: EPIPE
    t = threading.Thread(target=run, daemon=True)
    t.start()
    if parent_gone_at == "reply":
        assert parent.recv()[0] == "ready"
        a.shutdown(socket.SHUT_RD)
        parent.send(("records", ()))
    t.join(10)
    parent.close()
    a.close()
    return t, errors


@pytest.mark.parametrize("when", ["ready", "reply"])
def test_bus_whose_parent_went_ends_quietly(when):
    # A signal that ends `servos sim` between its call and the bus's answer left the bus
    # process printing a traceback on the user's terminal (seen once in bench/stress.py's
    # 20 runs: test_play's servos-sim SIGHUP test). The bus now ends without one.
    t, errors = _serve_in_thread(when)
    assert not t.is_alive(), "the bus kept serving for a parent that is gone"
    assert errors == []
