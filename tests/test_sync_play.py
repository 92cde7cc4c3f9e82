"""``play --sync master|remote`` end to end on loopback: a master and two remotes, each a
``play`` process on its own virtual bus; frames compared where they land. Short and
tolerant of load (the 60 s figures, ≤ 2 ms p99, come from bench/sync.py)."""

from __future__ import annotations

import csv
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.servo.sim import VirtualBus
from animatronic.sync.measure import agreement, frame_arrivals
from playhelp import IDS, REST, render_ticks, write_show

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def play(show, port, log, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "animatronic", "play", str(show), "--port", port, "--no-audio", "-q", "--log", str(log), *extra],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )


def frames_on(vb) -> int:
    """Goal Position frames the virtual bus has received (not set-up packets, whose number
    depends on the bus code)."""
    return len(vb.goal_frames(IDS)[0])


def frames_of(log: Path) -> np.ndarray:
    with open(log) as fh:
        return np.array([int(r["frame"]) for r in csv.DictReader(fh)], int)


def remote_args(port: int, timeout: float = 2.0) -> list[str]:
    return ["--sync", "remote", "--sync-port", str(port), "--sync-bind", "127.0.0.1", "--sync-name", "t.fseq",
            "--sync-timeout", str(timeout)]


def wait_for(pred, timeout: float, what: str) -> None:
    """Wait until ``pred()``; fail the test if it does not come in ``timeout`` s. Never go
    on regardless: a step taken before its condition holds (a master killed before it sent a
    packet, a relay opened before the master's show began) tests something else."""
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.05)


def show_frame_on(vb, ticks: np.ndarray) -> int:
    """The newest show frame (index into ``ticks``) the virtual bus has received, ``-1``
    before the show: the rows after the ease-in's last frame (the first show frame's pose)
    looked up among the show's frames. Where a player is in its show, read off the bus."""
    _, g = vb.goal_frames(IDS)
    first = np.flatnonzero(np.all(g == ticks[0], axis=1))
    if not len(first):
        return -1
    index = {row.tobytes(): k for k, row in reversed(list(enumerate(ticks)))}
    return max(index.get(row.tobytes(), -1) for row in g[first[0]:])


RELAY = r"""
import os, signal, socket, sys
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))  # a network does not wait behind the CPU hog
except OSError:
    pass
on = []
signal.signal(signal.SIGUSR1, lambda *a: on.append(1))
rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
rx.bind(("127.0.0.1", 0))
print(rx.getsockname()[1], flush=True)
to = ("127.0.0.1", int(sys.argv[1]))
while True:
    try:
        data = rx.recv(4096)
    except InterruptedError:
        continue
    if on:
        rx.sendto(data, to)
"""


class LateRelay:
    """Forwards the master's packets to a remote only from :meth:`open` on: the remote is
    set up and waiting, and hears the master for the first time mid-show (as a remote started
    late does), however long a loaded machine takes to start a process. A process of its own
    at real-time priority, so that it forwards at once on a busy machine."""

    def __init__(self, to_port: int) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", RELAY, str(to_port)], stdout=subprocess.PIPE, text=True)
        self.port = int(self.proc.stdout.readline())

    def open(self) -> None:
        self.proc.send_signal(signal.SIGUSR1)

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait()


@pytest.mark.realtime
def test_two_remotes_follow_the_master_one_joining_late(tmp_path):
    show = write_show(tmp_path, 6.0, audio=False)
    ticks = render_ticks(show, tmp_path)
    ports = [free_port(), free_port()]
    relay = LateRelay(ports[1])
    logs = [tmp_path / f"l{i}.csv" for i in range(3)]
    procs = []
    with VirtualBus(IDS) as b0, VirtualBus(IDS) as b1, VirtualBus(IDS) as b2:
        try:
            procs.append(play(show, b1.port, logs[1], *remote_args(ports[0])))
            procs.append(play(show, b2.port, logs[2], *remote_args(ports[1])))
            wait_for(lambda: frames_on(b1) > 0 and frames_on(b2) > 0, 120, "both remotes set up, waiting")
            procs.insert(0, play(show, b0.port, logs[0], "--sync", "master", "--sync-to",
                                 f"127.0.0.1:{ports[0]}", f"127.0.0.1:{relay.port}"))
            # Where the master is in its show, not how long it has been: a loaded machine can
            # take a minute to start it (then a fixed count of frames, ease-in included, and a
            # sleep opened the relay before its show began: remote 2 "joined" at frame 35).
            wait_for(lambda: show_frame_on(b0, ticks) >= 150, 120, "the master 1.5 s into its show")
            relay.open()  # remote 2 hears the master from here on: ≥ 1.5 s late
            errs = [p.communicate(timeout=90)[1] for p in procs]
        finally:
            for p in procs:
                p.kill()
            relay.close()
        recs = [b.goal_frames(IDS) for b in (b0, b1, b2)]
    assert [p.returncode for p in procs] == [0, 0, 0], errs
    assert "MultiSync master of 't.fseq' to 127.0.0.1:" in errs[0]
    arr = [frame_arrivals(t, g, ticks, frames_of(lg)) for (t, g), lg in zip(recs, logs)]
    a1, a2 = agreement(arr[0], arr[1]), agreement(arr[0], arr[2])
    # The remotes follow the master's clock: a remote on its own clock would be off by its
    # start-up time (hundreds of ms). The median, not the p99: the tail is the scheduler's
    # (p99 57 ms once beside three other copies of the suite, load 13) — bench/sync.py
    # measures the tail (p99 ≈ 1.2 ms at load 9).
    assert a1["frames"] >= 500 and a1["p50"] < 10.0, a1
    joined = int(np.flatnonzero(~np.isnan(arr[2]))[0])
    assert 100 < joined < 550 and "joined the running clock at" in errs[2]
    assert a2["frames"] >= 0.8 * (601 - joined) and a2["p50"] < 10.0, a2
    assert "offset to the master: mean" in errs[1] and "sync: the master stopped" in errs[1]
    for (_, g) in recs:
        assert np.array_equal(g[-1], REST)


@pytest.mark.realtime
def test_a_remote_ends_at_rest_when_the_master_is_killed(tmp_path):
    show = write_show(tmp_path, 8.0, audio=False)
    ticks = render_ticks(show, tmp_path)
    port = free_port()
    with VirtualBus(IDS) as b0, VirtualBus(IDS) as b1:
        r = play(show, b1.port, tmp_path / "r.csv", *remote_args(port, timeout=1.0))
        m = None
        try:
            wait_for(lambda: frames_on(b1) > 0, 120, "the remote set up, waiting")
            m = play(show, b0.port, tmp_path / "m.csv", "--sync", "master", "--sync-to", f"127.0.0.1:{port}")
            # Killed once the remote follows it (killed before its first packet, the master
            # leaves a remote that never heard of a show waiting for one, as it should).
            wait_for(lambda: show_frame_on(b0, ticks) >= 150 and show_frame_on(b1, ticks) >= 100, 120,
                     "the master 1.5 s into its show and the remote following")
            m.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            _, err = r.communicate(timeout=30)
        finally:
            r.kill()
            if m is not None:
                m.kill()
        t, g = b1.goal_frames(IDS)
    assert r.returncode == 0, err
    assert "sync: nothing from the master for 1 s" in err and "the clock stopped before the end" in err
    at_rest = np.flatnonzero(np.all(g == REST, axis=1))
    assert len(at_rest) and at_rest[-1] == len(g) - 1
    assert t[-1] - killed < 1.0 + 0.5 + 3.0  # the timeout, the ease to rest, and slack for a loaded machine
    assert frames_of(tmp_path / "r.csv")[-1] < 700  # it did not play the 8 s show to its end


def test_sync_options_that_are_wrong_exit_2(tmp_path, capsys):
    show = write_show(tmp_path, 0.5, audio=False)
    assert main(["play", str(show), "--sync", "master", "--sync-to", "no-such-host.invalid"]) == 2
    err = capsys.readouterr().err
    assert "--sync-to: 'no-such-host.invalid' does not resolve" in err and "Traceback" not in err
    assert main(["play", str(show), "--sync", "master", "--sync-to", "127.0.0.1:99999"]) == 2
    assert "--sync-to: '127.0.0.1:99999': the port must be 1..65535" in capsys.readouterr().err
    assert main(["play", str(show), "--sync-to", "127.0.0.1"]) == 2
    assert "needs --sync master or remote" in capsys.readouterr().err


@pytest.mark.realtime
def test_several_figures_in_one_process_share_one_clock(tmp_path, capsys):
    with VirtualBus(IDS) as b1, VirtualBus(IDS) as b2:
        a = write_show(tmp_path, 1.0, audio=False, name="a.show", extra=f'[bus]\nport = "{b1.port}"\n')
        b = write_show(tmp_path, 0.6, audio=False, name="b.show", extra=f'[bus]\nport = "{b2.port}"\n')
        assert main(["play", str(a), str(b), "-q"]) == 0
        err = capsys.readouterr().err
        recs = [vb.goal_frames(IDS) for vb in (b1, b2)]
        ticks = [render_ticks(p, tmp_path) for p in (a, b)]
    assert "playing 2 figures on one clock" in err
    assert "a.show: frames sent:" in err and "b.show: frames sent:" in err
    # The same show time lands at the same moment on both buses (one clock, not two): the
    # first frames from 0.3 s on that both buses received (a frame skipped under load is passed over).

    def arrival(t, g, row):
        hit = np.flatnonzero(np.all(g == row, axis=1))
        return t[hit[0]] if len(hit) else None

    pairs = [(arrival(*recs[0], ticks[0][k]), arrival(*recs[1], ticks[1][k])) for k in range(30, 50)]
    both = [(x, y) for x, y in pairs if x is not None and y is not None]
    assert len(both) >= 5
    assert np.median([abs(y - x) for x, y in both]) < 0.01
    for (_, g) in recs:
        assert np.array_equal(g[-1], REST)
