"""Textual's terminal driver, made to outlive a terminal that hangs up.

Textual writes the screen from a thread of its own through a queue of 30 writes. When the
terminal goes (tmux killed, the SSH session lost), the next write fails with EIO and ends
that thread; the queue then fills and the app's loop blocks for good on it, so that the
SIGHUP handler's request to leave never runs (an editor outlived its tmux for 1.5 h, its
input thread spinning on the dead terminal at 44 % CPU). A failed write is dropped
instead: the loop goes on and leaves as asked.
"""

from __future__ import annotations

import sys
from typing import Any

from textual.driver import Driver

from animatronic.fileio import HangupSafe

__all__ = ["sturdy_driver"]


def sturdy_driver(driver: type[Driver]) -> type[Driver]:
    """The driver an app would use, with its output made to survive a hang-up (Textual's
    Linux driver; any other is given back as it is)."""
    if sys.platform == "win32":
        return driver
    from textual.drivers.linux_driver import LinuxDriver

    if driver is not LinuxDriver:
        return driver

    class SturdyLinuxDriver(LinuxDriver):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self._file = HangupSafe(self._file)  # type: ignore[assignment]

    return SturdyLinuxDriver
