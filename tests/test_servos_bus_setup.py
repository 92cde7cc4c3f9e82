"""The ``servos set-id`` / ``set-baud`` commands end to end on the virtual bus's pseudo-terminal,
and the line rate a client sets on it. (The id and baud changes themselves, EEPROM locked
while torque is on, the string and stall model: test_servo_client.py, test_servo_model.py.)"""

from __future__ import annotations

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

from animatronic.cli import main
from animatronic.servo.sim import VirtualBus
from ptyhelp import sdk_port


@pytest.fixture
def vb():
    with VirtualBus({1: 1200, 2: 1060, 3: 1200}, positions={1: 2048, 2: 1000, 3: 3000}, baud=1_000_000) as bus:
        yield bus


# -- the virtual bus ---------------------------------------------------------------------------


@pytest.mark.realtime
def test_servos_hear_only_their_own_line_rate(vb):
    port, ph = sdk_port(vb.port, 57_600)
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
    (["set-baud", "--port", "sim", "--protocol", "1", "--id", "1", "500000"], "500000 is not a rate a show's bus can run at"),
    (["set-id", "--port", "sim", "--protocol", "1", "30", "31"], "no servo answers at id 30 on"),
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


@pytest.mark.realtime
def test_play_drives_a_mixed_bus_with_10_bit_ax_positions(write_show, tmp_path, capsys):
    """String e (the jaw's) on an AX-12A (Protocol 1.0, 1024 positions over 300°), the rest on XL330s (2.0)."""
    import csv

    import numpy as np

    show = write_show("""
        format = "animatronic-show/1"
        rig = "head"
        rate = 100
        duration = 1.0

        [channels.e]
        id = 5
        protocol = 1
        model = "AX-12A"
        zero = 512
        direction = -1
        min = 0
        max = 1023

        [[tracks]]
        name = "jaw"
        control = "jaw"
        keys = [[0.0, 0.0, "linear"], [0.5, 1.0, "linear"], [1.0, 0.0, "linear"]]
        """)
    out = tmp_path / "ticks.csv"
    assert main(["render", str(show), "-o", str(out), "--units", "ticks", "-q"]) == 0
    with open(out) as fh:
        ticks = np.array([[float(x) for x in r[1:]] for r in list(csv.reader(fh))[1:]]).astype(int)
    e = ticks[:, 4]
    assert e.max() == 512 and 0 <= e.min() < 512 - 50  # the jaw pulls string e
    log = tmp_path / "sent.csv"
    with VirtualBus({**{i: 1200 for i in range(1, 10)}, 5: 12}, positions={5: 512}) as vb:
        assert main(["play", str(show), "--port", vb.port, "--no-audio", "-q", "--log", str(log)]) == 0
        recs = [r for r in vb.records() if r.inst == 0x83]
        one = [r for r in recs if r.protocol == 1]
        assert one and all(r.params[:2] == bytes([30, 2]) for r in one)  # Goal Position, 2 bytes
        assert len(one) == len([r for r in recs if r.protocol == 2])  # both kinds every frame
        _, goals = vb.goal_frames([5])
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    frame = np.array([int(r["frame"]) for r in rows])
    assert len(rows) >= 20  # (frames a loaded machine skipped are not sent)
    assert np.array_equal(np.array([int(float(r["e"])) for r in rows]), e[frame])
    # What the player logged for string e is what the AX-12A received, in order.
    received = list(goals[goals[:, 0] >= 0, 0])
    it = iter(received)
    assert all(any(v == w for w in it) for v in e[frame])


@pytest.mark.realtime
def test_servos_sim_serves_protocol_1_servos():
    import signal
    import subprocess
    import sys
    from pathlib import Path

    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "servos", "sim", "--ids", "1-2", "--model", "AX-12A", "--once"],
        cwd=Path(__file__).resolve().parent.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        line = proc.stdout.readline()
        assert "2 × AX-12A (Protocol 1.0)" in line
        port, _ = sdk_port(line.split()[4].rstrip(":"), 1_000_000)
        assert PacketHandler(1.0).ping(port, 2)[:2] == (12, COMM_SUCCESS)
        assert PacketHandler(1.0).read2ByteTxRx(port, 1, 36)[:2] == (512, COMM_SUCCESS)
        assert PacketHandler(2.0).ping(port, 1)[1] != COMM_SUCCESS
        port.closePort()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err


@pytest.mark.realtime
def test_scan_protocol_1_on_the_sim(capsys):
    assert main(["servos", "scan", "--port", "sim", "--protocol", "1", "--ids", "1-12"]) == 0
    out = capsys.readouterr().out
    assert "9 servos" in out and out.count("│ AX-12A │") == 9 and "joint │ 0..1023" in out


@pytest.mark.realtime
def test_bring_up_of_protocol_1_servos_on_the_sim(capsys):
    """The AX-12As of a Protocol 1.0 virtual bus: monitor, set-id and set-baud with
    --protocol 1 (they said "no servo answered" before); 2.0 says to try 1.0."""
    assert main(["servos", "monitor", "--port", "sim", "--protocol", "1", "--ids", "1-3", "--once"]) == 0
    out = capsys.readouterr().out
    assert out.count("│ AX-12A │") == 3 and "0.0 %" in out and "no answer" not in out
    assert main(["servos", "set-id", "--port", "sim", "--protocol", "1", "1", "12"]) == 0
    assert "servo 1 (AX-12A) is now id 12; it answers at 12 and not at 1" in capsys.readouterr().out
    assert main(["servos", "set-baud", "--port", "sim", "--protocol", "1", "--id", "4", "115200"]) == 0
    assert "servo 4 (AX-12A) now runs at 115200 baud and answers there" in capsys.readouterr().out
    assert main(["servos", "scan", "--port", "sim", "--protocol", "1", "--ids", "1"]) == 0
    assert "none answered" not in capsys.readouterr().out
