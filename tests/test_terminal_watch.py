"""The terminal watch of the full-screen commands (edit, calibrate), on a real pseudo-terminal."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time

from conftest import _running

# A program that ends its watched block, then hangs in the interpreter's shutdown on a
# non-daemon thread, as Textual's input/output threads did when `q` raced tmux's end.
CHILD = r"""
import threading, sys
from animatronic.commands.common import TerminalGone
gone = TerminalGone()
gone.PERIOD, gone.GRACE = 0.05, 1.0
with gone.watch(lambda: None):
    pass
threading.Thread(target=threading.Event().wait).start()
print("ended the block", flush=True)
"""


def test_a_program_stuck_after_its_block_ends_when_the_terminal_goes() -> None:
    master, slave = pty.openpty()
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD], stdin=slave, stdout=slave, stderr=slave, start_new_session=True
    )
    os.close(slave)
    try:
        out = b""
        end = time.monotonic() + 60
        while b"ended the block" not in out and time.monotonic() < end:
            if select.select([master], [], [], 0.1)[0]:
                out += os.read(master, 1024)
        assert b"ended the block" in out, out
        time.sleep(0.5)
        assert child.poll() is None  # the terminal is there: stuck, but not ended by force
        os.close(master)  # the terminal goes (tmux killed)
        assert child.wait(timeout=60) == 129
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert not _running(child.pid)
