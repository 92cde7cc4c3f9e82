"""Shared fixtures: paths of the shipped examples and small shows written on the fly."""

from __future__ import annotations

import os
import signal
import textwrap
import time
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHOWS = ROOT / "shows"


def pytest_configure(config) -> None:
    """Signals that tests send to their subprocesses (Ctrl-C, a closed terminal) reach them.

    A suite started by ``nohup`` or as a shell's background job (``cmd &``) inherits SIGHUP
    or SIGINT *ignored*, and ignored signals stay ignored across exec: the commands under
    test then rightly keep playing (as ``nohup`` asks), and every signal test fails by
    timing out. Restore the defaults here so the children start as from a terminal.
    """
    if signal.getsignal(signal.SIGHUP) is signal.SIG_IGN:
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def write_show(tmp_path: Path):
    """Write a show file from TOML text (dedented) and return its path."""

    def write(text: str, name: str = "t.show") -> Path:
        p = tmp_path / name
        p.write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
        return p

    return write


@pytest.fixture
def simple_show(write_show) -> Path:
    return write_show(
        """
        format = "animatronic-show/1"
        title = "simple"
        rig = "head"
        rate = 100

        [channels.e]
        id = 5
        zero = 1000
        direction = -1
        spool_radius_mm = 10.0
        min = 0
        max = 4095

        [[tracks]]
        name = "jaw"
        control = "jaw"
        keys = [
          [0.0, 0.0, "linear"],
          [1.0, 1.0, "linear"],
          [2.0, 0.0, "linear"],
        ]
        """
    )


@pytest.fixture(autouse=True)
def _animatronic_cache(tmp_path_factory, monkeypatch):
    """Feature caches of the tests go to a temporary folder, never to ~/.cache."""
    monkeypatch.setenv("ANIMATRONIC_CACHE", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture
def motion_show(write_show):
    """Write a head show with seeded random keyframes on every gesture (talking jaw, nods,
    tilts, brow, turns) and return its path: ``motion_show(duration=6.0, seed=1, audio=None)``.
    """
    import numpy as np

    def make(duration: float = 6.0, seed: int = 1, audio: str | None = None, name: str = "motion.show") -> Path:
        rng = np.random.default_rng(seed)

        def keys(n: int, lo: float, hi: float) -> str:
            t = np.sort(rng.uniform(0, duration, n))
            t[0], t[-1] = 0.0, duration
            v = rng.uniform(lo, hi, n)
            return "[" + ", ".join(f'[{a:.3f}, {b:.3f}, "smooth"]' for a, b in zip(t, v)) + "]"

        per_s = max(int(duration), 1)
        tracks = [("jaw", 5 * per_s, 0.0, 1.0), ("nod", per_s, -0.6, 0.6), ("tilt", per_s, -0.6, 0.6),
                  ("brow", per_s, 0.0, 1.0), ("turn", per_s, -0.5, 0.5)]
        text = f'format = "animatronic-show/1"\nrig = "head"\nrate = 100\nduration = {duration}\n'
        if audio:
            text += f'\n[audio]\npath = "{audio}"\n'
        for ctrl, n, lo, hi in tracks:
            text += f'\n[[tracks]]\nname = "{ctrl}"\ncontrol = "{ctrl}"\nkeys = {keys(max(n, 2), lo, hi)}\n'
        return write_show(text, name)

    return make


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (an orphan whose parent, the
    container's init, may never reap it)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):
        return False


@pytest.fixture
def reap():
    """Register the process (a session and process-group leader) that a test started on a
    terminal: at the end of the test its whole group is killed. An editor whose tmux a test
    had killed once outlived the suite by 1.5 h at 44 % CPU. One that is still running 5 s
    after the test is a defect of its own, and warned about."""
    pids: list[int] = []
    yield pids.append
    end = time.monotonic() + 5.0
    while any(_running(p) for p in pids) and time.monotonic() < end:
        time.sleep(0.1)
    left = [p for p in pids if _running(p)]
    for pid in pids:
        try:
            os.killpg(pid, signal.SIGKILL)
        except OSError:  # gone, with its group
            pass
    if left:
        warnings.warn(f"killed process(es) {left} left running by the test", stacklevel=1)
