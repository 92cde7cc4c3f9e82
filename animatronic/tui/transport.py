"""Play/pause/seek for the editor, behind one small interface.

The playhead must follow the clock the listener hears, not a count of timer ticks:
:class:`~animatronic.tui.live.PlaybackTransport` plays the show through
``animatronic.playback`` (the audio device's clock, live servos with ``--port``);
:class:`ClockTransport` is the monotonic clock, for when the audio cannot be played. The
UI only calls :meth:`Transport.position` when it paints.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["Transport", "ClockTransport"]


@runtime_checkable
class Transport(Protocol):
    """What the editor needs from a player."""

    duration: float
    #: One line for the status bar ("audio: ALSA 44100 Hz", "no audio: clock").
    description: str

    @property
    def playing(self) -> bool: ...

    def position(self) -> float:
        """The time (s) the listener hears now."""
        ...

    def play(self) -> None: ...

    def pause(self) -> None: ...

    def seek(self, t: float) -> None: ...

    def close(self) -> None: ...


class ClockTransport:
    """A transport without sound: position = start + elapsed monotonic time."""

    def __init__(self, duration: float, *, clock: Callable[[], float] = time.monotonic, description: str = "no audio: clock") -> None:
        self.duration = float(duration)
        self.description = description
        self._clock = clock
        self._pos = 0.0
        self._t0: float | None = None

    @property
    def playing(self) -> bool:
        if self._t0 is not None and self.position() >= self.duration:
            self._pos, self._t0 = self.duration, None
        return self._t0 is not None

    def position(self) -> float:
        if self._t0 is None:
            return self._pos
        return min(self._pos + self._clock() - self._t0, self.duration)

    def play(self) -> None:
        if self._t0 is None:
            if self._pos >= self.duration:
                self._pos = 0.0
            self._t0 = self._clock()

    def pause(self) -> None:
        if self._t0 is not None:
            self._pos = self.position()
            self._t0 = None

    def seek(self, t: float) -> None:
        self._pos = min(max(float(t), 0.0), self.duration)
        if self._t0 is not None:
            self._t0 = self._clock()

    def close(self) -> None:
        self.pause()
