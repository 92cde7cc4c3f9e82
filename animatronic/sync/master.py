"""A MultiSync master: the clock the master plays on, announced to remotes.

:class:`MultiSyncMaster` wraps the player's source (the audio transport) and is itself the
source the player follows, so nothing in the player changes: when the clock starts it sends
Open and Start, then Sync packets at the rates FPP's own master does (a sequence Sync at
frame 0, every 4th frame to 32, then every 10th; a media Sync every half second), each
stamped with the show time heard at the moment it is sent; when the player stops the clock,
Stop. A thread of its own does the sending; it sleeps until the next packet is due.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from animatronic.playback.clock import MONOTONIC, Timer
from animatronic.sync.packets import MEDIA, OPEN, SEQ, START, STOP, SYNC, encode

__all__ = ["MultiSyncMaster"]


class MultiSyncMaster:
    """See the module docstring.

    Parameters
    ----------
    source : Source
        What the master plays on (a Transport).
    send : callable(bytes)
        Sends one datagram to every target.
    seq_name : str
        The sequence name remotes match (``SHOW.fseq``).
    media_name : str, optional
        The audio file's name (media packets too, for FPP remotes playing the audio).
    rate : float
        Frames per second of the sequence (its frame numbers).
    """

    def __init__(
        self, source, send: Callable[[bytes], None], *, seq_name: str, media_name: str | None = None,
        rate: float = 100.0, timer: Timer = MONOTONIC,
    ) -> None:
        self.source = source
        self.send = send
        self.seq_name = seq_name
        self.media_name = media_name
        self.rate = float(rate)
        self.timer = timer
        self.sent = {"open": 0, "start": 0, "sync": 0, "stop": 0, "media sync": 0}
        self.send_errors = 0
        self._at = 0.0
        self._running = False
        self._last_frame = -1
        self._last_half = -1
        self._wake = threading.Event()
        self._closed = False
        self._thread: threading.Thread | None = None

    # -- the Source the player follows -------------------------------------------------------

    def __getattr__(self, name: str):  # samples, samplerate, epoch, ... of the wrapped source
        return getattr(self.source, name)

    def start(self, at: float = 0.0, *, preroll: float = 0.0) -> None:
        self._at = float(at)
        self._running = False
        self._last_frame = -1
        self._last_half = -1
        self.source.start(at, preroll=preroll)
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="animatronic-multisync-master", daemon=True)
            self._thread.start()
        self._wake.set()

    def stop(self) -> None:
        self.source.stop()
        if self._running:
            self._running = False
            self._emit(STOP, SEQ, self.seq_name)
            if self.media_name:
                self._emit(STOP, MEDIA, self.media_name)
            self.sent["stop"] += 1

    def when(self, t: float) -> float | None:
        return self.source.when(t)

    def position(self, now: float | None = None) -> float:
        return self.source.position(now)

    def close(self) -> None:
        self.stop()
        self._closed = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join(2)

    # -- sending ----------------------------------------------------------------------------

    def _emit(self, action: int, ftype: int, name: str, frame: int = 0, seconds: float = 0.0) -> None:
        try:
            self.send(encode(action, ftype, name, frame, seconds))
        except OSError:
            self.send_errors += 1  # a network hiccup must not stop the show

    def pump(self, now: float) -> float | None:
        """Send what is due at monotonic ``now``; returns when to call again (``None``:
        the clock does not run yet)."""
        src = self.source
        if src.when(self._at) is None:
            return None
        pos = src.position(now)
        if pos < self._at - 1e-9:
            return src.when(self._at)
        if not self._running:
            self._running = True
            self._emit(OPEN, SEQ, self.seq_name)
            self._emit(START, SEQ, self.seq_name)
            self.sent["open"] += 1
            self.sent["start"] += 1
            if self.media_name:
                self._emit(OPEN, MEDIA, self.media_name)
                self._emit(START, MEDIA, self.media_name, 0, pos)
        frame = int(pos * self.rate + 1e-6)
        if self._due(frame):
            self._emit(SYNC, SEQ, self.seq_name, frame, pos)
            self.sent["sync"] += 1
            self._last_frame = frame
        if self.media_name:
            slot = int(pos * 2.0)
            if slot != self._last_half:
                self._last_half = slot
                self._emit(SYNC, MEDIA, self.media_name, 0, pos)
                self.sent["media sync"] += 1
        # Next: the next frame that is due, or the next half second.
        nxt = self._next_frame(self._last_frame) / self.rate
        if self.media_name:
            nxt = min(nxt, (self._last_half + 1) / 2.0)
        return src.when(max(nxt, pos + 1e-4))

    def _due(self, frame: int) -> bool:
        last = self._last_frame
        if frame > 32:
            return frame - last >= 10
        return (frame == 0 and last < 0) or frame - last >= 4

    @staticmethod
    def _next_frame(last: int) -> int:
        if last < 0:
            return 0
        return last + 4 if last + 4 <= 32 else max(last + 10, 33)

    def _run(self) -> None:
        timer = self.timer
        while not self._closed:
            if not self._running and self.source.when(self._at) is None:
                self._wake.wait(0.005)
                self._wake.clear()
                continue
            nxt = self.pump(timer.now())
            if nxt is None:
                self._wake.wait(0.005)
                self._wake.clear()
                continue
            # Sleep (not spin: this thread must not take the sender's core) until the next packet.
            while not self._closed and timer.now() < nxt:
                self._wake.wait(min(0.05, max(0.0, nxt - timer.now())))
                self._wake.clear()
                if self.source.when(self._at) is None:
                    break
