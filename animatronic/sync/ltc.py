"""SMPTE linear timecode (LTC) from audio: a whole-array biphase-mark decoder, and a chase.

LTC is 80 bits a frame, biphase mark coded: every bit cell begins with a transition and a 1
has a second one in its middle. Bits 64–79 are the sync word ``0011 1111 1111 1101``; before
it, least significant bit first, BCD frame units (0–3) and tens (8–9), the drop-frame flag
(10), seconds (16–19, 24–26), minutes (32–35, 40–42), hours (48–51, 56–57).

:func:`decode_ltc` turns samples into the frames found: where each frame starts (sample) and
its timecode. :class:`LtcChase` "plays" an LTC recording in real time as if it came from an
input and feeds each frame to a :class:`~animatronic.sync.remote.RemoteClock` (the same
slewing, jumping and loss rules as a MultiSync remote): show time = timecode − ``offset``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

__all__ = ["LtcFrames", "decode_ltc", "parse_timecode", "LtcChase"]

SYNC_WORD = np.array([0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 1], np.int8)


@dataclass
class LtcFrames:
    """Frames decoded from LTC audio.

    Attributes
    ----------
    start : np.ndarray of int64, shape=(n,)
        Sample where each frame's first bit begins.
    hours, minutes, seconds, frames : np.ndarray of int64, shape=(n,)
    drop : np.ndarray of bool, shape=(n,)
    fps : float
        Frames per second measured from the frames' spacing (nan with fewer than two).
    """

    start: np.ndarray
    hours: np.ndarray
    minutes: np.ndarray
    seconds: np.ndarray
    frames: np.ndarray
    drop: np.ndarray
    fps: float

    def __len__(self) -> int:
        return len(self.start)

    def timecode_seconds(self, fps: float | None = None) -> np.ndarray:
        """Seconds of each timecode (``hh·3600 + mm·60 + ss + ff / fps``)."""
        f = round(self.fps) if fps is None else fps
        return self.hours * 3600.0 + self.minutes * 60.0 + self.seconds + self.frames / f

    def labels(self) -> list[str]:
        return [f"{h:02d}:{m:02d}:{s:02d}{';' if d else ':'}{f:02d}"
                for h, m, s, f, d in zip(self.hours, self.minutes, self.seconds, self.frames, self.drop)]


def _bcd(bits: np.ndarray, lo: int, n: int) -> np.ndarray:
    return (bits[:, lo : lo + n] * (1 << np.arange(n))).sum(axis=1)


def decode_ltc(samples: np.ndarray, samplerate: int) -> LtcFrames:
    """Every forward LTC frame in ``samples`` (mono or (n, ch): the first channel).

    Parameters
    ----------
    samples : np.ndarray, shape=(n,) or (n, channels)
    samplerate : int

    Returns
    -------
    LtcFrames
    """
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim == 2:
        x = x[:, 0]
    empty = np.zeros(0, np.int64)
    none = LtcFrames(empty, empty, empty, empty, empty, np.zeros(0, bool), float("nan"))
    if len(x) < 2:
        return none
    lo_, hi_ = np.percentile(x, [1, 99])
    x = x - 0.5 * (lo_ + hi_)  # the middle of the square wave (a median would sit on one level)
    h = 0.25 * np.percentile(np.abs(x), 99)
    if h <= 0:
        return none
    # The level with hysteresis: above +h is high, below −h low, in between holds.
    defined = np.flatnonzero(np.abs(x) > h)
    if len(defined) < 2:
        return none
    level = x[defined] > 0
    edges = defined[1:][level[1:] != level[:-1]]  # first defined sample of each new level
    if defined[0] > 0:
        edges = np.concatenate([defined[:1], edges])  # the signal begins after silence: that is an edge too
    if len(edges) < 32:
        return none
    d = np.diff(edges).astype(np.float64)
    # Full cells (a 0) and half cells (a 1): the bit period from the longer intervals.
    t0 = np.percentile(d, 95)
    period = np.median(d[d > 0.75 * t0])
    short = d < 0.75 * period
    bits: list[int] = []
    where: list[int] = []
    i, n = 0, len(d)
    while i < n:  # one step per bit cell (≈ 2000 a second), not per sample
        if not short[i]:
            bits.append(0)
            where.append(int(edges[i]))
            i += 1
        elif i + 1 < n and short[i + 1]:
            bits.append(1)
            where.append(int(edges[i]))
            i += 2
        else:
            i += 1  # a stray half cell: resynchronise
    b = np.array(bits, np.int8)
    pos = np.array(where, np.int64)
    if len(b) < 80:
        return none
    win = np.lib.stride_tricks.sliding_window_view(b, 16)
    ends = np.flatnonzero(np.all(win == SYNC_WORD, axis=1))
    ends = ends[ends >= 64]
    if not len(ends):
        return none
    fb = np.stack([b[e - 64 : e] for e in ends]).astype(np.int64)
    start = pos[ends - 64]
    units = [_bcd(fb, lo, 4) for lo in (0, 16, 32, 48)]
    tens = [_bcd(fb, 8, 2), _bcd(fb, 24, 3), _bcd(fb, 40, 3), _bcd(fb, 56, 2)]
    ff, ss, mm, hh = (u + 10 * t for u, t in zip(units, tens))
    # Noise can look like a sync word now and then: keep frames whose digits are digits
    # and whose length (80 bit periods) is an LTC frame's (23.976..30 fps).
    ok = np.all(np.stack(units) <= 9, axis=0) & (ff < 30) & (ss < 60) & (mm < 60) & (hh < 24)
    start, fb, ff, ss, mm, hh = start[ok], fb[ok], ff[ok], ss[ok], mm[ok], hh[ok]
    fps = float(samplerate / np.median(np.diff(start))) if len(start) > 1 else samplerate / (80 * period)
    if not 23.0 <= fps <= 31.0:
        return none
    return LtcFrames(start=start, hours=hh, minutes=mm, seconds=ss, frames=ff, drop=fb[:, 10].astype(bool), fps=fps)


def parse_timecode(text: str, fps: float = 30.0) -> float:
    """``HH:MM:SS:FF`` (or ``HH:MM:SS``, or plain seconds) → seconds.

    Raises
    ------
    ValueError
        Not a timecode.
    """
    parts = text.replace(";", ":").split(":")
    if len(parts) == 1:
        return float(parts[0])
    if len(parts) not in (3, 4) or not all(p.isdigit() for p in parts):
        raise ValueError(f"{text!r} is not a timecode HH:MM:SS:FF")
    h, m, s = (int(p) for p in parts[:3])
    f = int(parts[3]) if len(parts) == 4 else 0
    if m >= 60 or s >= 60 or f >= fps:
        raise ValueError(f"{text!r} is not a timecode HH:MM:SS:FF")
    return h * 3600.0 + m * 60.0 + s + f / fps


class LtcChase:
    """Play an LTC recording in real time, as an input would deliver it, into ``clock``.

    Every ``block`` seconds the thread takes the samples "heard" since the last turn
    (sample ``k`` is heard at ``t0 + k / samplerate``), decodes the frames that ended in
    them, and gives the clock one sample per frame: show time = timecode − ``offset`` at the
    moment the frame began.
    """

    def __init__(self, samples: np.ndarray, samplerate: int, clock, *, offset: float = 0.0, block: float = 0.1) -> None:
        self.samples = np.asarray(samples)
        self.samplerate = int(samplerate)
        self.clock = clock
        self.offset = float(offset)
        self.block = float(block)
        self.frames_heard = 0
        self._last = -1
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="animatronic-ltc", daemon=True)

    def start(self) -> "LtcChase":
        self._t0 = self.clock.timer.now()
        self._thread.start()
        return self

    def feed_until(self, now: float) -> bool:
        """Decode what was heard up to monotonic ``now``; ``False`` once the recording ended.
        (The thread's one step; tests call it on a fake clock.)"""
        sr = self.samplerate
        upto = min(len(self.samples), int((now - self._t0) * sr))
        lo = max(0, upto - int((self.block + 0.2) * sr))  # this turn's samples and two frames more
        if upto - lo >= sr // 12:
            found = decode_ltc(self.samples[lo:upto], sr)
            if len(found):
                fps = round(found.fps) if found.fps == found.fps else 30
                tc = found.timecode_seconds(fps)
                for s_, t in zip(lo + found.start, tc):
                    # A frame counts once its 80 bits are in (it has been heard whole).
                    if s_ > self._last and s_ + sr / fps <= upto:
                        self._last = int(s_)
                        self.clock.sample(t - self.offset, self._t0 + s_ / sr)
                        self.frames_heard += 1
        return upto < len(self.samples)

    def _run(self) -> None:
        timer = self.clock.timer
        while not self._stop.is_set():
            timer.sleep_until(timer.now() + self.block, spin=0.0, stop=self._stop)
            if not self.feed_until(timer.now()):
                return

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2)
