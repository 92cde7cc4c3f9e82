"""``DynamixelBus`` through the real dynamixel-sdk, on the virtual bus in this process (the
SDK's port on a loopback to ``SimServer`` with a virtual clock): set-up, scan, read-back,
id and baud changes, the monitor, both protocols. Deterministic: nothing waits on the wall
clock, so a loaded machine gives the same result as an idle one."""

from __future__ import annotations

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS

from animatronic.errors import UserError
from animatronic.servo.bus import BusError, ServoChannel
from animatronic.servo.dynamixel import frame_budget, servos_that_fit, ticks_s_to_profile_velocity
from animatronic.servo.eeprom import change_baud, change_id
from animatronic.servo.monitor import read_status
from animatronic.servo.protocol import ALERT
from animatronic.servo.sim import OVERLOAD, SimString
from animatronic.servo.simbus import SimBus

ACCESS = 7
DATA_RANGE = 4


def open_bus(positions: dict[int, int], **kw) -> SimBus:
    b = SimBus(positions, loopback=True, **kw)
    b.open()
    return b


@pytest.fixture
def bus():
    b = open_bus({1: 2048, 2: 1000, 3: 3000}, models={1: 1200, 2: 1020, 3: 1060})
    yield b
    b.close()


def test_scan_reports_models_firmware_positions(bus):
    found = bus.scan()
    assert [(s.id, s.model_name, s.firmware, s.position) for s in found] == [
        (1, "XL330-M288", 46, 2048), (2, "XM430-W350", 45, 1000), (3, "XL430-W250", 45, 3000),
    ]
    assert found[1].extra["present_input_voltage"] == 120 and found[0].extra["return_delay_time"] == 250


def test_configure_sets_delay_mode_limits_profile_watchdog_torque(bus):
    vb = bus.virtual
    ch = ServoChannel(name="e", id=3, rest=1500, min=1024, max=3072)
    missing = bus.configure([ch, ServoChannel(name="f", id=7)], speeds=np.array([5000.0, 5000.0]), watchdog_ms=500)
    assert missing == [7] and list(bus.active) == [True, False]
    assert [vb.get(3, k) for k in ("return_delay_time", "min_position_limit", "max_position_limit", "operating_mode")] == [0, 1024, 3072, 3]
    assert vb.get(3, "torque_enable") == 1 and vb.get(3, "bus_watchdog") == 25
    assert vb.get(3, "profile_velocity") == ticks_s_to_profile_velocity(5000.0) == 320
    assert vb.get(3, "goal_position") == 3000  # torque on: holds where it is
    bus.send(np.array([2000, 0]))
    assert vb.get(3, "goal_position") == 2000
    bus.close(torque_off=True)
    assert vb.get(3, "torque_enable") == 0 and vb.get(3, "bus_watchdog") == 0


def test_read_back_uses_fast_sync_read_and_a_missing_servo_is_reported_once(bus):
    vb = bus.virtual
    bus.configure([ServoChannel(name=c, id=i) for c, i in (("a", 1), ("b", 2), ("c", 3))])
    assert bus.fast_read
    n = vb.count()
    assert list(bus.present()) == [2048, 1000, 3000]
    assert [r.inst for r in vb.records(n)] == [0x8A]
    vb.remove(2)
    events = [e for _ in range(5) for e in bus.poll(bus.clock.now())]
    assert events == ["servo 2 (string b) stopped answering; the show goes on without its read-back"]
    assert bus.errors[2].timeouts == 3 and bus.errors[1].total == bus.errors[3].total == 0
    vb.restore(2)
    bus.clock.advance(2.5)  # a lost servo is tried again every 2 s
    assert bus.poll(bus.clock.now()) == ["servo 2 (string b) answers again"]


def test_sync_read_without_fast_returns_the_others(bus):
    bus.configure([ServoChannel(id=i) for i in (1, 2, 3)])
    bus.virtual.remove(2)
    got, missing = bus.sync_read([1, 2, 3], 132, 4)
    assert missing == [2] and {i: int.from_bytes(d, "little") for i, d in got.items()} == {1: 2048, 3: 3000}
    got, missing = bus.sync_read([1, 2, 3], 132, 4, fast=True)
    assert missing == [2] and sorted(got) == [1, 3]


def test_corrupt_replies_are_counted_and_still_answers(bus):
    bus.configure([ServoChannel(id=i) for i in (1, 2, 3)])
    bus.virtual.corrupt(3)
    events = [e for _ in range(12) for e in bus.poll(bus.clock.now())]
    assert events == [] and bus.corrupt_packets > 0
    assert sum(e.corrupt for e in bus.errors.values()) == bus.corrupt_packets


def test_a_late_reply_to_another_instruction_is_not_taken_for_a_read(bus):
    # The next two READs are each preceded by a data-less status from the same servo (a
    # late reply to an earlier WRITE): the SDK would take it as the answer; the bus checks
    # its length, and reads on.
    bus.virtual.stale_replies(2)
    assert bus.read(1, "present_position") == 2048
    assert bus.read(3, "torque_enable") == 0
    assert bus.read(2, "present_position") == 1000


def test_a_string_stalls_and_an_overload_needs_a_reboot():
    bus = open_bus({1: 2048}, strings={1: SimString(taut=2100, bind=2200, overload_s=0.2)})
    vb = bus.virtual
    bus.write(1, "torque_enable", 1)
    bus.write(1, "goal_position", 2400)
    bus.clock.advance(0.6)
    assert vb.get(1, "hardware_error_status") == OVERLOAD and vb.get(1, "torque_enable") == 0
    port, ph = bus.sdk
    result, error = ph.write1ByteTxRx(port, 1, 64, 1)  # torque on is refused, with the alert bit
    assert result == COMM_SUCCESS and error & ALERT and vb.get(1, "torque_enable") == 0
    assert bus.reboot(1) and vb.get(1, "hardware_error_status") == 0
    assert bus.write(1, "torque_enable", 1) == 0 and vb.get(1, "torque_enable") == 1
    bus.close()


# -- id and baud changes ----------------------------------------------------------------------------


@pytest.fixture
def setup_bus():
    b = open_bus({1: 2048, 2: 1000, 3: 3000}, models={1: 1200, 2: 1060, 3: 1200})
    yield b
    b.close()


def test_eeprom_is_locked_while_torque_is_on(setup_bus):
    bus = setup_bus
    bus.write(1, "torque_enable", 1)
    assert bus.write(1, "id", 9) == ACCESS and bus.write(1, "baud_rate", 1) == ACCESS
    bus.write(1, "torque_enable", 0)
    assert bus.write(1, "id", 253) == DATA_RANGE and bus.write(1, "baud_rate", 9) == DATA_RANGE
    assert bus.ping(1) == 1200


def test_change_id_moves_the_servo_and_keeps_its_torque(setup_bus):
    bus = setup_bus
    bus.write(3, "torque_enable", 1)
    assert "now id 7" in change_id(bus, 3, 7).message
    assert bus.ping(7) == 1200 and bus.ping(3) is None and bus.virtual.get(7, "torque_enable") == 1


def test_change_id_refuses_a_taken_id_an_unknown_id_and_out_of_range(setup_bus):
    bus = setup_bus
    with pytest.raises(UserError, match="id 2 is taken .*a XL430-W250 answers there"):
        change_id(bus, 1, 2)
    with pytest.raises(UserError, match="no servo answers at id 5 .*ids found: 1, 2, 3"):
        change_id(bus, 5, 6)
    with pytest.raises(UserError, match="0..252"):
        change_id(bus, 1, 253)
    assert [bus.ping(i) for i in (1, 2, 3, 6)] == [1200, 1060, 1200, None]


def test_change_id_reports_an_access_error_and_changes_nothing(setup_bus):
    bus = setup_bus
    bus.virtual.hold_torque(1)  # another master keeps servo 1's torque on
    bus.write(1, "torque_enable", 1)
    with pytest.raises(BusError, match="access error.*torque is still on.*nothing changed"):
        change_id(bus, 1, 8)
    assert bus.ping(1) == 1200 and bus.ping(8) is None


def test_change_baud_switches_servo_and_adapter_and_verifies(setup_bus):
    bus = setup_bus
    done = change_baud(bus, 2, 57_600)
    assert "now runs at 57600 baud" in done.message and bus.baud == 57_600
    assert bus.ping(2) == 1060 and bus.ping(1) is None  # the others stayed at 1 Mbps
    snap = bus.virtual.snapshot()
    assert snap[2]["baud"] == 57_600 and snap[1]["baud"] == 1_000_000
    with pytest.raises(UserError, match="cannot run at 12345"):
        change_baud(bus, 2, 12_345)


def test_change_baud_access_error(setup_bus):
    bus = setup_bus
    bus.virtual.hold_torque(2)
    bus.write(2, "torque_enable", 1)
    with pytest.raises(BusError, match="refused the baud rate 57600 \\(access error"):
        change_baud(bus, 2, 57_600)
    assert bus.baud == 1_000_000 and bus.ping(2) == 1060


# -- the monitor ------------------------------------------------------------------------------


def test_monitor_rows_match_the_servos(bus):
    vb = bus.virtual
    vb.string(2, SimString(taut=1100, bind=1400))
    bus.write(2, "torque_enable", 1)
    bus.write(2, "goal_position", 1250)  # half way from taut to the bind: load on servo 2
    vb.set(1, "present_temperature", 41)
    vb.set(3, "hardware_error_status", OVERLOAD)
    bus.clock.advance(1.0)
    rows = read_status(bus, [1, 2, 3, 4], {1: 1200, 2: 1020, 3: 1060})
    assert [r.answered for r in rows] == [True, True, True, False]
    assert rows[0].temperature == 41 and rows[0].error_text() == "ok"
    assert rows[1].present == 1250 and rows[1].current == round(0.6 * 1193 * 150 / 300)
    assert rows[1].current_text() == f"{rows[1].current * 2.69:.0f} mA"
    assert rows[2].error_text() == "overload" and rows[2].current_text() == "0.0 %"  # XL430: load
    assert rows[3].error_text() == "no answer"


# -- Protocol 1.0 and mixed buses -----------------------------------------------------------------


def test_protocol_1_servos_get_angle_limits_speed_and_10_bit_goals():
    bus = open_bus({1: 512, 2: 2048}, models={1: 12, 2: 29})
    vb = bus.virtual
    chans = [ServoChannel(id=1, name="a", min=200, max=800, protocol=1, model="AX-12A"),
             ServoChannel(id=2, name="b", min=1000, max=3000, protocol=1)]
    assert bus.configure(chans, speeds=np.array([600.0, 0.0])) == []
    assert [vb.get(1, k) for k in ("cw_angle_limit", "ccw_angle_limit", "return_delay_time", "torque_enable")] == [200, 800, 0, 1]
    assert vb.get(1, "moving_speed") == 264  # 600 ticks/s of 1228.8 a turn = 29.3 rpm at 0.111 rpm a unit
    n = vb.count()
    bus.send(np.array([700, 2500]))
    (rec,) = vb.records(n)
    assert rec.protocol == 1 and rec.inst == 0x83 and rec.params[:2] == bytes([30, 2])  # Goal Position, 2 bytes
    assert vb.get(1, "goal_position") == 700 and vb.get(2, "goal_position") == 2500
    bus.clock.advance(3.0)
    assert list(bus.present()) == [700, 2500]
    bus.close()


def test_a_show_that_asks_an_ax12_for_12_bit_positions_is_refused():
    bus = open_bus({1: 512}, models={1: 12})
    with pytest.raises(BusError, match="max 4095 is beyond the AX-12A's positions 0..1023"):
        bus.configure([ServoChannel(id=1, name="a", max=4095, protocol=1)])
    with pytest.raises(BusError, match="expects a XM430-W350, but a AX-12A answers"):
        bus.configure([ServoChannel(id=1, name="a", max=1000, protocol=1, model="XM430-W350")])
    bus.close()


def test_a_mixed_bus_plays_both_protocols_each_frame():
    bus = SimBus.for_channels([
        ServoChannel(id=1, name="a", rest=512, max=1023, protocol=1),  # an AX-12A
        ServoChannel(id=2, name="b", rest=2048, protocol=2),           # an XL330
        ServoChannel(id=3, name="c", rest=2048, protocol=1, model="XL330-M288"),  # an XL330 set to 1.0
    ])
    bus.loopback = True
    bus.open()
    vb = bus.virtual
    assert vb.snapshot()[3]["protocol"] == 1 and vb.snapshot()[1]["model"] == "AX-12A"
    assert bus.configure([ServoChannel(id=1, name="a", max=1023, protocol=1), ServoChannel(id=2, name="b"),
                          ServoChannel(id=3, name="c", protocol=1)]) == []
    n = vb.count()
    bus.send(np.array([600, 2100, 2200]))
    recs = vb.records(n)
    assert sorted((r.protocol, r.params[0]) for r in recs) == [(1, 30), (1, 116), (2, 116)]
    _, goals = vb.goal_frames([1, 2, 3], n)
    assert goals.max(axis=0).tolist() == [600, 2100, 2200]
    bus.clock.advance(3.0)
    assert list(bus.present()) == [600, 2100, 2200]
    bus.close()


# -- the frame budget ------------------------------------------------------------------------------


def test_frame_budget_counts_the_wire():
    b = frame_budget(9, baud=1_000_000, rate=100)
    assert b.write_ms == pytest.approx(0.59)  # 14 + 5 × 9 bytes
    assert b.read_ms == pytest.approx((14 + 9 + 8 + 72) * 0.01) and b.read_fits
    slow = frame_budget(9, baud=57_600, rate=100)
    assert slow.write_ms == pytest.approx(59 * 10 / 57.6) and not slow.fits  # 10.2 ms of a 10 ms frame
    assert frame_budget(8, baud=57_600, rate=100).fits and not frame_budget(8, baud=57_600, rate=100).read_fits
    assert frame_budget(0, 9, baud=1_000_000, rate=100, monitor=False).write_ms == pytest.approx((8 + 27) * 0.01)
    assert servos_that_fit(1_000_000, 100) == 68 and servos_that_fit(1_000_000, 100, monitor=False) == 197
    assert servos_that_fit(57_600, 100) == 1 and servos_that_fit(57_600, 100, monitor=False) == 8


def test_the_show_knows_the_same_servo_models():
    from animatronic.servo import controltable as ct
    from animatronic.show.model import SERVO_MODELS

    assert SERVO_MODELS == {m.name: m.ticks_per_rev for m in ct.MODELS.values()}


def test_the_end_of_a_late_fast_reply_before_the_next_one_is_skipped(bus):
    """A busy machine can deliver the rest of a Fast Sync Read reply (cut short by the next
    frame) just before the next reply: its parts must neither pass for new values nor make
    the servos after them count as missing."""
    from animatronic.servo.protocol import make_packet
    from animatronic.servo.sim import SimServer, SimServo
    from animatronic.servo.sim.server import Reply

    bus.configure([ServoChannel(id=i) for i in (1, 2, 3)])
    old = SimServer([SimServo(i, position=100 * i) for i in (1, 2, 3)], wire=False)
    (late,) = old.receive(make_packet(0xFE, 0x8A, bytes([132, 0, 4, 0, 1, 2, 3])), 0.0)
    serial = bus.sdk[0].ser
    serial._pending.appendleft(Reply(bus.clock.now() + 1e-6, late.data[:8 + 2 * 8]))  # two parts of three
    got, missing = bus.sync_read([1, 2, 3], 132, 4, fast=True)
    assert missing == [] and {i: int.from_bytes(d, "little") for i, d in got.items()} == {1: 2048, 2: 1000, 3: 3000}


def test_scan_finds_protocol_1_servos_id_by_id():
    bus = open_bus({1: 512, 4: 2048, 7: 2048}, models={1: 12, 4: 29, 7: 1200}, protocols={7: 1})
    found = bus.scan(protocol=1, ids=range(0, 10))
    assert [(s.id, s.model_name, s.firmware, s.position) for s in found] == [
        (1, "AX-12A", 24, 512), (4, "MX-28", 39, 2048), (7, "XL330-M288", 46, 2048),
    ]
    assert found[0].extra["ccw_angle_limit"] == 1023 and found[2].extra["operating_mode"] == 3
    assert bus.scan() == []  # none of them speaks 2.0
    bus.close()


def test_the_player_drives_a_mixed_bus_frame_by_frame(tmp_path):
    """The player core on a fake clock with string e on an AX-12A (Protocol 1.0) and the
    others on XL330s: every show frame gives the AX its 10-bit goal, on time."""
    from animatronic.pipeline import render_show
    from animatronic.playback.audio import Transport
    from animatronic.playback.clock import FakeTimer
    from animatronic.playback.player import Player, bus_frames
    from animatronic.servo.dynamixel import DynamixelBus
    from animatronic.servo.sim import SimServer, SimServo
    from animatronic.servo.simport import SimPort
    from animatronic.show import load_show

    show_path = tmp_path / "mixed.show"
    show_path.write_text(
        'format = "animatronic-show/1"\nrig = "head"\nrate = 100\nduration = 1.0\n\n'
        '[channels.e]\nid = 5\nprotocol = 1\nmodel = "AX-12A"\nzero = 512\ndirection = -1\nmin = 0\nmax = 1023\n\n'
        '[[tracks]]\nname = "jaw"\ncontrol = "jaw"\nkeys = [[0.0, 0.0, "linear"], [0.5, 1.0, "linear"], [1.0, 0.0, "linear"]]\n'
    )
    timer = FakeTimer()
    server = SimServer([SimServo(i, 12 if i == 5 else 1200, 512 if i == 5 else 2048, now=timer.now()) for i in range(1, 10)])
    show, rig = load_show(show_path)
    bus = DynamixelBus("sim")
    bus.attach(SimPort(server, timer), now=timer.now)
    fr = bus_frames(show, rig, render_show(show, rig).frames, bus.units)
    assert bus.configure(fr.servos, speeds=fr.speeds, watchdog_ms=1000) == []
    assert fr.values[:, 4].max() == 512 and fr.values[:, 4].min() < 470  # string e in AX ticks (1228.8 a turn)
    before = server.count()
    res = Player(Transport(None, device=None, timer=timer), bus, fr, timer=timer, realtime=False).run()
    assert res.fault is None and (res.frames_sent, res.late, res.skipped) == (101, 0, 0)
    recs = [r for r in server.records(before) if r.inst == 0x83]
    assert {(r.protocol, r.params[0]) for r in recs} == {(1, 30), (2, 116)}
    _, ax = server.goal_frames([5], before)
    ax = ax[ax[:, 0] >= 0, 0]
    i0 = res.sends_before_show
    assert np.array_equal(ax[i0 : i0 + 101], fr.values[:, 4])
    assert all(e.total == 0 for e in bus.errors.values())
