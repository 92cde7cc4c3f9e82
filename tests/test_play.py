"""``animatronic play`` end to end on the real clock: the command → dynamixel-sdk → a
pseudo-terminal → the virtual bus in its own process, which records each frame.

These are the few ``realtime`` tests: what only the whole path shows (options, messages,
signals, a port that vanishes, the log file). Their assertions hold on a loaded machine:
a frame the OS made more than a period late is skipped by design, so they check that
every frame *sent* is the rendered one, in order, and that sent + skipped = all. The
frame logic itself (timing, lead, skipping, easing, rest, faults) is tested exactly on a
fake clock in test_player_core.py.
"""

from __future__ import annotations

import csv
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.servo.sim import VirtualBus
from ptyhelp import sdk_port
from playhelp import IDS, REST, find_block, render_ticks, write_show

ROOT = Path(__file__).resolve().parent.parent


def sent_counts(err: str) -> tuple[int, int, int]:
    """(sent, total, skipped) from the report's first line."""
    m = re.search(r"frames sent: (\d+) of (\d+)(?:, (\d+) skipped)?", err)
    assert m, err
    return int(m[1]), int(m[2]), int(m[3] or 0)


def assert_sent_in_order(arrived: np.ndarray, ticks: np.ndarray, frames: list[int]) -> None:
    """The rows of ``arrived`` from the first show frame on are ``ticks[frames]`` in order."""
    block = ticks[frames]
    start = find_block(arrived, block)
    assert start >= 0, "the frames sent did not arrive in order with the rendered ticks"


def wait_for_packets(vb: VirtualBus, proc: subprocess.Popen, n: int) -> None:
    """Until the bus has had ``n`` packets from ``proc``. Generous: a loaded machine takes
    seconds to start Python and the command, and a signal sent before the show is under
    way tests something else."""
    deadline = time.monotonic() + 60
    while vb.count() < n:
        assert time.monotonic() < deadline and proc.poll() is None, (vb.count(), proc.poll())
        time.sleep(0.05)


@pytest.fixture
def vb():
    with VirtualBus(IDS, positions={i: int(REST[i - 1]) for i in IDS}) as bus:
        yield bus


# -- the main job ---------------------------------------------------------------------------


@pytest.mark.realtime
def test_every_frame_arrives_with_the_rendered_goal_positions(vb, tmp_path, capsys):
    show = write_show(tmp_path)
    ticks = render_ticks(show, tmp_path)
    log = tmp_path / "sent.csv"
    assert main(["play", str(show), "--port", vb.port, "--audio-device", "null", "--log", str(log), "-q"]) == 0
    err = capsys.readouterr().err
    sent, total, skipped = sent_counts(err)
    assert total == len(ticks) and sent + skipped == total and sent >= total // 2
    assert "Traceback" not in err
    # The read-back between frames waits only until the next frame is due (frames first): on
    # a loaded machine a pty reply can miss that and count as a timeout (3 servos × 1 in one
    # run at load 9). Nothing else may go wrong: no corrupt packet, hardware error, lost servo.
    errors = [line for line in err.splitlines() if line.startswith("errors:")]
    assert errors and all(line == "errors: none" or re.fullmatch(r"errors: .+: \d+ timeouts", line) for line in errors), errors
    # The log has every frame sent, with its values, in show order, never early.
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    frames = [int(r["frame"]) for r in rows]
    assert len(rows) == sent and frames == sorted(set(frames)) and frames[0] == 0 and frames[-1] == total - 1
    assert np.array_equal(np.array([[int(r[s]) for s in "abcdefghi"] for r in rows]), ticks[frames])
    assert all(float(r["sent_s"]) >= float(r["due_s"]) - 0.0005 for r in rows)
    # What the servos received: an ease from rest, those frames in order, an ease back to rest.
    t, arrived = vb.goal_frames(IDS)
    assert_sent_in_order(arrived, ticks, frames)
    assert np.all(np.diff(t) >= 0)
    assert np.array_equal(arrived[-1], REST)


@pytest.mark.realtime
def test_rest_pose_is_reached_after_the_show(vb, tmp_path):
    show = write_show(tmp_path, 0.6)
    assert main(["play", str(show), "--port", vb.port, "--no-audio", "-q"]) == 0
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        present = [vb.get(i, "present_position") for i in IDS]
        if present == list(REST):
            break
        time.sleep(0.05)
    assert present == list(REST)
    assert all(vb.get(i, "torque_enable") == 1 for i in IDS)  # torque left on by default
    assert all(vb.get(i, "bus_watchdog") == 0 for i in IDS)


@pytest.mark.realtime
def test_torque_off_at_end(vb, tmp_path):
    show = write_show(tmp_path, 0.4)
    assert main(["play", str(show), "--port", vb.port, "--no-audio", "-q", "--torque-off-at-end"]) == 0
    assert all(vb.get(i, "torque_enable") == 0 for i in IDS)


@pytest.mark.realtime
def test_start_and_end_play_only_that_span(vb, tmp_path, capsys):
    show = write_show(tmp_path, 1.2)
    ticks = render_ticks(show, tmp_path)
    log = tmp_path / "sent.csv"
    assert main(["play", str(show), "--port", vb.port, "--audio", "null", "--start", "0.5", "--end", "0.9",
                 "--log", str(log), "-q"]) == 0
    sent, total, skipped = sent_counts(capsys.readouterr().err)
    assert total == 41 and sent + skipped == 41
    with open(log) as fh:
        frames = [int(r["frame"]) for r in csv.DictReader(fh)]
    assert 50 <= frames[0] and frames[-1] <= 90 and frames[-1] == 90
    _, arrived = vb.goal_frames(IDS)
    assert_sent_in_order(arrived, ticks, frames)
    # Nothing of the show outside the span was sent (ease frames lie between poses).
    assert find_block(arrived, ticks[49:51]) == -1 and find_block(arrived, ticks[90:92]) == -1


@pytest.mark.realtime
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_sends_the_servos_to_rest(vb, tmp_path, sig, status):
    show = write_show(tmp_path, 6.0)
    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "play", str(show), "--port", vb.port, "--audio", "null", "-q"],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )
    try:
        wait_for_packets(vb, proc, 150)  # well into the show
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == status, err
    assert f"stopped by {sig.name}; servos at rest" in err
    assert "Traceback" not in err
    _, arrived = vb.goal_frames(IDS)
    assert np.array_equal(arrived[-1], REST)
    assert len(arrived) < 500  # it did stop early


# -- faults -----------------------------------------------------------------------------------


@pytest.mark.realtime
def test_a_servo_missing_at_start(tmp_path, capsys):
    show = write_show(tmp_path, 0.4, audio=False)
    with VirtualBus(IDS[:-1]) as vb:
        assert main(["play", str(show), "--port", vb.port, "-q"]) == 0
        err = capsys.readouterr().err
        assert "warning: servo 9 (string i) did not answer" in err and "the show goes on without it" in err
        _, arrived = vb.goal_frames(IDS)
        assert np.all(arrived[:, 8] == -1) and np.all(arrived[:, :8] >= 0)  # left out of every frame
        assert main(["play", str(show), "--port", vb.port, "-q", "--strict"]) == 1
        assert "error: servo 9 (string i) did not answer" in capsys.readouterr().err


@pytest.mark.realtime
def test_a_port_that_disappears_ends_the_show_with_status_1(tmp_path):
    show = write_show(tmp_path, 5.0, audio=False)
    vb = VirtualBus(IDS).start()
    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "play", str(show), "--port", vb.port, "-q"],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )
    try:
        wait_for_packets(vb, proc, 100)
        vb.close()
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 1, err
    assert f"animatronic: error: port {vb.port} went away" in err
    assert "Traceback" not in err


def test_a_port_that_does_not_exist(tmp_path, capsys):
    show = write_show(tmp_path, 0.4, audio=False)
    # Bad input, not a fault during the show: exit 2, one line naming the option.
    assert main(["play", str(show), "--port", str(tmp_path / "ttyUSB7")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("animatronic: error: --port: serial port") and "ttyUSB7 not found" in err[-1]
    assert not any("Traceback" in line for line in err)


def test_an_unknown_audio_device_is_a_usage_error(tmp_path, capsys):
    show = write_show(tmp_path, 0.4)
    assert main(["play", str(show), "--port", "sim", "--audio-device", "no such card"]) == 2
    assert "no audio device matches 'no such card'" in capsys.readouterr().err


# -- the port sim and the servos group -----------------------------------------------------------


@pytest.mark.realtime
def test_play_on_the_default_sim_port(tmp_path, capsys):
    show = write_show(tmp_path, 0.5)
    assert main(["play", str(show), "-q"]) == 0  # bus.port defaults to "sim"
    err = capsys.readouterr().err
    sent, total, skipped = sent_counts(err)
    assert "virtual Dynamixel bus on /dev/pts/" in err and total == 51 and sent + skipped == 51


@pytest.mark.realtime
def test_servos_scan_on_sim(capsys):
    assert main(["servos", "scan", "--port", "sim"]) == 0
    out = capsys.readouterr().out
    assert "9 servos" in out
    assert out.count("XL330-M288") == 9


def test_servos_scan_missing_port(tmp_path, capsys):
    assert main(["servos", "scan", "--port", str(tmp_path / "nope")]) == 2  # a port that is not there is bad input
    assert "not found" in capsys.readouterr().err


@pytest.mark.realtime
def test_servos_sim_serves_a_bus_until_interrupted():
    from dynamixel_sdk import COMM_SUCCESS

    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "servos", "sim", "--ids", "1-3", "--model", "XM430-W350", "--once"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("virtual Dynamixel bus on /dev/pts/")
        path = line.split()[4].rstrip(":")
        port, ph = sdk_port(path)
        assert ph.ping(port, 3)[:2] == (1020, COMM_SUCCESS)
        port.closePort()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err  # Ctrl-C: how it is meant to end


@pytest.mark.realtime
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_servos_sim_stopped_by_a_signal_says_so(sig):
    proc = subprocess.Popen([sys.executable, "-m", "animatronic", "servos", "sim", "--ids", "1", "--once"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith("virtual Dynamixel bus on /dev/pts/")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, err  # was 0 on SIGTERM, as if it had ended normally
    assert err.strip() == f"animatronic: stopped by {sig.name}"
