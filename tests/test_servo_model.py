"""The virtual bus's protocol, control tables, servo model and faults, tested on ``SimServer``
directly: bytes in, bytes out, time passed in. No pseudo-terminal, no sleeps."""

from __future__ import annotations

import struct

import pytest

from animatronic.servo import controltable as ct
from animatronic.servo.protocol import (
    ALERT, Corrupt, Packet, PacketReader, crc16, make_packet, make_packet1, status_packet, status_packet1,
)
from animatronic.servo.sim import CLEAR_MULTI_TURN, OVERLOAD, SimServer, SimServo, SimString

US = 1e-6
BYTE = 10 * US  # one byte at 1 Mbps


def bus(*servos: SimServo, wire: bool = True, baud: int = 1_000_000) -> SimServer:
    return SimServer(servos, wire=wire, baud=baud)


def x(dxl_id: int, model: int = 1200, position: int | None = None, *, rdt: int | None = 0, **kw) -> SimServo:
    s = SimServo(dxl_id, model, position, **kw)
    if rdt is not None:
        s.set("return_delay_time", rdt)
    return s


def status(server: SimServer, pkt: bytes, now: float = 0.0) -> list[Packet]:
    """The status packets the servos answer ``pkt`` with (either protocol)."""
    out = PacketReader().feed(server.exchange(pkt, now))
    assert all(isinstance(p, Packet) for p in out), out
    return out  # type: ignore[return-value]


def read(server: SimServer, dxl_id: int, addr: int, n: int, now: float = 0.0) -> tuple[int, bytes]:
    (p,) = status(server, make_packet(dxl_id, 0x02, struct.pack("<HH", addr, n)), now)
    return p.params[0], p.params[1:]


def write(server: SimServer, dxl_id: int, addr: int, value: int, size: int, now: float = 0.0) -> int:
    v = value & ((1 << 8 * size) - 1)
    (p,) = status(server, make_packet(dxl_id, 0x03, struct.pack("<H", addr) + v.to_bytes(size, "little")), now)
    return p.params[0]


# -- framing ---------------------------------------------------------------------------------


def test_packets_are_the_emanual_vectors():
    assert make_packet(1, 0x01) == bytes.fromhex("FFFFFD0001030001194E")
    assert make_packet1(1, 0x02, bytes([43, 1])) == bytes.fromhex("FFFF0104022B01CC")  # 1.0: read temperature
    # The e-Manual's Protocol 2.0 ping reply (model 1030, firmware 38).
    assert status_packet(1, 0, bytes([0x06, 0x04, 0x26])) == bytes.fromhex("FFFFFD00010700550006042665 5D")


def test_reader_splits_resyncs_and_flags_bad_crc():
    good = make_packet(3, 0x02, bytes([132, 0, 4, 0]))
    bad = bytearray(make_packet(4, 0x01))
    bad[-1] ^= 0xFF
    stream = b"\x00\x13garbage" + good + bytes(bad) + good
    r = PacketReader()
    out = []
    for i in range(0, len(stream), 5):  # arrives in small pieces
        out += r.feed(stream[i : i + 5], 0.0)
    assert [type(p) for p in out] == [Packet, Corrupt, Packet]
    assert out[0].id == 3 and out[0].inst == 0x02 and out[0].params == bytes([132, 0, 4, 0])
    assert out[1].id == 4
    assert r.dropped == 9 + len(bad)


def test_stuffing_round_trip_and_crc_covers_stuffed_bytes():
    params = b"\x74\x00\xff\xff\xfd\x00"
    pkt = make_packet(1, 0x03, params)
    assert b"\xff\xff\xfd\xfd" in pkt[7:]
    assert pkt[5] | pkt[6] << 8 == 1 + len(params) + 1 + 2  # stuffed body + CRC
    assert crc16(pkt[:-2]) == pkt[-2] | pkt[-1] << 8
    (p,) = PacketReader().feed(pkt)
    assert p.params == params


def test_reader_tells_the_protocols_apart_on_one_stream():
    stream = make_packet(1, 0x01) + make_packet1(2, 0x01) + b"\xff" + make_packet1(3, 0x02, bytes([36, 2]))
    out = PacketReader().feed(stream)
    assert [(p.protocol, p.id, p.inst) for p in out] == [(2, 1, 1), (1, 2, 1), (1, 3, 2)]
    bad = bytearray(make_packet1(5, 0x01))
    bad[-1] ^= 1
    assert isinstance(PacketReader().feed(bytes(bad))[0], Corrupt)


def test_a_flush_that_cut_a_packet_costs_that_packet_only():
    """pypot flushes before each packet; on a pseudo-terminal that can throw away the tail
    of the packet before. What is left must neither eat the next packet nor linger."""
    s = bus(x(1))
    cut = make_packet(0xFE, 0x83, struct.pack("<HH", 116, 4) + bytes([1]) + (2000).to_bytes(4, "little"))[:9]
    # The next packet comes at once: found inside the broken one's length.
    replies = status(s, cut + make_packet(1, 0x01), 0.0)
    assert [p.id for p in replies] == [1]
    # A broken packet left waiting past a servo's receive timeout is dropped before new bytes.
    assert s.exchange(cut, 1.0) == b""
    assert [p.id for p in status(s, make_packet(1, 0x01), 1.5)] == [1]
    assert s.reader.timeouts == 1


# -- control tables ----------------------------------------------------------------------------


@pytest.mark.parametrize("model, name", [(1200, "XL330-M288"), (1060, "XL430-W250"), (1020, "XM430-W350"),
                                         (1120, "XM540-W270"), (1090, "2XL430-W250")])
def test_tables_come_from_the_robotis_model_files(model, name):
    t = ct.table(model)
    assert t.model.name == name
    assert (t.item("goal_position").address, t.item("goal_position").size) == (116, 4)
    assert (t.item("indirect_address_1").address, t.item("indirect_data_1").address) == (168, 224)
    assert t.item("operating_mode").eeprom and not t.item("torque_enable").eeprom
    spans = sorted((it.address, it.end) for it in t.items)
    assert all(a_end <= b for (_, a_end), (b, _) in zip(spans, spans[1:]))  # no overlaps
    assert t.item("present_position").signed and t.item("present_position").access == "R"


def test_per_model_differences():
    assert ct.table(1060).has("present_load") and not ct.table(1060).has("present_current")  # XL430: no current sensor
    assert not ct.table(1060).has("current_limit") and ct.table(1020).has("current_limit")
    assert ct.table(1120).has("external_port_data_1") and not ct.table(1020).has("external_port_data_1")
    assert ct.table(1200).size == 244 and ct.table(1020).size == 662  # XL330: 20 indirect items; X430: 56
    assert ct.table(1020).item("indirect_data_29").address == 634
    assert SimServo(4, 1020).get("current_limit") == 1193


@pytest.mark.parametrize("model, top", [(12, 1023), (18, 1023), (29, 4095), (310, 4095), (320, 4095)])
def test_protocol_1_tables(model, top):
    t = ct.table(model)
    assert t.model.protocol == 1
    assert (t.item("goal_position").address, t.item("goal_position").size) == (30, 2)
    assert (t.item("present_position").address, t.item("torque_enable").address) == (36, 24)
    assert t.eeprom_end == 24 and t.item("ccw_angle_limit").default == top
    assert ct.baud_of(1, 1) == 1_000_000 and ct.baud_of(34, 1) == 57_600


# -- instructions ----------------------------------------------------------------------------


def test_ping_and_broadcast_ping_answer_in_id_order():
    s = bus(x(3, 1060), x(1, 1200), x(2, 1020))
    (p,) = status(s, make_packet(2, 0x01))
    assert p.params == bytes([0]) + struct.pack("<HB", 1020, 45)
    assert status(s, make_packet(9, 0x01)) == []
    assert [p.id for p in status(s, make_packet(0xFE, 0x01))] == [1, 2, 3]


def test_eeprom_needs_torque_off_and_read_only_items_refuse():
    s = bus(x(1))
    addr = ct.item("max_position_limit").address
    assert write(s, 1, 64, 1, 1) == 0
    assert write(s, 1, addr, 3000, 4) == 7  # access error
    assert read(s, 1, addr, 4) == (0, (4095).to_bytes(4, "little"))
    assert write(s, 1, 64, 0, 1) == 0 and write(s, 1, addr, 3000, 4) == 0
    assert write(s, 1, 132, 5, 4) == 7  # Present Position is read-only
    assert write(s, 1, 116, 5, 2) == 5  # half an item: data length
    assert write(s, 1, 64, 1, 1) == 0
    assert write(s, 1, 116, 3500, 4) == 6  # beyond the position limit: data limit, not applied
    assert s.servos[1].get("goal_position") == 2048


def test_motion_follows_the_profile_velocity():
    s = bus(x(1, position=2048))
    pv = 50  # × 0.229 rev/min = 11.45 rpm = 781.7 ticks/s
    speed = pv * 0.229 / 60 * 4096
    assert write(s, 1, 112, pv, 4) == 0 and write(s, 1, 64, 1, 1) == 0
    assert write(s, 1, 116, 3048, 4, now=1.0) == 0
    t_goal = 1.0 + 16 * BYTE  # the goal took effect when its packet had arrived
    err, data = read(s, 1, 132, 4, now=1.4)
    t_read = 1.4 + 14 * BYTE
    assert err == 0 and int.from_bytes(data, "little") == round(2048 + speed * (t_read - t_goal))
    assert read(s, 1, 122, 1, now=1.4)[1] == b"\x01"  # still moving
    assert read(s, 1, 132, 4, now=5.0)[1] == (3048).to_bytes(4, "little")


def test_torque_on_holds_present_position():
    s = bus(x(2, 1020, 1000))
    s.servos[2].set("goal_position", 3000)  # a stale goal from before
    assert write(s, 2, 64, 1, 1) == 0
    assert read(s, 2, 132, 4, now=1.0)[1] == (1000).to_bytes(4, "little")


def test_bus_watchdog_stops_the_servo_and_refuses_goals():
    s = bus(x(1))
    assert write(s, 1, 64, 1, 1) == 0 and write(s, 1, 98, 2, 1) == 0  # 40 ms
    assert read(s, 1, 98, 1, now=0.03) == (0, b"\x02")  # in time: still armed
    assert read(s, 1, 98, 1, now=0.2) == (0, b"\xff")  # a gap of 170 ms: fired (-1)
    assert write(s, 1, 116, 2100, 4, now=0.21) == 4  # range error until cleared
    assert write(s, 1, 98, 0, 1, now=0.22) == 0 and write(s, 1, 116, 2100, 4, now=0.23) == 0


def test_status_return_level():
    s = bus(x(1))
    assert status(s, make_packet(1, 0x03, bytes([68, 0, 1]))) == []  # from now on: PING and READ only
    assert status(s, make_packet(1, 0x03, bytes([65, 0, 1]))) == []
    assert read(s, 1, 65, 1) == (0, b"\x01")
    s.servos[1].set("status_return_level", 0)
    assert status(s, make_packet(1, 0x02, bytes([65, 0, 1, 0]))) == []
    assert [p.id for p in status(s, make_packet(1, 0x01))] == [1]  # PING always answers


def test_reg_write_waits_for_action():
    s = bus(x(1), x(2))
    s.servos[1].set("torque_enable", 1)
    assert [p.params for p in status(s, make_packet(1, 0x04, struct.pack("<Hi", 116, 2500)))] == [b"\x00"]
    assert read(s, 1, 69, 1) == (0, b"\x01") and s.servos[1].get("goal_position") == 2048
    assert status(s, make_packet(0xFE, 0x05)) == []  # broadcast ACTION: no status
    assert s.servos[1].get("goal_position") == 2500 and s.servos[1].get("registered_instruction") == 0
    assert status(s, make_packet(2, 0x05))[0].params == b"\x01"  # nothing registered: result fail


def test_factory_reset_options_and_reboot():
    s = bus(x(1))
    for name, v in (("id", 1), ("led", 1), ("max_position_limit", 3000)):
        s.servos[1].set(name, v)
    s.servos[1].set("baud_rate", 1)
    status(s, make_packet(1, 0x08))  # REBOOT: RAM to defaults, EEPROM kept
    assert s.servos[1].get("led") == 0 and s.servos[1].get("max_position_limit") == 3000
    status(s, make_packet(1, 0x06, bytes([0x02])))  # keep id and baud
    assert s.servos[1].get("max_position_limit") == 4095 and s.servos[1].get("baud_rate") == 1
    s.servos[1].set("id", 7)
    s._rekey()
    status(s, make_packet(7, 0x06, bytes([0xFF])))  # everything, id too
    assert list(s.servos) == [1] and s.servos[1].get("baud_rate") == 1 and s.servos[1].baud == 57_600


def test_id_write_answers_from_the_old_id():
    s = bus(x(3))
    (p,) = status(s, make_packet(3, 0x03, bytes([7, 0, 12])))
    assert p.id == 3 and p.params == b"\x00"
    assert [q.id for q in status(s, make_packet(12, 0x01))] == [12] and status(s, make_packet(3, 0x01)) == []


def test_servos_hear_only_their_own_line_rate():
    s = bus(x(1), x(2))
    s.servos[1].set("baud_rate", 3)  # 1 Mbps
    s.servos[2].set("baud_rate", 1)  # 57 600 (the factory rate)
    s.check_baud = True
    s.line_baud = 1_000_000
    assert [p.id for p in status(s, make_packet(0xFE, 0x01))] == [1]
    s.line_baud = 57_600
    assert [p.id for p in status(s, make_packet(0xFE, 0x01))] == [2]


def test_string_loads_past_taut_stalls_at_the_bind_and_overloads():
    s = bus(x(1))
    srv = s.servos[1]
    srv.string = SimString(taut=2148, bind=2448, overload_s=0.3)
    limit = srv.get("current_limit")
    write(s, 1, 64, 1, 1)
    write(s, 1, 116, 2298, 4, now=0.0)  # half way from taut to the bind
    assert srv.get("present_current") == 0
    read(s, 1, 132, 4, now=1.0)
    assert srv.get("present_position") == 2298 and srv.get("present_current") == round(0.6 * limit * 150 / 300)
    write(s, 1, 116, 2700, 4, now=1.0)  # past the bind: the horn stops there at full current
    read(s, 1, 132, 4, now=1.2)
    assert srv.get("present_position") == 2448 and srv.get("present_current") == limit
    assert srv.get("torque_enable") == 1 and srv.hardware_error == 0
    read(s, 1, 132, 4, now=2.0)  # stalled for longer than overload_s: shut down
    assert srv.hardware_error == OVERLOAD and srv.get("torque_enable") == 0
    (p,) = status(s, make_packet(1, 0x03, bytes([64, 0, 1])), now=2.1)  # torque on is refused, with the alert bit
    assert p.params[0] & ALERT and srv.get("torque_enable") == 0
    status(s, make_packet(1, 0x08), now=2.2)
    assert srv.hardware_error == 0 and write(s, 1, 64, 1, 1, now=2.3) == 0 and srv.get("torque_enable") == 1


def test_another_master_holding_torque_locks_the_eeprom():
    s = bus(x(1))
    s.servos[1].hold_torque = True
    write(s, 1, 64, 1, 1)
    assert write(s, 1, 64, 0, 1) == 0 and s.servos[1].get("torque_enable") == 1
    assert write(s, 1, 7, 9, 1) == 7


# -- wire time and Return Delay Time --------------------------------------------------------------


def test_a_reply_is_available_once_it_has_crossed_the_wire():
    s = bus(x(1, rdt=None))  # factory Return Delay Time: 250 × 2 µs
    (r,) = s.receive(make_packet(1, 0x01), 5.0)
    assert r.at == pytest.approx(5.0 + 10 * BYTE + 500 * US + 14 * BYTE)
    s.servos[1].set("return_delay_time", 0)
    (r,) = s.receive(make_packet(1, 0x01), 6.0)
    assert r.at == pytest.approx(6.0 + 24 * BYTE)  # 0.24 ms: the wire alone
    s.line_baud = 57_600
    (r,) = s.receive(make_packet(1, 0x01), 7.0)
    assert r.at == pytest.approx(7.0 + 24 * 10 / 57_600)


def test_sync_read_of_nine_takes_the_wire_time_in_order():
    s = bus(*[x(i) for i in range(1, 10)])
    replies = s.receive(make_packet(0xFE, 0x82, struct.pack("<HH", 132, 4) + bytes(range(1, 10))), 0.0)
    assert [PacketReader().feed(r.data)[0].id for r in replies] == list(range(1, 10))
    ends = [r.at for r in replies]
    assert ends == sorted(ends)
    assert ends[-1] == pytest.approx((14 + 9) * BYTE + 9 * 15 * BYTE)  # 1.58 ms at 1 Mbps
    # The next instruction waits for the wire to be free.
    (r,) = s.receive(make_packet(1, 0x01), 0.0)
    assert r.at == pytest.approx(ends[-1] + 24 * BYTE)


def test_no_wire_model_answers_at_once():
    s = bus(x(1), wire=False)
    assert [r.at for r in s.receive(make_packet(1, 0x01), 3.0)] == [3.0]


# -- fast sync and bulk read, clear, indirect ---------------------------------------------------


def _fast_parts(pkt: bytes, sizes: list[int], asked: int | None = None) -> list[tuple[int, int, bytes]]:
    """Check a fast status packet part by part (each CRC over the packet so far)."""
    assert pkt[:5] == b"\xff\xff\xfd\x00\xfe" and pkt[7] == 0x55
    if asked is None:
        assert pkt[5] | pkt[6] << 8 == 1 + sum(n + 4 for n in sizes)
    out, off = [], 8
    for n in sizes:
        end = off + n + 4
        assert crc16(pkt[: end - 2]) == pkt[end - 2] | pkt[end - 1] << 8
        out.append((pkt[off], pkt[off + 1], pkt[off + 2 : off + 2 + n]))
        off = end
    assert off == len(pkt)
    return out


def test_fast_sync_read_is_one_status_packet():
    s = bus(x(1, position=100), x(2, 1020, 200), x(3, 1060, 300))
    (r,) = s.receive(make_packet(0xFE, 0x8A, struct.pack("<HH", 132, 4) + bytes([1, 2, 3])), 0.0)
    assert _fast_parts(r.data, [4, 4, 4]) == [(0, i, (100 * i).to_bytes(4, "little")) for i in (1, 2, 3)]
    assert r.at == pytest.approx((14 + 3) * BYTE + (8 + 3 * 8) * BYTE)
    # A missing servo leaves its part out: the packet ends short, the parts before it check.
    s.servos[3].online = False
    (r,) = s.receive(make_packet(0xFE, 0x8A, struct.pack("<HH", 132, 4) + bytes([1, 2, 3])), 1.0)
    assert r.data[5] | r.data[6] << 8 == 1 + 3 * 8 and len(r.data) == 8 + 2 * 8
    assert _fast_parts(r.data, [4, 4], asked=3)[1][1] == 2


def test_fast_bulk_read_reads_different_items():
    s = bus(x(1, position=1234), x(2))
    s.servos[2].set("present_temperature", 41)
    prm = struct.pack("<BHH", 1, 132, 4) + struct.pack("<BHH", 2, 146, 1)
    (r,) = s.receive(make_packet(0xFE, 0x9A, prm), 0.0)
    assert _fast_parts(r.data, [4, 1]) == [(0, 1, (1234).to_bytes(4, "little")), (0, 2, b"\x29")]
    assert [p.id for p in status(s, make_packet(0xFE, 0x92, prm))] == [1, 2]  # plain Bulk Read: one each


def test_clear_resets_the_multi_turn_count_when_stopped():
    s = bus(x(1))
    srv = s.servos[1]
    srv.set("operating_mode", 4)  # extended position
    write(s, 1, 64, 1, 1)
    write(s, 1, 116, 10_000, 4, now=0.0)
    assert status(s, make_packet(1, 0x10, CLEAR_MULTI_TURN), now=0.1)[0].params == b"\x01"  # moving: result fail
    assert read(s, 1, 132, 4, now=5.0)[1] == (10_000).to_bytes(4, "little")
    assert status(s, make_packet(1, 0x10, CLEAR_MULTI_TURN), now=5.0)[0].params == b"\x00"
    assert read(s, 1, 132, 4, now=5.1)[1] == (10_000 % 4096).to_bytes(4, "little")
    assert status(s, make_packet(1, 0x10, b"\x01\x00"), now=5.2)[0].params == b"\x04"  # wrong key: range


@pytest.mark.parametrize("model", [1200, 1020])
def test_indirect_data_stands_for_the_addresses_it_names(model):
    """The SDK's indirect_address example: LED + Goal Position written through Indirect
    Data 1–5 (224), Moving + Present Position read through Indirect Data 6–10 (229)."""
    s = bus(x(1, model, 2048))
    for i, a in enumerate([65, 116, 117, 118, 119, 122, 132, 133, 134, 135]):
        assert write(s, 1, 168 + 2 * i, a, 2) == 0
    write(s, 1, 64, 1, 1)
    data = bytes([1]) + (3000).to_bytes(4, "little")
    (p,) = status(s, make_packet(1, 0x03, struct.pack("<H", 224) + data))
    assert p.params == b"\x00" and s.servos[1].get("led") == 1 and s.servos[1].get("goal_position") == 3000
    err, got = read(s, 1, 229, 5, now=0.01)
    assert err == 0 and got[0] == 1 and int.from_bytes(got[1:], "little") == s.servos[1].get("present_position")
    assert read(s, 1, 229, 5, now=5.0)[1] == b"\x00" + (3000).to_bytes(4, "little")
    # A goal beyond the limits is refused through Indirect Data too.
    write(s, 1, 64, 0, 1)
    write(s, 1, 48, 3500, 4)
    write(s, 1, 64, 1, 1)
    assert status(s, make_packet(1, 0x03, struct.pack("<H", 224) + bytes([0]) + (4000).to_bytes(4, "little")))[0].params == b"\x06"


# -- faults ---------------------------------------------------------------------------------------


def test_corrupt_packets_in_and_out():
    s = bus(x(1))
    pkt = bytearray(make_packet(1, 0x01))
    pkt[-2] ^= 0x01
    assert s.exchange(bytes(pkt), 0.0) == status_packet(1, 3)
    assert s.tally["corrupt_in"] == 1 and s.received[-1].corrupt
    s = bus(x(1))
    s.corrupt_every = 2
    got = [PacketReader().feed(s.exchange(make_packet(1, 0x01), 1.0 + k))[0] for k in range(4)]
    assert [type(p) for p in got] == [Packet, Corrupt, Packet, Corrupt]


def test_a_stale_reply_precedes_the_next_read():
    s = bus(x(1))
    s.stale = 1
    out = status(s, make_packet(1, 0x02, bytes([132, 0, 4, 0])))
    assert [p.params for p in out] == [b"\x00", b"\x00" + (2048).to_bytes(4, "little")]


def test_a_removed_servo_hears_nothing():
    s = bus(x(1), x(2))
    s.call("remove", (2,), 0.0)
    assert [p.id for p in status(s, make_packet(0xFE, 0x01))] == [1]
    s.call("restore", (2,), 0.0)
    assert [p.id for p in status(s, make_packet(0xFE, 0x01))] == [1, 2]


def test_the_control_channel_runs_only_its_calls():
    s = bus(x(1))
    assert s.call("get", (1, "model_number"), 0.0) == 1200
    for name in ("_rekey", "receive", "servos", "__class__"):
        with pytest.raises(ValueError, match="unknown virtual-bus call"):
            s.call(name, (), 0.0)


# -- Protocol 1.0 and mixed buses ------------------------------------------------------------------


def status1(server: SimServer, pkt: bytes, now: float = 0.0) -> list[Packet]:
    out = status(server, pkt, now)
    assert all(p.protocol == 1 for p in out)
    return out


def test_ax12_speaks_protocol_1_with_10_bit_positions():
    s = bus(x(1, 12))
    (p,) = status1(s, make_packet1(1, 0x01))
    assert p.raw == status_packet1(1, 0)
    (p,) = status1(s, make_packet1(1, 0x02, bytes([0, 2])))  # model number
    assert p.inst == 0 and p.params == (12).to_bytes(2, "little")
    assert status1(s, make_packet1(1, 0x03, bytes([24, 1])))[0].inst == 0  # torque on
    assert status1(s, make_packet1(1, 0x03, bytes([30]) + (1000).to_bytes(2, "little")))[0].inst == 0
    assert status1(s, make_packet1(1, 0x03, bytes([30]) + (1500).to_bytes(2, "little")))[0].inst == 0x02  # angle limit
    (p,) = status1(s, make_packet1(1, 0x02, bytes([36, 2])), now=10.0)
    assert int.from_bytes(p.params, "little") == 1000
    bad = bytearray(make_packet1(1, 0x01))
    bad[-1] ^= 0x0F
    assert PacketReader().feed(s.exchange(bytes(bad), 11.0))[0].inst == 0x10  # checksum error bit
    assert status(s, make_packet(1, 0x01)) == []  # a 1.0 servo does not hear 2.0


def test_protocol_1_sync_write_and_mx_bulk_read():
    s = bus(x(1, 12, 100), x(2, 29, 2000))
    for i in (1, 2):
        s.servos[i].set("torque_enable", 1)
    prm = bytes([30, 2]) + bytes([1]) + (600).to_bytes(2, "little") + bytes([2]) + (2100).to_bytes(2, "little")
    assert s.exchange(make_packet1(0xFE, 0x83, prm), 0.0) == b""
    assert [s.servos[i].get("goal_position") for i in (1, 2)] == [600, 2100]
    out = status1(s, make_packet1(0xFE, 0x92, bytes([0, 2, 1, 36, 2, 2, 36])), now=10.0)
    assert [(p.id, int.from_bytes(p.params, "little")) for p in out] == [(1, 600), (2, 2100)]


def test_one_bus_carries_both_protocols():
    """ROBOTIS's protocol_combined example: a 1.0 servo and a 2.0 servo on one port."""
    s = bus(x(1, 1200, protocol=1), x(2, 1200), x(3, 12))
    assert [p.id for p in status(s, make_packet(0xFE, 0x01))] == [2]
    assert [p.id for p in status1(s, make_packet1(1, 0x01))] == [1]
    assert status1(s, make_packet1(1, 0x03, bytes([64, 1])))[0].inst == 0  # X-series table in 1.0 framing
    assert status1(s, make_packet1(1, 0x03, bytes([116]) + (3000).to_bytes(4, "little")))[0].inst == 0
    assert write(s, 2, 64, 1, 1) == 0 and write(s, 2, 116, 1000, 4) == 0
    assert s.servos[1].get("goal_position") == 3000 and s.servos[2].get("goal_position") == 1000
    t, goals = s.goal_frames([1, 2, 3])
    assert goals.tolist() == [[3000, -1, -1], [-1, 1000, -1]]
