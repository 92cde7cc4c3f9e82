"""The virtual Dynamixel bus, driven by the real dynamixel-sdk over a pseudo-terminal."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from dynamixel_sdk import COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncWrite, PacketHandler, PortHandler

from animatronic.servo import controltable as ct
from animatronic.servo.dynamixel import DynamixelBus, ticks_s_to_profile_velocity
from animatronic.servo.protocol import Corrupt, Packet, PacketReader, crc16, make_packet, status_packet
from animatronic.servo.sim import SimServo, VirtualBus
from animatronic.show.model import Channel


@pytest.fixture
def vb():
    with VirtualBus({1: 1200, 2: 1020, 3: 1060}, positions={1: 2048, 2: 1000, 3: 3000}) as bus:
        yield bus


@pytest.fixture
def sdk(vb):
    port = PortHandler(vb.port)
    assert port.openPort()
    yield port, PacketHandler(2.0)
    port.closePort()


# -- framing --------------------------------------------------------------------------------


def test_ping_packet_is_the_emanual_vector():
    assert make_packet(1, 0x01) == bytes.fromhex("FFFFFD0001030001194E")


def test_reader_splits_resyncs_and_flags_bad_crc():
    good = make_packet(3, 0x02, bytes([132, 0, 4, 0]))
    bad = bytearray(make_packet(4, 0x01))
    bad[-1] ^= 0xFF
    stream = b"\x00\x13garbage" + good + bytes(bad) + good
    r = PacketReader()
    out = []
    for i in range(0, len(stream), 5):  # arrives in small pieces
        out += r.feed(stream[i : i + 5])
    assert [type(p) for p in out] == [Packet, Corrupt, Packet]
    assert out[0].id == 3 and out[0].inst == 0x02 and out[0].params == bytes([132, 0, 4, 0])
    assert out[1].id == 4
    assert r.dropped == 9


def test_stuffing_round_trip_and_crc_covers_stuffed_bytes():
    params = b"\x74\x00\xff\xff\xfd\x00"
    pkt = make_packet(1, 0x03, params)
    assert b"\xff\xff\xfd\xfd" in pkt[7:]
    assert pkt[5] | pkt[6] << 8 == 1 + len(params) + 1 + 2  # stuffed body + CRC
    assert crc16(pkt[:-2]) == pkt[-2] | pkt[-1] << 8
    (p,) = PacketReader().feed(pkt)
    assert p.params == params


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


def test_scan_reports_models_firmware_positions(vb):
    bus = DynamixelBus(vb.port)
    bus.open()
    try:
        found = bus.scan()
    finally:
        bus.close()
    assert [(s.id, s.model_name, s.firmware, s.position) for s in found] == [
        (1, "XL330-M288", 46, 2048), (2, "XM430-W350", 45, 1000), (3, "XL430-W250", 45, 3000),
    ]
    assert found[1].extra["present_input_voltage"] == 120


def test_eeprom_needs_torque_off_and_read_only_items_refuse(vb, sdk):
    port, ph = sdk
    addr = ct.item("max_position_limit").address
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, addr, 3000) == (COMM_SUCCESS, 7)  # access error
    assert ph.read4ByteTxRx(port, 1, addr)[0] == 4095
    assert ph.write1ByteTxRx(port, 1, 64, 0) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, addr, 3000) == (COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, addr)[0] == 3000
    # Present Position is read-only; half an item is a length error.
    assert ph.write4ByteTxRx(port, 1, 132, 5)[1] == 7
    assert ph.write2ByteTxRx(port, 1, 116, 5)[1] == 5
    # Goal beyond the position limit in position mode: data limit error, not applied.
    assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == 0
    assert ph.write4ByteTxRx(port, 1, 116, 3500)[1] == 6
    assert vb.get(1, "goal_position") == 2048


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


def test_motion_follows_the_profile_velocity(vb, sdk):
    port, ph = sdk
    pv = 50  # × 0.229 rev/min = 11.45 rpm = 781.7 ticks/s
    speed = pv * 0.229 / 60 * 4096
    assert ph.write4ByteTxRx(port, 1, 112, pv)[1] == 0
    assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == 0
    t0 = time.monotonic()
    assert ph.write4ByteTxRx(port, 1, 116, 3048)[1] == 0
    time.sleep(0.4)
    pos, _, _ = ph.read4ByteTxRx(port, 1, 132)
    dt = time.monotonic() - t0
    assert 2048 + speed * 0.4 * 0.9 <= pos <= 2048 + speed * dt + 2
    assert ph.read1ByteTxRx(port, 1, 122)[0] == 1  # still moving
    assert ticks_s_to_profile_velocity(speed) == pv


def test_torque_on_holds_present_position(vb, sdk):
    port, ph = sdk
    vb.set(2, "goal_position", 3000)  # a stale goal from before
    assert ph.write1ByteTxRx(port, 2, 64, 1)[1] == 0
    time.sleep(0.05)
    assert ph.read4ByteTxRx(port, 2, 132)[0] == 1000


def test_bus_watchdog_stops_the_servo_and_refuses_goals(vb, sdk):
    port, ph = sdk
    assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == 0
    assert ph.write1ByteTxRx(port, 1, 98, 2)[1] == 0  # 40 ms
    time.sleep(0.15)
    assert ph.read1ByteTxRx(port, 1, 98)[0] == 0xFF  # -1: the watchdog fired
    assert ph.write4ByteTxRx(port, 1, 116, 2100)[1] == 4  # range error until cleared
    assert ph.write1ByteTxRx(port, 1, 98, 0)[1] == 0
    assert ph.write4ByteTxRx(port, 1, 116, 2100)[1] == 0


def test_corrupt_incoming_packet_gets_crc_error_status(vb, sdk):
    port, _ = sdk
    pkt = bytearray(make_packet(1, 0x01))
    pkt[-2] ^= 0x01
    port.ser.write(bytes(pkt))
    deadline = time.monotonic() + 1.0
    got = b""
    while time.monotonic() < deadline and len(got) < 11:
        got += port.ser.read(64)
    assert got == status_packet(1, 3)
    assert vb.counts()["corrupt_in"] == 1


def test_corrupt_status_packets_are_reported_by_the_sdk(vb, sdk):
    port, ph = sdk
    vb.corrupt(2)
    results = [ph.ping(port, 1)[1] for _ in range(4)]
    assert results == [COMM_SUCCESS, COMM_RX_CORRUPT, COMM_SUCCESS, COMM_RX_CORRUPT]


def test_sync_read_with_a_missing_servo_returns_the_others(vb):
    bus = DynamixelBus(vb.port)
    bus.open()
    try:
        bus.configure([Channel(string="a", id=1), Channel(string="b", id=2), Channel(string="c", id=3)])
        vb.remove(2)
        got, missing = bus.sync_read([1, 2, 3], 132, 4)
        assert missing == [2]
        assert {i: int.from_bytes(d, "little") for i, d in got.items()} == {1: 2048, 3: 3000}
        # Reported once after a few misses in a row, then quiet.
        events = [e for _ in range(5) for e in bus.poll(time.monotonic())]
        assert events == ["servo 2 (string b) stopped answering; the show goes on without its read-back"]
        assert bus.errors[2].timeouts == 3
    finally:
        bus.close()


def test_configure_sets_mode_limits_profile_watchdog_torque(vb):
    bus = DynamixelBus(vb.port)
    bus.open()
    try:
        ch = Channel(string="e", id=3, zero=1500, min=1024, max=3072)
        missing = bus.configure([ch, Channel(string="f", id=7)], speeds=np.array([5000.0, 5000.0]), watchdog_ms=500)
        assert missing == [7]
        assert list(bus.active) == [True, False]
        assert vb.get(3, "min_position_limit") == 1024
        assert vb.get(3, "max_position_limit") == 3072
        assert vb.get(3, "operating_mode") == 3
        assert vb.get(3, "torque_enable") == 1
        assert vb.get(3, "bus_watchdog") == 25
        assert vb.get(3, "profile_velocity") == ticks_s_to_profile_velocity(5000.0) == 320
        assert vb.get(3, "goal_position") == 3000  # torque on: holds where it is
        bus.send(np.array([2000, 0]))
        time.sleep(0.05)
        assert vb.get(3, "goal_position") == 2000
    finally:
        bus.close(torque_off=True)
    assert vb.get(3, "torque_enable") == 0
    assert vb.get(3, "bus_watchdog") == 0


def test_control_table_is_the_x_series_layout():
    s = SimServo(4, 1020)
    assert ct.item("goal_position").address == 116 and ct.item("present_position").address == 132
    assert ct.item("bus_watchdog").area == "ram" and ct.item("operating_mode").area == "eeprom"
    assert s.get("model_number") == 1020 and s.get("id") == 4 and s.get("current_limit") == 1193
    # Items never overlap and all fit in the memory.
    spans = sorted((it.address, it.end) for it in ct.ITEMS)
    assert all(a_end <= b for (_, a_end), (b, _) in zip(spans, spans[1:]))
    assert spans[-1][1] <= ct.TABLE_SIZE


def test_port_vanishing_raises_port_gone(vb):
    from animatronic.servo.bus import PortGone

    bus = DynamixelBus(vb.port)
    bus.open()
    bus.configure([Channel(string="a", id=1)])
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
        port = PortHandler(vb.port)
        port.openPort()
        try:
            assert PacketHandler(2.0).ping(port, 5)[:2] == (1200, COMM_SUCCESS)
        finally:
            port.closePort()
        assert os.path.exists(vb.port)


def test_a_late_reply_to_another_instruction_is_not_taken_for_a_read(vb):
    bus = DynamixelBus(vb.port)
    bus.open()
    try:
        # The next two READs are each preceded by a data-less status from the same servo
        # (a late reply to an earlier WRITE, as on a loaded machine): the SDK would take
        # it as the answer; the bus checks its length, and asks again.
        vb.stale_replies(2)
        assert bus.read(1, "present_position") == 2048
        assert bus.read(3, "torque_enable") == 0
        assert bus.read(2, "present_position") == 1000
    finally:
        bus.close()
