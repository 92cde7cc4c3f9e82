"""``servos monitor``: one Sync Read per refresh, checked against the virtual bus's own table."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from animatronic.cli import main
from animatronic.servo.dynamixel import DynamixelBus
from animatronic.servo.monitor import BLOCK
from animatronic.servo.sim import OVERLOAD, SimString, VirtualBus

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


@pytest.fixture
def vb():
    with VirtualBus({1: 1200, 2: 1020, 3: 1060}, positions={1: 2048, 2: 1000, 3: 3000}, baud=1_000_000) as bus:
        yield bus


def _rows(text: str) -> dict[int, list[str]]:
    """Table rows of rich's box drawing, by id."""
    out = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("│┃ ").split("│")]
        if cells and cells[0].isdigit():
            out[int(cells[0])] = cells
    return out


def test_block_covers_torque_to_temperature():
    assert BLOCK == (64, 83)


@pytest.mark.realtime
def test_once_matches_the_virtual_bus(vb, capsys):
    bus = DynamixelBus(vb.port, 1_000_000, latency_ms=2.0)
    bus.open()
    vb.string(2, SimString(taut=1100, bind=1400))
    bus.write(2, "torque_enable", 1)
    bus.write(2, "goal_position", 1250)  # half way from taut to the bind: load on servo 2
    bus.write(3, "torque_enable", 1)
    bus.close()
    vb.set(1, "present_temperature", 41)
    vb.set(3, "present_input_voltage", 118)
    vb.set(3, "hardware_error_status", OVERLOAD)
    time.sleep(0.2)
    assert main(["servos", "monitor", "--port", vb.port, "--ids", "1-4", "--once"]) == 1  # 3 overloaded, 4 missing
    rows = _rows(capsys.readouterr().out)
    assert sorted(rows) == [1, 2, 3, 4]
    # id, model, torque, goal, present, moving, load/current, volts, °C, hardware error
    for i in (1, 2, 3):
        assert rows[i][3] == str(vb.get(i, "goal_position")) and rows[i][4] == str(vb.get(i, "present_position"))
    assert rows[1][1:3] == ["XL330-M288", "off"] and rows[1][8] == "41" and rows[1][9] == "ok"
    assert rows[2][1:3] == ["XM430-W350", "on"] and rows[2][4] == "1250"
    amps = vb.get(2, "present_current")
    assert amps == round(0.6 * 1193 * 150 / 300) and rows[2][6] == f"{amps * 2.69:.0f} mA"
    assert rows[3][1] == "XL430-W250" and rows[3][7] == "11.8" and rows[3][9] == "overload"
    assert rows[3][6] == "0.0 %"  # the XL430 reports load, not current
    assert rows[4][9] == "no answer"


@pytest.mark.realtime
def test_live_table_keeps_going_when_a_servo_drops_out(vb):
    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "servos", "monitor", "--port", vb.port, "--ids", "1-3", "--hz", "20"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    def wait_for_packets(n: int) -> None:
        # Generous: a loaded machine takes seconds to start Python and the command (a
        # Ctrl-C before the live table is up is an interrupted start, exit 130).
        deadline = time.monotonic() + 60
        while vb.counts()["packets"] < n:
            assert time.monotonic() < deadline and proc.poll() is None, (vb.counts(), proc.poll())
            time.sleep(0.05)

    try:
        wait_for_packets(8)  # 3 pings, then sync reads
        vb.remove(3)
        wait_for_packets(vb.counts()["packets"] + 3)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err, err
    rows = _rows(out)
    assert rows[3][9] == "no answer" and rows[1][9] == "ok" and rows[2][9] == "ok"


@pytest.mark.realtime
def test_no_servo_at_all_is_one_line(vb, capsys):
    vb.remove(1), vb.remove(2), vb.remove(3)
    assert main(["servos", "monitor", "--port", vb.port, "--once"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no servo answered" in err


@pytest.mark.realtime
def test_an_ax_bus_asked_in_protocol_2_says_to_try_protocol_1(capsys):
    with VirtualBus({1: 12, 2: 12}, positions={1: 512, 2: 512}) as ax:
        assert main(["servos", "monitor", "--port", ax.port, "--once"]) == 1
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "AX/MX servos speak Protocol 1.0: add --protocol 1" in err
        assert main(["servos", "scan", "--port", ax.port]) == 0
        out = capsys.readouterr().out
        assert "0 servos" in out and "AX/MX servos speak Protocol 1.0: add --protocol 1" in " ".join(out.split())
        # With --ids, a mixed bus: an id silent in 2.0 is asked in 1.0 too.
        assert main(["servos", "monitor", "--port", ax.port, "--ids", "1-2", "--once"]) == 0
        assert capsys.readouterr().out.count("│ AX-12A │") == 2
