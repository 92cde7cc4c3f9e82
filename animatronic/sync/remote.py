"""A clock driven by a MultiSync master: what a remote's player follows.

Every Sync packet says "the master's show is at ``seconds``" and arrives at local time
``r``; ``seconds - r`` is a sample of the offset between the master's show clock and our
monotonic clock. A packet can arrive late (the network, or this thread scheduled late) but
never early, so the estimate is the *largest* sample of the last ``window`` seconds (as the
audio clock takes the least-delayed callback). The clock the player reads moves toward that
estimate by **slewing** — running up to ``slew`` (5 %) fast or slow — so small offsets never
show as a jump in the servos; an offset larger than ``jump_s`` is taken at once (the master
seeked, or we joined late) and counted in :attr:`epoch`, which tells the player to find its
frame again. No packet for ``timeout`` seconds, or a Stop, stops the clock: the player then
ends the show at rest.

Packets that are garbage, truncated, another control type or protocol version, or for
another sequence are ignored and counted in :attr:`RemoteClock.ignored`, never raised.
"""

from __future__ import annotations

import socket
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

import numpy as np

from animatronic.playback.clock import MONOTONIC, Timer
from animatronic.sync.packets import MEDIA, OPEN, SEQ, START, STOP, SYNC, SyncPacket, decode

__all__ = ["RemoteClock", "Listener"]


class RemoteClock:
    """See the module docstring. Implements the player's ``Source``.

    Parameters
    ----------
    names : iterable of str
        Sequence/media file names to follow (e.g. ``"talk.fseq"``, ``"talk.wav"``).
    rate : float
        The show's frame rate (a Sync whose seconds are 0 gives its frame number instead).
    timeout : float
        Seconds of silence after which the master is lost.
    timer : Timer
    """

    def __init__(
        self, names: Iterable[str], *, rate: float = 100.0, timeout: float = 2.0, window: float = 2.0,
        slew: float = 0.05, jump_s: float = 0.25, timer: Timer = MONOTONIC,
    ) -> None:
        self.names = set(names)
        self.rate = float(rate)
        self.timeout = float(timeout)
        self.window = float(window)
        self.slew = float(slew)
        self.jump_s = float(jump_s)
        self.timer = timer
        #: What drives the clock, for the report ("the master", "the timecode").
        self.source_name = "the master"
        self.epoch = 0
        self.jumps = 0
        self.accepted = {"start": 0, "stop": 0, "sync": 0, "open": 0}
        self.ignored: dict[str, int] = {}
        #: master − our clock (s) at each Sync once locked: the end report's figures.
        self.errors: list[float] = []
        self.started_at: float | None = None
        self.stopped_by: str | None = None
        self._samples: deque[tuple[float, float]] = deque()
        # (r0, c0, rate, end, target): offset = c0 + rate × (now − r0) until ``end``, then target.
        self._state: tuple[float, float, float, float, float] | None = None
        self._last = 0.0
        self._held = 0.0  # position shown while not running
        self._lock = threading.Lock()
        #: Called once by :meth:`start`.
        self.on_start: Callable[[], object] | None = None

    # -- packets in ----------------------------------------------------------------------

    def feed(self, data: bytes, now: float) -> None:
        """One datagram received at monotonic ``now`` (any thread; never raises)."""
        pkt = decode(data)
        with self._lock:
            if isinstance(pkt, str):
                self._ignore(pkt)
                return
            if pkt.name not in self.names:
                self._ignore("other sequence")
                return
            self._handle(pkt, now)

    def _ignore(self, why: str) -> None:
        self.ignored[why] = self.ignored.get(why, 0) + 1

    def _handle(self, pkt: SyncPacket, now: float) -> None:
        if pkt.action == OPEN:
            self.accepted["open"] += 1
        elif pkt.action == START:
            self.accepted["start"] += 1
            self.stopped_by = None
            if pkt.file_type == MEDIA and pkt.seconds > 0:
                self._sample(pkt.seconds, now)
        elif pkt.action == STOP:
            self.accepted["stop"] += 1
            if self._state is not None:
                self._held = now + _offset(self._state, now)
            self._state = None
            self.stopped_by = "the master stopped"
        elif pkt.action == SYNC:
            self.accepted["sync"] += 1
            seconds = pkt.seconds
            if pkt.file_type == SEQ and seconds <= 1e-4 and pkt.frame > 0:
                seconds = pkt.frame / self.rate
            self._sample(seconds, now)

    def sample(self, seconds: float, now: float) -> None:
        """The master's show is at ``seconds`` at monotonic ``now`` (an LTC frame, a Sync)."""
        with self._lock:
            self._sample(seconds, now)

    def _sample(self, seconds: float, now: float) -> None:
        o = seconds - now
        self._last = now
        st = self._state
        if st is not None:
            self.errors.append(o - _offset(st, now))
        if st is None or abs(o - self._estimate()) > self.jump_s:
            if st is not None:
                self.jumps += 1
            if self.started_at is None:
                self.started_at = now
            self._samples.clear()
            self._samples.append((now, o))
            self._state = (now, o, 0.0, now, o)
            self.epoch += 1
            self.stopped_by = None
            return
        self._samples.append((now, o))
        while self._samples and self._samples[0][0] < now - self.window:
            self._samples.popleft()
        target = self._estimate()
        current = _offset(st, now)
        err = target - current
        rate = self.slew if err > 0 else -self.slew
        self._state = (now, current, rate, now + abs(err) / self.slew, target)

    def _estimate(self) -> float:
        return max(o for _, o in self._samples)

    # -- the Source the player follows ---------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._running(self.timer.now())

    def _running(self, now: float) -> bool:
        if self._state is None:
            return False
        if now - self._last > self.timeout:
            with self._lock:
                if self._state is not None and now - self._last > self.timeout:
                    self._held = self._last + _offset(self._state, self._last)
                    self._state = None
                    self.stopped_by = f"nothing from {self.source_name} for {self.timeout:g} s"
            return False
        return True

    def start(self, at: float = 0.0, *, preroll: float = 0.0) -> None:
        """The player is ready (eased in, waiting); the master starts the show. Runs
        :attr:`on_start` once (an LTC recording starts "playing in" then)."""
        hook, self.on_start = self.on_start, None
        if hook is not None:
            hook()

    def stop(self) -> None:
        """The player is done with the clock; packets keep being counted."""

    def position(self, now: float | None = None) -> float:
        now = self.timer.now() if now is None else now
        st = self._state
        if st is None:
            return self._held
        return now + _offset(st, now)

    def when(self, t: float) -> float | None:
        if not self._running(self.timer.now()):
            return None
        st = self._state
        if st is None:
            return None
        r0, c0, rate, end, target = st
        before = t - c0
        if before < r0:  # a moment before the last packet: the offset was c0 then
            return before
        during = (t - c0 + rate * r0) / (1.0 + rate)
        return during if during < end else t - target

    # -- the report -------------------------------------------------------------------------

    def report_lines(self) -> list[str]:
        lines = []
        e = np.abs(np.asarray(self.errors[1:], float)) * 1e3  # the first Sync after a lock is the lock itself
        if len(e):
            signed = np.asarray(self.errors[1:], float) * 1e3
            lines.append(
                f"offset to {self.source_name}: mean {signed.mean():+.3f} ms, p99 {np.percentile(e, 99):.3f} ms, "
                f"max {e.max():.3f} ms over {len(e)} syncs" + (f"; {self.jumps} jumps" if self.jumps else "")
            )
        elif self.accepted["sync"] == 0 and not self.errors:
            lines.append(f"nothing was heard from {self.source_name}")
        if self.ignored:
            lines.append("ignored packets: " + ", ".join(f"{n} {k}" for k, n in sorted(self.ignored.items())))
        if self.stopped_by:
            lines.append(f"sync: {self.stopped_by}")
        return lines


def _offset(st: tuple[float, float, float, float, float], now: float) -> float:
    """The clock's offset at ``now``: ``c0`` until ``r0``, slewing at ``rate`` until ``end``,
    then ``target``."""
    r0, c0, rate, end, target = st
    if now >= end:
        return target
    return c0 if now <= r0 else c0 + rate * (now - r0)


#: Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS; Python's socket module does not name it).
_SO_TIMESTAMPNS = 35


class Listener:
    """A thread that feeds every datagram on ``sock`` to ``clock.feed`` until closed.

    Each datagram is stamped with the kernel's receive time (``SO_TIMESTAMPNS``, moved onto
    the monotonic clock) where the OS gives one, not with the moment this thread got to it:
    a thread held up by a busy machine, or packets queued while the player was still setting
    up, must not look like a master that is behind.
    """

    def __init__(self, sock: socket.socket, clock: RemoteClock, *, timer: Timer = MONOTONIC) -> None:
        self.sock = sock
        self.clock = clock
        self.timer = timer
        self._stop = threading.Event()
        self.sock.settimeout(0.2)
        self.kernel_stamps = False
        if timer is MONOTONIC and sys.platform.startswith("linux"):
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel_stamps = True
            except OSError:
                pass
        self._thread = threading.Thread(target=self._run, name="animatronic-multisync", daemon=True)

    def start(self) -> "Listener":
        self._thread.start()
        return self

    def _arrival(self, anc: list[tuple[int, int, bytes]]) -> float:
        now = self.timer.now()
        for level, kind, data in anc:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= 16:
                sec, nsec = struct.unpack_from("@ll", data)
                # Realtime → monotonic: the two clocks read together now.
                t = sec + nsec * 1e-9 - (time.time() - time.monotonic())
                if now - 5.0 < t <= now + 1e-3:
                    return t
        return now

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, anc, _flags, _addr = self.sock.recvmsg(4096, 64)
            except TimeoutError:
                continue
            except OSError:
                return
            self.clock.feed(data, self._arrival(anc) if self.kernel_stamps else self.timer.now())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()
