"""One clock for several players: ``play A.show B.show`` (a figure per show, one clock).

Each :class:`~animatronic.playback.player.Player` starts its source after easing its own
servos into their first frame and stops it at its end. :class:`SharedSource` lets ``n``
players share one source: the real start waits until every player has asked (so no figure
starts its show while another is still easing in), the real stop until every player is done
(a shorter show does not stop the clock under a longer one).
"""

from __future__ import annotations

import threading

__all__ = ["SharedSource"]


class SharedSource:
    """``n`` players on one source (see the module docstring); reads go straight through."""

    def __init__(self, source, n: int) -> None:
        self.source = source
        self.n = int(n)
        self._started: set[int] = set()
        self._stopped: set[int] = set()
        self._preroll = 0.0
        self._at = 0.0
        self._running = False
        self._lock = threading.Lock()

    def __getattr__(self, name: str):  # samples, samplerate, epoch ... of the source
        return getattr(self.source, name)

    def start(self, at: float = 0.0, *, preroll: float = 0.0) -> None:
        with self._lock:
            self._started.add(threading.get_ident())
            self._preroll = max(self._preroll, preroll)
            self._at = at
            self._maybe_start()

    def _maybe_start(self) -> None:
        if not self._running and self._started and len(self._started | self._stopped) >= self.n:
            self._running = True
            self.source.start(self._at, preroll=self._preroll)

    def stop(self) -> None:
        with self._lock:
            self._stopped.add(threading.get_ident())
            self._maybe_start()  # a player that had nothing to play must not hold the others
            if len(self._stopped) >= self.n:
                self.source.stop()

    def when(self, t: float) -> float | None:
        return self.source.when(t)

    def position(self, now: float | None = None) -> float:
        return self.source.position(now)
