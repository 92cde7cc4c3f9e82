"""Timing for the sending thread: hybrid sleep/spin, thread priority, the send log.

The sending thread sleeps (releasing the GIL) until shortly before a frame is due, then
spins on the monotonic clock, yielding the GIL on every turn (``time.sleep(0)``), so a
frame leaves within microseconds of its deadline without burning a core between frames.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["wait_until", "try_realtime", "SendLog", "interval_errors", "summary_ms"]


def wait_until(deadline: float, *, spin: float = 0.001, stop: threading.Event | None = None) -> bool:
    """Return at monotonic time ``deadline`` (or just after); ``False`` if ``stop`` was set.

    Sleeps until ``spin`` seconds before the deadline, then spins.
    """
    while True:
        rem = deadline - time.monotonic()
        if rem <= 0:
            return True
        if stop is not None and stop.is_set():
            return False
        if rem > spin:
            time.sleep(min(rem - spin, 0.05))
        else:
            time.sleep(0)  # yield the GIL, come straight back


def try_realtime(priority: int = 10) -> bool:
    """Give the calling thread real-time (SCHED_FIFO) priority if the OS lets us.

    Needs CAP_SYS_NICE (root, or ``ulimit -r`` raised); otherwise nothing changes.
    """
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (PermissionError, OSError):
        return False


@dataclass
class SendLog:
    """Every frame sent, in preallocated arrays (the sending thread only writes numbers).

    Attributes
    ----------
    frame : np.ndarray of int64, shape=(n,)
        Index into the show's frames.
    deadline : np.ndarray, shape=(n,)
        Monotonic time the frame was due (its sound's time minus the lead).
    sent : np.ndarray, shape=(n,)
        Monotonic time the write returned.
    """

    frame: np.ndarray
    deadline: np.ndarray
    sent: np.ndarray
    n: int = 0

    @classmethod
    def empty(cls, capacity: int) -> "SendLog":
        return cls(np.zeros(capacity, np.int64), np.zeros(capacity), np.zeros(capacity))

    def add(self, frame: int, deadline: float, sent: float) -> None:
        i = self.n
        if i == len(self.frame):
            self._grow()
        self.frame[i] = frame
        self.deadline[i] = deadline
        self.sent[i] = sent
        self.n = i + 1

    def _grow(self) -> None:
        cap = max(16, 2 * len(self.frame))
        for name in ("frame", "deadline", "sent"):
            a = getattr(self, name)
            b = np.zeros(cap, a.dtype)
            b[: len(a)] = a
            setattr(self, name, b)

    def view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.frame[: self.n], self.deadline[: self.n], self.sent[: self.n]


def interval_errors(times: np.ndarray, frames: np.ndarray, period: float) -> np.ndarray:
    """|interval − period| between consecutive frames (pairs with skipped frames left out).

    Returns
    -------
    np.ndarray, shape=(m,)
        Seconds.
    """
    if len(times) < 2:
        return np.zeros(0)
    consecutive = np.diff(frames) == 1
    return np.abs(np.diff(times)[consecutive] - period)


def summary_ms(x: np.ndarray) -> dict[str, float]:
    """p50, p99, max and mean of ``x`` (seconds) in milliseconds (``nan`` when empty)."""
    if len(x) == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), "mean": float("nan")}
    p50, p99 = np.percentile(x, [50, 99])
    return {"p50": p50 * 1e3, "p99": p99 * 1e3, "max": float(np.max(x)) * 1e3, "mean": float(np.mean(x)) * 1e3}
