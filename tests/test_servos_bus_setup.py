"""Bring-up on the virtual bus through the real SDK: the string/stall model, id and baud
changes (EEPROM locked while torque is on), and the ``servos set-id`` / ``set-baud`` commands."""

from __future__ import annotations

import time

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from animatronic.cli import main
from animatronic.errors import UserError
from animatronic.servo.bus import BusError
from animatronic.servo.dynamixel import DynamixelBus
from animatronic.servo.eeprom import change_baud, change_id
from animatronic.servo.protocol import ALERT
from animatronic.servo.sim import OVERLOAD, SimString, VirtualBus

ACCESS = 7
DATA_RANGE = 4


@pytest.fixture
def vb():
    with VirtualBus({1: 1200, 2: 1060, 3: 1200}, positions={1: 2048, 2: 1000, 3: 3000}, baud=1_000_000) as bus:
        yield bus


@pytest.fixture
def bus(vb):
    b = DynamixelBus(vb.port, 1_000_000, latency_ms=2.0)
    b.open()
    yield b
    b.close()


def _sdk(path: str, baud: int):
    port = PortHandler(path)
    assert port.openPort() and port.setBaudRate(baud)
    return port, PacketHandler(2.0)


# -- the virtual bus ---------------------------------------------------------------------------


def test_string_loads_past_taut_and_stalls_at_the_bind(vb, bus):
    vb.string(1, SimString(taut=2148, bind=2448, overload_s=0.3))
    limit = vb.get(1, "current_limit")
    assert bus.write(1, "torque_enable", 1) == 0
    bus.write(1, "goal_position", 2000)  # the slack side: no load
    time.sleep(0.1)
    assert vb.get(1, "present_position") == 2000 and vb.get(1, "present_current") == 0
    bus.write(1, "goal_position", 2298)  # half way from taut to the bind
    time.sleep(0.15)
    assert vb.get(1, "present_position") == 2298
    assert vb.get(1, "present_current") == round(0.6 * limit * 150 / 300)
    bus.write(1, "goal_position", 2700)  # past the bind: the horn stops there at full current
    time.sleep(0.15)
    assert vb.get(1, "present_position") == 2448 and vb.get(1, "present_current") == limit
    assert vb.get(1, "torque_enable") == 1 and vb.get(1, "hardware_error_status") == 0


def test_overload_shuts_the_servo_down_until_a_reboot(vb, bus):
    vb.string(1, SimString(taut=2100, bind=2200, overload_s=0.2))
    bus.write(1, "torque_enable", 1)
    bus.write(1, "goal_position", 2400)
    time.sleep(0.4)
    assert vb.get(1, "hardware_error_status") == OVERLOAD and vb.get(1, "torque_enable") == 0
    port, ph = bus.sdk
    result, error = ph.write1ByteTxRx(port, 1, 64, 1)  # torque on is refused, with the alert bit
    assert result == COMM_SUCCESS and error & ALERT
    assert vb.get(1, "torque_enable") == 0
    assert bus.reboot(1)
    time.sleep(0.05)
    assert vb.get(1, "hardware_error_status") == 0
    assert bus.write(1, "torque_enable", 1) == 0 and vb.get(1, "torque_enable") == 1


def test_eeprom_is_locked_while_torque_is_on(vb, bus):
    bus.write(1, "torque_enable", 1)
    assert bus.write(1, "id", 9) == ACCESS
    assert bus.write(1, "baud_rate", 1) == ACCESS
    assert bus.ping(1) == 1200 and bus.ping(9) is None
    bus.write(1, "torque_enable", 0)
    assert bus.write(1, "id", 253) == DATA_RANGE  # 253.. are reserved
    assert bus.write(1, "baud_rate", 9) == DATA_RANGE
    assert bus.ping(1) == 1200


def test_id_write_answers_from_the_old_id_then_the_servo_answers_at_the_new_one(vb, bus):
    port, ph = bus.sdk
    result, error = ph.write1ByteTxRx(port, 3, 7, 12)
    assert (result, error) == (COMM_SUCCESS, 0)
    assert bus.ping(12) == 1200 and bus.ping(3) is None
    assert bus.ping(1) == 1200 and bus.ping(2) == 1060
    assert vb.get(12, "present_position") == 3000


def test_servos_hear_only_their_own_line_rate(vb):
    port, ph = _sdk(vb.port, 57_600)
    assert ph.ping(port, 1)[1] != COMM_SUCCESS  # servos at 1 Mbps do not hear 57 600 baud
    assert port.setBaudRate(1_000_000)
    assert ph.ping(port, 1)[:2] == (1200, COMM_SUCCESS)
    assert ph.write1ByteTxRx(port, 2, 8, 1) == (COMM_SUCCESS, 0)  # servo 2 → 57 600
    assert ph.ping(port, 2)[1] != COMM_SUCCESS
    assert port.setBaudRate(57_600)
    assert ph.ping(port, 2)[:2] == (1060, COMM_SUCCESS) and ph.ping(port, 1)[1] != COMM_SUCCESS
    port.closePort()


# -- set-id / set-baud -------------------------------------------------------------------------


def test_change_id_moves_the_servo_and_keeps_its_torque(vb, bus):
    bus.write(3, "torque_enable", 1)
    done = change_id(bus, 3, 7)
    assert "now id 7" in done.message
    assert bus.ping(7) == 1200 and bus.ping(3) is None
    assert vb.get(7, "torque_enable") == 1


def test_change_id_refuses_a_taken_id_unknown_id_and_out_of_range(vb, bus):
    with pytest.raises(UserError, match="id 2 is taken .*a XL430-W250 answers there"):
        change_id(bus, 1, 2)
    with pytest.raises(UserError, match="no servo answers at id 5 .*ids found: 1, 2, 3"):
        change_id(bus, 5, 6)
    with pytest.raises(UserError, match="0..252"):
        change_id(bus, 1, 253)
    assert [bus.ping(i) for i in (1, 2, 3, 6, 253)] == [1200, 1060, 1200, None, None]


def test_change_id_reports_an_access_error_and_changes_nothing(vb, bus):
    vb.hold_torque(1)  # another master keeps servo 1's torque on
    bus.write(1, "torque_enable", 1)
    with pytest.raises(BusError, match="access error.*torque is still on.*nothing changed"):
        change_id(bus, 1, 8)
    assert bus.ping(1) == 1200 and bus.ping(8) is None


def test_change_baud_switches_servo_and_adapter_and_verifies(vb, bus):
    done = change_baud(bus, 2, 57_600)
    assert "now runs at 57600 baud" in done.message and bus.baud == 57_600
    assert bus.ping(2) == 1060 and bus.ping(1) is None  # the others stayed at 1 Mbps
    assert vb.snapshot()[2]["baud"] == 57_600 and vb.snapshot()[1]["baud"] == 1_000_000
    with pytest.raises(UserError, match="cannot run at 12345"):
        change_baud(bus, 2, 12_345)


def test_change_baud_access_error(vb, bus):
    vb.hold_torque(2)
    bus.write(2, "torque_enable", 1)
    with pytest.raises(BusError, match="refused the baud rate 57600 \\(access error"):
        change_baud(bus, 2, 57_600)
    assert bus.baud == 1_000_000 and bus.ping(2) == 1060


# -- the commands ------------------------------------------------------------------------------


def test_set_id_command(vb, capsys):
    assert main(["servos", "set-id", "--port", vb.port, "1", "20"]) == 0
    out = capsys.readouterr().out
    assert "servo 1 (XL330-M288) is now id 20" in out
    assert main(["servos", "set-id", "--port", vb.port, "20", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "id 2 is taken" in err
    vb.hold_torque(20)
    vb.set(20, "torque_enable", 1)
    assert main(["servos", "set-id", "--port", vb.port, "20", "21"]) == 1
    assert "access error" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["set-id", "--port", "/dev/nonexistent-adapter", "1", "2"], "serial port /dev/nonexistent-adapter not found"),
    (["set-id", "--port", "sim", "1", "300"], "NEW: servo ids are 0..252"),
    (["set-id", "--port", "sim", "x", "3"], "OLD: expected a servo id"),
    (["set-id", "--port", "sim", "30", "31"], "no servo answers at id 30"),
    (["set-baud", "--port", "sim", "--id", "1", "12345"], "cannot run at 12345"),
    (["set-baud", "--port", "sim", "--id", "999", "57600"], "--id: servo ids are 0..252"),
    (["set-baud", "--port", "maestro:/dev/ttyACM-none", "--id", "1", "57600"], "needs Dynamixel servos"),
    (["monitor", "--port", "sim", "--baud", "1234"], "--baud: Dynamixel X-series servos cannot run at 1234"),
    (["monitor", "--port", "sim", "--ids", "1-x"], "--ids: expected numbers"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(["servos", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err, err


def test_set_baud_command_on_the_sim(capsys):
    assert main(["servos", "set-baud", "--port", "sim", "--id", "4", "57600"]) == 0
    out = capsys.readouterr().out
    assert "servo 4 (XL330-M288) now runs at 57600 baud" in out
    assert "still run at 1000000 baud: 1, 2, 3, 5, 6, 7, 8, 9" in out


@pytest.mark.parametrize("sub", ["calibrate", "monitor", "set-id", "set-baud"])
def test_every_subcommand_explains_itself(sub, capsys):
    with pytest.raises(SystemExit) as e:
        main(["servos", sub, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--port" in out and len(out.splitlines()) > 8


@pytest.mark.parametrize("argv", [["set-id", "1", "2"], ["set-baud", "--id", "1", "57600"], ["monitor", "--once"]])
def test_a_port_that_is_no_serial_port_is_one_line_and_exit_2(argv, capsys):
    # /dev/null exists but is no serial port: bad input (issue 12), refused before opening.
    assert main(["servos", *argv, "--port", "/dev/null"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "/dev/null is a character device but not a serial port" in err and "Traceback" not in err
