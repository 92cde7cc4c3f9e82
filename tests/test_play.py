"""Playing shows on the virtual Dynamixel bus: frames, rest pose, signals, faults.

Every test runs the real path: the play command (or the Player it uses) → dynamixel-sdk
→ a pseudo-terminal → the virtual bus in its own process, which records each frame.
"""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from animatronic.cli import main
from animatronic.servo.sim import VirtualBus

ROOT = Path(__file__).resolve().parent.parent
IDS = list(range(1, 10))


def write_show(folder: Path, seconds: float = 1.2, *, name: str = "t.show", audio: bool = True, extra: str = "") -> Path:
    """A keyframe show on every control with a synthetic tone (no speech analysis needed)."""
    if audio:
        sr = 16_000
        t = np.arange(int(seconds * sr)) / sr
        sf.write(folder / "tone.wav", (0.2 * np.sin(2 * np.pi * 330 * t)).astype(np.float32), sr)
    audio_table = '[audio]\npath = "tone.wav"\n' if audio else f"duration = {seconds}\n"
    s = seconds
    text = f"""
    format = "animatronic-show/1"
    rig = "head"
    rate = 100
    {audio_table}
    [channels.e]
    id = 5
    zero = 1000
    direction = -1
    min = 500
    max = 3500

    [[tracks]]
    name = "jaw"
    control = "jaw"
    keys = [[0.0, 0.0, "linear"], [{s * 0.3:.3f}, 1.0, "linear"], [{s * 0.6:.3f}, 0.2, "smooth"], [{s:.3f}, 0.7, "smooth"]]

    [[tracks]]
    name = "nod"
    control = "nod"
    keys = [[0.0, 0.0, "smooth"], [{s * 0.5:.3f}, 0.6, "smooth"], [{s:.3f}, -0.4, "smooth"]]

    [[tracks]]
    name = "turn"
    control = "turn"
    keys = [[0.0, 0.1, "smooth"], [{s:.3f}, -0.3, "smooth"]]
    {extra}
    """
    p = folder / name
    p.write_text(textwrap.dedent(text).lstrip())
    return p


def render_ticks(show: Path, tmp: Path) -> np.ndarray:
    out = tmp / "ticks.csv"
    assert main(["render", str(show), "-o", str(out), "--units", "ticks", "-q"]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_s", *"abcdefghi"]
    return np.array([[int(x) for x in r[1:]] for r in rows[1:]])


def find_block(arrived: np.ndarray, block: np.ndarray) -> int:
    """Index where ``block`` appears as consecutive rows of ``arrived`` (-1: nowhere)."""
    n = len(block)
    for i in range(len(arrived) - n + 1):
        if np.array_equal(arrived[i : i + n], block):
            return i
    return -1


REST = np.array([2048, 2048, 2048, 2048, 1000, 2048, 2048, 2048, 2048])


@pytest.fixture
def vb():
    with VirtualBus(IDS, positions={i: int(REST[i - 1]) for i in IDS}) as bus:
        yield bus


# -- the main job ---------------------------------------------------------------------------


def test_every_frame_arrives_with_the_rendered_goal_positions(vb, tmp_path, capsys):
    show = write_show(tmp_path)
    ticks = render_ticks(show, tmp_path)
    log = tmp_path / "sent.csv"
    assert main(["play", str(show), "--port", vb.port, "--audio-device", "null", "--log", str(log), "-q"]) == 0
    err = capsys.readouterr().err
    assert f"frames sent: {len(ticks)} of {len(ticks)}, late:" in err
    assert "errors: none" in err and "Traceback" not in err

    t, arrived = vb.goal_frames(IDS)
    start = find_block(arrived, ticks)
    assert start >= 0, "the show's frames did not arrive in order with the rendered ticks"
    assert np.all(np.diff(t) >= 0)
    # Before: an ease from the rest pose; after: an ease back, ending exactly at rest.
    assert np.array_equal(arrived[-1], REST)
    assert len(arrived) > start + len(ticks)
    # The log has every frame sent, with its values, in show order.
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(ticks)
    assert [int(r["frame"]) for r in rows] == list(range(len(ticks)))
    assert np.array_equal(np.array([[int(r[s]) for s in "abcdefghi"] for r in rows]), ticks)
    assert all(float(r["sent_s"]) >= float(r["due_s"]) - 0.0005 for r in rows)  # never early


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


def test_torque_off_at_end(vb, tmp_path):
    show = write_show(tmp_path, 0.4)
    assert main(["play", str(show), "--port", vb.port, "--no-audio", "-q", "--torque-off-at-end"]) == 0
    assert all(vb.get(i, "torque_enable") == 0 for i in IDS)


def test_start_and_end_play_only_that_span(vb, tmp_path, capsys):
    show = write_show(tmp_path, 1.2)
    ticks = render_ticks(show, tmp_path)
    assert main(["play", str(show), "--port", vb.port, "--audio", "null", "--start", "0.5", "--end", "0.9", "-q"]) == 0
    err = capsys.readouterr().err
    assert "frames sent: 41 of 41" in err, err
    _, arrived = vb.goal_frames(IDS)
    span = ticks[50:91]
    start = find_block(arrived, span)
    assert start >= 0
    # Nothing of the show outside the span was sent (ease frames lie between poses).
    assert find_block(arrived, ticks[49:51]) == -1 and find_block(arrived, ticks[90:92]) == -1


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_sends_the_servos_to_rest(vb, tmp_path, sig, status):
    show = write_show(tmp_path, 6.0)
    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "play", str(show), "--port", vb.port, "--audio", "null", "-q"],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 20
        while vb.count() < 150 and time.monotonic() < deadline:  # well into the show
            time.sleep(0.05)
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


def _player(show_path: Path, vb: VirtualBus, **kw):
    from animatronic.pipeline import render_show
    from animatronic.playback.audio import Transport
    from animatronic.playback.player import Player, bus_frames
    from animatronic.servo.dynamixel import DynamixelBus
    from animatronic.show import load_show

    show, rig = load_show(show_path)
    frames = render_show(show, rig).frames
    bus = DynamixelBus(vb.port)
    bus.open()
    fr = bus_frames(show, rig, frames, bus.units)
    missing = bus.configure(fr.servos, speeds=fr.speeds, watchdog_ms=1000)
    return Player(Transport(None, device=None), bus, fr, **kw), bus, fr, missing


def test_a_servo_removed_mid_show_is_reported_once_and_the_others_go_on(vb, tmp_path):
    show = write_show(tmp_path, 1.5, audio=False)
    player, bus, fr, _ = _player(show, vb)
    before = vb.count()
    player.start()
    time.sleep(0.8)
    vb.remove(5)
    assert player.wait(20)
    bus.close()
    res = player.result
    assert res.fault is None
    assert res.events == ["servo 5 (string e) stopped answering; the show goes on without its read-back"]
    assert res.errors[5].timeouts >= 3 and res.errors[5].missing_since is not None
    assert all(res.errors[i].total == 0 for i in IDS if i != 5)
    assert res.frames_sent == len(fr.t)
    _, arrived = vb.goal_frames(IDS, before)
    assert find_block(arrived, fr.values) >= 0  # the others got every frame
    assert "errors: servo 5 (string e): " in "\n".join(res.report_lines(bus))


def test_corrupt_status_packets_are_counted_not_fatal(vb, tmp_path):
    show = write_show(tmp_path, 1.0, audio=False)
    player, bus, fr, _ = _player(show, vb)
    vb.corrupt(4)
    player.start()
    assert player.wait(20)
    bus.close()
    res = player.result
    assert res.fault is None and res.frames_sent == len(fr.t)
    assert bus.corrupt_packets > 0
    assert sum(e.corrupt for e in res.errors.values()) == bus.corrupt_packets
    assert res.events == []  # a corrupt reply is still an answer


def test_ease_in_from_a_far_pose_respects_half_the_speed_limit(tmp_path):
    far = {i: int(REST[i - 1]) + 600 for i in IDS}
    with VirtualBus(IDS, positions=far) as vb:
        show = write_show(tmp_path, 0.5, audio=False)
        player, bus, fr, _ = _player(show, vb)
        before = vb.count()
        player.start()
        assert player.wait(20)
        bus.close()
        _, arrived = vb.goal_frames(IDS, before)
    res = player.result
    ease = arrived[: res.sends_before_show]
    assert len(ease) >= 2
    assert np.abs(ease[0] - np.array([far[i] for i in IDS])).max() < 60  # starts near where they were
    assert np.array_equal(ease[-1], fr.values[0])  # ends on the first frame
    step = np.abs(np.diff(np.vstack([[far[i] for i in IDS], ease]), axis=0)).max(axis=0)
    limit = 0.5 * fr.speeds / fr.rate * 1.5 + 1  # smoothstep peaks at 1.5 × the mean speed
    assert np.all(step <= limit)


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


def test_a_port_that_disappears_ends_the_show_with_status_1(tmp_path):
    show = write_show(tmp_path, 5.0, audio=False)
    vb = VirtualBus(IDS).start()
    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "play", str(show), "--port", vb.port, "-q"],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 20
        while vb.count() < 100 and time.monotonic() < deadline:
            time.sleep(0.05)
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


def test_an_unknown_audio_device_is_a_usage_error(vb, tmp_path, capsys):
    show = write_show(tmp_path, 0.4)
    assert main(["play", str(show), "--port", vb.port, "--audio-device", "no such card"]) == 2
    assert "no audio device matches 'no such card'" in capsys.readouterr().err


# -- the port sim and the servos group -----------------------------------------------------------


def test_play_on_the_default_sim_port(tmp_path, capsys):
    show = write_show(tmp_path, 0.5)
    assert main(["play", str(show), "-q"]) == 0  # bus.port defaults to "sim"
    err = capsys.readouterr().err
    assert "virtual Dynamixel bus on /dev/pts/" in err and "frames sent: 51 of 51" in err


def test_servos_scan_on_sim(capsys):
    assert main(["servos", "scan", "--port", "sim"]) == 0
    out = capsys.readouterr().out
    assert "9 servos" in out
    assert out.count("XL330-M288") == 9


def test_servos_scan_missing_port(tmp_path, capsys):
    assert main(["servos", "scan", "--port", str(tmp_path / "nope")]) == 2  # a port that is not there is bad input
    assert "not found" in capsys.readouterr().err


def test_servos_sim_serves_a_bus_until_interrupted():
    from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", "servos", "sim", "--ids", "1-3", "--model", "XM430-W350", "--once"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("virtual Dynamixel bus on /dev/pts/")
        path = line.split()[4].rstrip(":")
        port = PortHandler(path)
        port.openPort()
        assert PacketHandler(2.0).ping(port, 3)[:2] == (1020, COMM_SUCCESS)
        port.closePort()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err


def test_rest_at_end_false_holds_the_pose_on_stop(vb, tmp_path):
    show = write_show(tmp_path, 3.0, audio=False)
    player, bus, fr, _ = _player(show, vb, rest_at_end=False)
    before = vb.count()
    player.start(at=0.5)
    time.sleep(0.8)
    player.stop()
    assert player.wait(5)
    bus.close()
    res = player.result
    assert res.stopped and not res.rested and res.fault is None
    _, arrived = vb.goal_frames(IDS, before)
    k, _, _ = res.log.view()
    assert np.array_equal(arrived[-1], fr.values[k[-1]])  # holds the last frame sent
    assert not np.array_equal(arrived[-1], REST)
