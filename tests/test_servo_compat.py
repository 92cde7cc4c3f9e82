"""Compatibility suite: ROBOTIS's own DynamixelSDK example flows (python/tests/ in its
repository), rewritten as tests and run unchanged but for port, baud and ids against the
virtual bus on its pseudo-terminal; then pypot, an independent client, for the calls it
has (Protocol 1.0: AX-12A, MX-28).

These are end-to-end tests on a real tty with the bus in its own process, so they are
marked ``realtime``: they wait on the wall clock (a servo that has to move), and the SDK's
port gets a generous reply timeout (:class:`Port`): on a busy machine a pseudo-terminal can
hold a reply for tens of milliseconds, longer than the SDK's 34 ms.
"""

from __future__ import annotations

import time

import pytest
from dynamixel_sdk import (
    COMM_SUCCESS, DXL_HIBYTE, DXL_HIWORD, DXL_LOBYTE, DXL_LOWORD, GroupBulkRead, GroupBulkWrite, GroupSyncRead,
    GroupSyncWrite, PacketHandler, PortHandler,
)

from animatronic.servo.sim import VirtualBus

pytestmark = pytest.mark.realtime

ADDR_TORQUE_ENABLE, ADDR_LED_RED, ADDR_GOAL_POSITION, ADDR_MOVING, ADDR_PRESENT_POSITION = 64, 65, 116, 122, 132
LEN_GOAL_POSITION = LEN_PRESENT_POSITION = 4


def ok(result) -> object:
    """The value of an SDK call that returns ``(..., comm_result, error)``; both must be 0."""
    *value, comm, error = result
    assert comm == COMM_SUCCESS and error == 0, (comm, error)
    return value[0] if len(value) == 1 else value


def four(v: int) -> list[int]:
    return [DXL_LOBYTE(DXL_LOWORD(v)), DXL_HIBYTE(DXL_LOWORD(v)), DXL_LOBYTE(DXL_HIWORD(v)), DXL_HIBYTE(DXL_HIWORD(v))]


class Port(PortHandler):
    """The SDK's port, with 200 ms more to wait for a reply than its 34 ms."""

    def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK name
        super().setPacketTimeout(packet_length)
        self.packet_timeout += 200.0


@pytest.fixture
def port_at():
    """``port_at(vb, baud)``: an SDK port opened on a virtual bus, closed afterwards."""
    opened = []

    def open_(vb: VirtualBus, baud: int) -> PortHandler:
        p = Port(vb.port)
        assert p.openPort() and p.setBaudRate(baud)
        opened.append(p)
        return p

    yield open_
    for p in opened:
        p.closePort()


def wait_for(read, done, timeout: float = 10.0):
    """``read()`` until ``done(value)`` (or the timeout): the last value. A servo that has to
    move is waited for, not slept on: as fast as it moves, and as long as a loaded machine
    needs."""
    deadline = time.monotonic() + timeout
    while True:
        value = read()
        if done(value) or time.monotonic() > deadline:
            return value
        time.sleep(0.02)


def wait_until_reached(ph, port, dxl_id: int, goal: int, threshold: int = 20, timeout: float = 10.0) -> int:
    """The examples' loop: read Present Position until it is within the threshold."""
    deadline = time.monotonic() + timeout
    while True:
        present = ok(ph.read4ByteTxRx(port, dxl_id, ADDR_PRESENT_POSITION))
        if abs(goal - present) <= threshold or time.monotonic() > deadline:
            return present
        time.sleep(0.02)


# -- protocol2_0/ ------------------------------------------------------------------------------


def test_ping(port_at):
    with VirtualBus({1: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        assert ok(ph.ping(port, 1)) == 1200


def test_broadcast_ping(port_at):
    with VirtualBus({1: 1200, 2: 1060, 3: 1020}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        found, result = ph.broadcastPing(port)
        assert result == COMM_SUCCESS and found == {1: [1200, 46], 2: [1060, 45], 3: [1020, 45]}


def test_read_write(port_at):
    with VirtualBus({1: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1))
        for goal in (1000, 3000):
            ok(ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, goal))
            assert abs(wait_until_reached(ph, port, 1, goal) - goal) <= 20
        ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 0))


def test_sync_read_write(port_at):
    with VirtualBus({1: 1200, 2: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        gw = GroupSyncWrite(port, ph, ADDR_GOAL_POSITION, LEN_GOAL_POSITION)
        gr = GroupSyncRead(port, ph, ADDR_PRESENT_POSITION, LEN_PRESENT_POSITION)
        for i in (1, 2):
            ok(ph.write1ByteTxRx(port, i, ADDR_TORQUE_ENABLE, 1))
            assert gr.addParam(i)
        assert gw.addParam(1, four(1500)) and gw.addParam(2, four(2500))
        assert gw.txPacket() == COMM_SUCCESS
        gw.clearParam()
        deadline = time.monotonic() + 10
        while True:
            assert gr.txRxPacket() == COMM_SUCCESS
            assert gr.isAvailable(1, ADDR_PRESENT_POSITION, 4) and gr.isAvailable(2, ADDR_PRESENT_POSITION, 4)
            p1, p2 = gr.getData(1, ADDR_PRESENT_POSITION, 4), gr.getData(2, ADDR_PRESENT_POSITION, 4)
            if (abs(p1 - 1500) <= 20 and abs(p2 - 2500) <= 20) or time.monotonic() > deadline:
                break
            time.sleep(0.02)
        assert abs(p1 - 1500) <= 20 and abs(p2 - 2500) <= 20


def test_fast_sync_read(port_at):
    with VirtualBus({1: 1200, 2: 1020, 3: 1060}, positions={1: 100, 2: 200, 3: 300}, baud=1_000_000) as vb:
        port, ph = port_at(vb, 1_000_000), PacketHandler(2.0)
        gr = GroupSyncRead(port, ph, ADDR_PRESENT_POSITION, LEN_PRESENT_POSITION)
        for i in (1, 2, 3):
            assert gr.addParam(i)
        assert gr.fastSyncRead() == COMM_SUCCESS
        assert [gr.getData(i, ADDR_PRESENT_POSITION, 4) for i in (1, 2, 3)] == [100, 200, 300]
        assert [r.inst for r in vb.records()] == [0x8A]


def test_bulk_read_write(port_at):
    with VirtualBus({1: 1200, 2: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        bw, br = GroupBulkWrite(port, ph), GroupBulkRead(port, ph)
        for i in (1, 2):
            ok(ph.write1ByteTxRx(port, i, ADDR_TORQUE_ENABLE, 1))
        assert br.addParam(1, ADDR_PRESENT_POSITION, 4) and br.addParam(2, ADDR_LED_RED, 1)
        assert bw.addParam(1, ADDR_GOAL_POSITION, 4, four(2600)) and bw.addParam(2, ADDR_LED_RED, 1, [1])
        assert bw.txPacket() == COMM_SUCCESS
        bw.clearParam()
        time.sleep(0.5)
        assert br.txRxPacket() == COMM_SUCCESS
        assert br.isAvailable(1, ADDR_PRESENT_POSITION, 4) and br.isAvailable(2, ADDR_LED_RED, 1)
        assert abs(br.getData(1, ADDR_PRESENT_POSITION, 4) - 2600) <= 20 and br.getData(2, ADDR_LED_RED, 1) == 1


def test_fast_bulk_read(port_at):
    with VirtualBus({1: 1200, 2: 1200}, positions={1: 1234}, baud=1_000_000) as vb:
        port, ph = port_at(vb, 1_000_000), PacketHandler(2.0)
        br = GroupBulkRead(port, ph)
        ok(ph.write1ByteTxRx(port, 2, ADDR_LED_RED, 1))
        assert br.addParam(1, ADDR_PRESENT_POSITION, 4) and br.addParam(2, ADDR_LED_RED, 1)
        assert br.fastBulkRead() == COMM_SUCCESS
        assert br.getData(1, ADDR_PRESENT_POSITION, 4) == 1234 and br.getData(2, ADDR_LED_RED, 1) == 1


def test_reboot(port_at):
    with VirtualBus({1: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        ok(ph.write1ByteTxRx(port, 1, ADDR_LED_RED, 1))
        ok(ph.reboot(port, 1))
        assert ok(ph.read1ByteTxRx(port, 1, ADDR_LED_RED)) == 0  # RAM back to its defaults


def test_factory_reset(port_at):
    with VirtualBus({1: 1200}, baud=1_000_000) as vb:
        port, ph = port_at(vb, 1_000_000), PacketHandler(2.0)
        ok(ph.factoryReset(port, 1, 0x01))  # 0x01: everything but the id
        time.sleep(0.05)
        assert port.setBaudRate(57_600)  # the factory rate
        assert ok(ph.read1ByteTxRx(port, 1, 8)) == 1
        ok(ph.write1ByteTxRx(port, 1, 8, 3))  # back to 1 Mbps
        time.sleep(0.05)
        assert port.setBaudRate(1_000_000)
        assert ok(ph.read1ByteTxRx(port, 1, 8)) == 3


def test_clear_multi_turn(port_at):
    with VirtualBus({1: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        ok(ph.write1ByteTxRx(port, 1, 11, 4))  # extended position control
        ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1))
        ok(ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, 1_048_575))
        # More than one turn (≈ 0.6 s at 103 rev/min; a quarter turn more for margin).
        present = wait_for(lambda: ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)), lambda p: p > 4096 + 1024)
        ok(ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, present))  # stop where it is
        time.sleep(0.3)
        present = ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION))
        assert present > 4096
        ok(ph.clearMultiTurn(port, 1))
        assert ok(ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)) == present % 4096


def test_indirect_address(port_at):
    with VirtualBus({1: 1200}, baud=57_600) as vb:
        port, ph = port_at(vb, 57_600), PacketHandler(2.0)
        gw = GroupSyncWrite(port, ph, 224, 5)  # LED + Goal Position through Indirect Data 1-5
        gr = GroupSyncRead(port, ph, 229, 5)  # Moving + Present Position through Indirect Data 6-10
        ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 0))
        for k, addr in enumerate([ADDR_LED_RED, 116, 117, 118, 119]):
            ok(ph.write2ByteTxRx(port, 1, 168 + 2 * k, addr))
        for k, addr in enumerate([ADDR_MOVING, 132, 133, 134, 135]):
            ok(ph.write2ByteTxRx(port, 1, 178 + 2 * k, addr))
        ok(ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1))
        assert gr.addParam(1)
        assert gw.addParam(1, [1] + four(3000)) and gw.txPacket() == COMM_SUCCESS
        deadline = time.monotonic() + 10
        while True:
            assert gr.txRxPacket() == COMM_SUCCESS and gr.isAvailable(1, 229, 5)
            moving, present = gr.getData(1, 229, 1), gr.getData(1, 230, 4)
            if (not moving and abs(present - 3000) <= 20) or time.monotonic() > deadline:
                break
            time.sleep(0.02)
        assert not moving and abs(present - 3000) <= 20
        assert ok(ph.read1ByteTxRx(port, 1, ADDR_LED_RED)) == 1


def test_multi_port(port_at):
    with VirtualBus({1: 1200}, baud=57_600) as vb1, VirtualBus({2: 1200}, baud=57_600) as vb2:
        p1, p2, ph = port_at(vb1, 57_600), port_at(vb2, 57_600), PacketHandler(2.0)
        ok(ph.write1ByteTxRx(p1, 1, ADDR_TORQUE_ENABLE, 1))
        ok(ph.write1ByteTxRx(p2, 2, ADDR_TORQUE_ENABLE, 1))
        ok(ph.write4ByteTxRx(p1, 1, ADDR_GOAL_POSITION, 1000))
        ok(ph.write4ByteTxRx(p2, 2, ADDR_GOAL_POSITION, 3000))
        assert abs(wait_until_reached(ph, p1, 1, 1000) - 1000) <= 20 and abs(wait_until_reached(ph, p2, 2, 3000) - 3000) <= 20
        assert ph.ping(p1, 2)[1] != COMM_SUCCESS  # each port has its own servos


def test_protocol_combined(port_at):
    """A Protocol 1.0 servo (an X-series with Protocol Type 1, X addresses) and a 2.0 one on one port."""
    with VirtualBus({1: 1200, 2: 1200}, protocols={1: 1}, baud=57_600) as vb:
        port, ph1, ph2 = port_at(vb, 57_600), PacketHandler(1.0), PacketHandler(2.0)
        ok(ph1.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1))
        ok(ph2.write1ByteTxRx(port, 2, ADDR_TORQUE_ENABLE, 1))
        for g1, g2 in ((100, 100), (4000, 4000)):
            ok(ph1.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, g1))
            ok(ph2.write4ByteTxRx(port, 2, ADDR_GOAL_POSITION, g2))
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                p1 = ok(ph1.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION))
                p2 = ok(ph2.read4ByteTxRx(port, 2, ADDR_PRESENT_POSITION))
                if abs(g1 - p1) <= 10 and abs(g2 - p2) <= 20:
                    break
                time.sleep(0.02)
            assert abs(g1 - p1) <= 10 and abs(g2 - p2) <= 20
        assert ph2.ping(port, 1)[1] != COMM_SUCCESS and ph1.ping(port, 2)[1] != COMM_SUCCESS


# -- protocol1_0/ -------------------------------------------------------------------------------


def test_protocol_1_ping_read_write_sync_write(port_at):
    with VirtualBus({1: 12, 2: 12}, baud=1_000_000) as vb:
        port, ph = port_at(vb, 1_000_000), PacketHandler(1.0)
        assert ok(ph.ping(port, 1)) == 12  # the SDK reads the model number after the ping
        for i in (1, 2):
            ok(ph.write1ByteTxRx(port, i, 24, 1))
        gw = GroupSyncWrite(port, ph, 30, 2)  # Goal Position, 2 bytes, 10-bit on an AX
        assert gw.addParam(1, [DXL_LOBYTE(100), DXL_HIBYTE(100)]) and gw.addParam(2, [DXL_LOBYTE(1000), DXL_HIBYTE(1000)])
        assert gw.txPacket() == COMM_SUCCESS
        at = wait_for(lambda: (ok(ph.read2ByteTxRx(port, 1, 36)), ok(ph.read2ByteTxRx(port, 2, 36))),
                      lambda p: abs(p[0] - 100) <= 10 and abs(p[1] - 1000) <= 10)
        assert abs(at[0] - 100) <= 10 and abs(at[1] - 1000) <= 10, at
        assert ph.write2ByteTxRx(port, 1, 30, 1500) == (COMM_SUCCESS, 0x02)  # beyond the angle limit


def test_protocol_1_bulk_read(port_at):
    """MX Bulk Read. The SDK 4.1's GroupBulkRead cannot send it in 1.0 (it passes a
    fast-read flag that Protocol1PacketHandler.bulkReadTx does not take), so the packet
    handler's own bulkReadTx and readRx are called as GroupBulkRead would."""
    with VirtualBus({1: 29, 2: 29}, positions={1: 1111, 2: 2222}, baud=1_000_000) as vb:
        port, ph = port_at(vb, 1_000_000), PacketHandler(1.0)
        ok(ph.write1ByteTxRx(port, 2, 25, 1))
        with pytest.raises(TypeError):
            br = GroupBulkRead(port, ph)
            br.addParam(1, 36, 2)
            br.txPacket()
        param = [2, 1, 36, 1, 2, 25]  # (length, id, address) per servo
        assert ph.bulkReadTx(port, param, len(param)) == COMM_SUCCESS
        assert ok(ph.readRx(port, 1, 2)) == [1111 & 0xFF, 1111 >> 8]
        assert ok(ph.readRx(port, 2, 1)) == [1]


def test_protocol_1_factory_reset(port_at):
    with VirtualBus({1: 12}, baud=1_000_000) as vb:
        port, ph = port_at(vb, 1_000_000), PacketHandler(1.0)
        ok(ph.write1ByteTxRx(port, 1, 25, 1))
        ok(ph.factoryReset(port, 1))
        assert port.setBaudRate(1_000_000) and ok(ph.read1ByteTxRx(port, 1, 25)) == 0


# -- pypot, an independent client (Protocol 1.0) -----------------------------------------------------


def test_pypot_scans_reads_and_drives_ax_and_mx_servos():
    pd = pytest.importorskip("pypot.dynamixel", reason="setup.sh installs pypot (without its GUI dependencies)")
    with VirtualBus({1: 12, 2: 12, 3: 29}, positions={1: 512, 2: 512, 3: 2048}, baud=1_000_000) as vb:
        io = pd.DxlIO(vb.port, baudrate=1_000_000, timeout=0.1)
        try:
            assert io.scan([1, 2, 3, 4]) == [1, 2, 3]
            assert io.get_model([1, 2, 3]) == ("AX-12", "AX-12", "MX-28")
            assert io.get_present_position([1, 2, 3]) == pytest.approx((0.0, 0.0, 0.0), abs=0.2)
            # pypot flushes before every packet; on a pseudo-terminal that can throw away a
            # write the bus has not read yet (a USB adapter has sent it), so give it a moment.
            io.enable_torque([1, 2, 3])
            time.sleep(0.05)
            assert io.is_torque_enabled([1, 2, 3]) == (True, True, True)
            io.set_goal_position({1: 30.0, 2: -45.0, 3: 90.0})
            # Slept on, not polled: the goal is a sync write (no reply) and pypot flushes before
            # its next packet; a read right behind it threw the goal away before the bus had
            # read it (polled, the servos stayed at 0 for 10 s once, at load 17).
            time.sleep(2.0)
            got = io.get_present_position([1, 2, 3])
            assert got == pytest.approx((30.0, -45.0, 90.0), abs=1.0)
            assert [vb.get(i, "goal_position") for i in (1, 2, 3)] == [614, 358, 3071]
            io.set_angle_limit({1: (-100.0, 100.0)})
            time.sleep(0.05)
            assert io.get_angle_limit([1])[0] == pytest.approx((-100.0, 100.0), abs=0.5)
        finally:
            io.close()
