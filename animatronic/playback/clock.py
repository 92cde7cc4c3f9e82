"""Clocks that say which moment of the show the listener hears now.

Every clock maps ``time.monotonic()`` seconds to show time (seconds on the audio's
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

import time
from typing import Protocol

__all__ = ["Clock", "WallClock", "AudioClock"]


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

    def position(self, now: float | None = None) -> float | None:
        off = self.offset
        if off is None:
            return None
        return (time.monotonic() if now is None else now) + off

    def when(self, t: float) -> float | None:
        off = self.offset
        return None if off is None else t - off


class WallClock(_OffsetClock):
    """Show time from the system's monotonic clock (``--no-audio``)."""

    def __init__(self) -> None:
        self.offset = None

    def start(self, at: float = 0.0, now: float | None = None) -> None:
        self.offset = at - (time.monotonic() if now is None else now)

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
