"""Clocks that say which moment of the show the listener hears now.

Every clock maps the monotonic seconds of a :class:`Timer` (``time.monotonic()`` unless
a test or a simulation injects a :class:`FakeTimer`) to show time (seconds on the audio's
timeline) by an offset, ``position(now) = now + offset``, and back, ``when(t) = t -
offset``. The sending thread asks :meth:`when` for the monotonic deadline of each frame,
so it never accumulates rounding from counting periods.

:class:`AudioClock` takes its offset from the audio device's callbacks: a callback that
asks for the samples from ``n`` on at monotonic time ``tc`` says those samples will be
heard about ``latency`` later. A callback can run late (the OS scheduled its thread late)
but never early, so the best estimate is the *largest* offset seen (the least-delayed
callback); it is let down slowly (``decay_ppm``) so a device whose crystal runs a little
slow is still followed, and a fast one is followed at once.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from typing import Protocol

__all__ = ["Timer", "MonotonicTimer", "MONOTONIC", "FakeTimer", "Clock", "WallClock", "AudioClock"]


class Timer(Protocol):
    """Where the player gets "now" and how it waits: the real monotonic clock, or a fake."""

    def now(self) -> float:
        """Monotonic seconds."""

    def sleep_until(self, deadline: float, *, spin: float = 0.001, stop: threading.Event | None = None) -> bool:
        """Return at ``deadline`` (or just after); ``False`` if ``stop`` was set first."""


class MonotonicTimer:
    """``time.monotonic()``; waits sleep, then spin the last ``spin`` seconds."""

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def sleep_until(deadline: float, *, spin: float = 0.001, stop: threading.Event | None = None) -> bool:
        from animatronic.playback.sender import wait_until

        return wait_until(deadline, spin=spin, stop=stop)


#: The real clock (the default everywhere).
MONOTONIC = MonotonicTimer()


class FakeTimer:
    """Simulated time for tests and simulations: waiting moves time forward at once.

    Callbacks scheduled with :meth:`at` / :meth:`after` run, in time order, when a wait
    passes their moment (with :attr:`t` set to it), so "the servo drops off the bus at
    0.8 s" or "the master's packet arrives at 2.1 s" happen at exactly that fake time,
    on the waiting thread. A callback may itself :meth:`advance` (a stall of the thread).
    Not thread-safe: one thread waits, everything else runs inside its callbacks.
    """

    def __init__(self, start: float = 1000.0) -> None:
        self.t = float(start)
        self._events: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()

    def now(self) -> float:
        return self.t

    def at(self, t: float, fn: Callable[[], None]) -> None:
        """Run ``fn()`` when time reaches ``t``."""
        heapq.heappush(self._events, (float(t), next(self._seq), fn))

    def after(self, dt: float, fn: Callable[[], None]) -> None:
        self.at(self.t + dt, fn)

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass (running what falls due)."""
        self.sleep_until(self.t + dt)

    def sleep_until(self, deadline: float, *, spin: float = 0.0, stop: threading.Event | None = None) -> bool:
        while self._events and self._events[0][0] <= deadline:
            if stop is not None and stop.is_set():
                return False
            t, _, fn = heapq.heappop(self._events)
            self.t = max(self.t, t)
            fn()
        if stop is not None and stop.is_set() and deadline > self.t:
            return False
        self.t = max(self.t, deadline)
        return True


class Clock(Protocol):
    def position(self, now: float | None = None) -> float | None:
        """Show time heard at monotonic ``now`` (default: now); ``None`` before it runs."""

    def when(self, t: float) -> float | None:
        """Monotonic time at which show time ``t`` is heard; ``None`` before it runs."""


class _OffsetClock:
    """``position(now) = now + offset``; ``offset`` is ``None`` until the clock runs.

    The offset is one float, replaced whole, so readers on other threads need no lock.
    """

    offset: float | None = None
    timer: Timer = MONOTONIC

    def position(self, now: float | None = None) -> float | None:
        off = self.offset
        if off is None:
            return None
        return (self.timer.now() if now is None else now) + off

    def when(self, t: float) -> float | None:
        off = self.offset
        return None if off is None else t - off


class WallClock(_OffsetClock):
    """Show time from the system's monotonic clock (``--no-audio``), or a :class:`Timer`'s."""

    def __init__(self, timer: Timer = MONOTONIC) -> None:
        self.offset = None
        self.timer = timer

    def start(self, at: float = 0.0, now: float | None = None) -> None:
        self.offset = at - (self.timer.now() if now is None else now)

    def stop(self) -> None:
        self.offset = None


class AudioClock(_OffsetClock):
    """Show time from an audio device's callbacks (see the module docstring).

    Parameters
    ----------
    samplerate : int
    latency : float
        Seconds from a callback to when its first sample is heard (buffered periods plus
        the device's own latency).
    decay_ppm : float
        How fast the estimate may fall behind the best callback seen, in parts per million
        (the largest clock-rate error between sound card and system tolerated).
    warmup : int
        Callbacks before the clock answers: a device asks for its whole buffer at once
        when it starts, and only the last of those first requests has the steady-state
        latency (earlier ones would put every deadline ``latency`` too late).
    log : list, optional
        If given, every callback appends ``(monotonic time, frames before it)`` (the
        benchmark's ground truth).
    """

    def __init__(
        self, samplerate: int, latency: float, *, decay_ppm: float = 200.0, warmup: int = 1, log: list | None = None
    ) -> None:
        self.samplerate = samplerate
        self.latency = latency
        self.decay = decay_ppm * 1e-6
        self.log = log
        self.warmup = max(1, warmup)
        self.offset: float | None = None
        self._estimate: float | None = None
        self._count = 0
        self._at = 0.0
        self._last = 0.0

    def start(self, at: float) -> None:
        """Forget the old estimate; the next callback delivers show time ``at``."""
        self._at = at
        self.offset = self._estimate = None
        self._count = 0

    def stop(self) -> None:
        self.offset = self._estimate = None

    def callback(self, frames_before: int, now: float) -> None:
        """Called from the audio thread when the device asks for samples from
        ``frames_before`` (counted from :meth:`start`) on."""
        o = self._at + frames_before / self.samplerate - self.latency - now
        prev = self._estimate
        if prev is None:
            est = o
        else:
            decayed = prev - self.decay * (now - self._last)
            est = o if o > decayed else decayed
        self._estimate = est
        self._count += 1
        if self._count >= self.warmup:
            self.offset = est  # readers see one float, swapped whole
        self._last = now
        if self.log is not None:
            self.log.append((now, frames_before))
