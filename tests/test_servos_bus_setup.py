"""The ``servos set-id`` / ``set-baud`` commands end to end on the virtual bus's pseudo-terminal,
and the line rate a client sets on it. (The id and baud changes themselves, EEPROM locked
while torque is on, the string and stall model: test_servo_client.py, test_servo_model.py.)"""

from __future__ import annotations

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from animatronic.cli import main
from animatronic.servo.sim import VirtualBus


@pytest.fixture
def vb():
    with VirtualBus({1: 1200, 2: 1060, 3: 1200}, positions={1: 2048, 2: 1000, 3: 3000}, baud=1_000_000) as bus:
        yield bus


def _sdk(path: str, baud: int):
    port = PortHandler(path)
    assert port.openPort() and port.setBaudRate(baud)
    return port, PacketHandler(2.0)


# -- the virtual bus ---------------------------------------------------------------------------


@pytest.mark.realtime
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


# -- the commands ------------------------------------------------------------------------------


@pytest.mark.realtime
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


@pytest.mark.realtime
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


# -- play and the frame budget ------------------------------------------------------------------


@pytest.mark.realtime
def test_play_refuses_a_show_whose_frames_do_not_fit_the_wire(simple_show, capsys):
    # Nine XL330s at 57 600 baud: a Sync Write of Goal Position is 59 bytes = 10.2 ms > 10 ms.
    assert main(["play", str(simple_show), "--port", "sim", "--baud", "57600", "--no-audio", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "one frame for 9 servos takes 10.24 ms on the wire at 57600 baud, longer than the 10.00 ms" in err[-1]


@pytest.mark.realtime
def test_play_warns_when_the_read_back_does_not_fit(simple_show, capsys):
    assert main(["play", str(simple_show), "--port", "sim", "--baud", "57600", "--rate", "50", "--no-audio",
                 "-q", "--end", "0.1"]) == 0
    err = capsys.readouterr().err
    assert "warning: at 57600 baud the read-back of 9 servos (17.88 ms) does not fit between frames (9.76 ms free)" in err
