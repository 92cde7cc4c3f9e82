"""Play/pause/seek for the editor, behind one small interface.

The playhead must follow the clock the listener hears, not a count of timer ticks:
:class:`AudioTransport` plays the show's audio through miniaudio and takes the position
from the frames the device has pulled (a device with no sound card — the null backend —
pulls at the real audio rate too); :class:`ClockTransport` is for shows without audio and
uses the monotonic clock. The UI only calls :meth:`Transport.position` when it paints.

When ``animatronic.playback`` (servo playback) is installed, the editor drives it from the
same position (see :mod:`animatronic.tui.app`).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Transport", "ClockTransport", "AudioTransport", "open_transport"]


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


@contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence C libraries (ALSA probing) that print on fd 2 and would garble the screen."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class AudioTransport:
    """Plays an audio file through miniaudio; the position comes from the device's pulls.

    The device runs from the first :meth:`play` until :meth:`close` and gets silence while
    paused, so pausing and seeking are instant. At each device callback the chunk handed
    over starts at a known frame; the position is that frame minus the device's buffer
    lead, plus the time since the callback (never past the chunk's end), so it advances at
    the audio clock's rate and cannot drift from it.

    Parameters
    ----------
    path : Path
        Audio file (anything libsndfile reads).
    backend : {"auto", "null"}
        ``auto`` tries the system's sound devices and falls back to the null device.
    """

    def __init__(self, path: Path, *, duration: float | None = None, backend: str = "auto", period_ms: int = 10) -> None:
        import miniaudio
        import soundfile as sf

        self._sf = sf.SoundFile(str(path))
        self.samplerate = int(self._sf.samplerate)
        self._channels = min(int(self._sf.channels), 2)
        self.audio_duration = self._sf.frames / self.samplerate
        self.duration = float(duration if duration is not None else self.audio_duration)
        self._period_ms = period_ms
        self._lock = threading.Lock()
        self._frame = 0  # next frame to hand to the device
        self._anchor: tuple[int, int, float] | None = None  # (first frame, n frames, callback time)
        self._start_pos = 0.0  # position at the last play/seek, until audio confirms it
        self._playing = False
        self._lead = 0.0  # seconds the device pulls ahead of what is heard
        self._burst: list[tuple[float, int]] = []
        self._device = None
        fmt = miniaudio.SampleFormat.FLOAT32
        kinds = [None, [miniaudio.Backend.NULL]] if backend == "auto" else [[miniaudio.Backend.NULL]]
        err: Exception | None = None
        for backends in kinds:
            try:
                with _quiet_stderr():
                    self._device = miniaudio.PlaybackDevice(
                        output_format=fmt, nchannels=self._channels, sample_rate=self.samplerate,
                        buffersize_msec=period_ms, backends=backends,
                    )
                break
            except miniaudio.MiniaudioError as exc:
                err = exc
        if self._device is None:
            self._sf.close()
            raise RuntimeError(f"no audio device: {err}")
        self.backend = str(self._device.backend)
        silent = " (no sound card: silent, real time)" if self.backend.lower() == "null" else ""
        self.description = f"audio: {self.backend} {self.samplerate} Hz{silent}"
        self._started = False

    # -- the device thread ---------------------------------------------------------------

    def _generator(self):
        n = yield b""
        zeros = np.zeros((0, self._channels), np.float32)
        while True:
            now = time.monotonic()
            if len(self._burst) < 64:
                self._burst.append((now, n))
            with self._lock:
                data = zeros
                if self._playing:
                    a = self._frame
                    if a < self._sf.frames:
                        if self._sf.tell() != a:
                            self._sf.seek(a)
                        data = self._sf.read(n, dtype="float32", always_2d=True)[:, : self._channels]
                    # Past the audio's end (keys may run on): silence, same clock.
                    self._frame = a + n
                    self._anchor = (a, n, now)
            if len(data) < n:
                data = np.concatenate([data, np.zeros((n - len(data), self._channels), np.float32)])
            n = yield np.ascontiguousarray(data).tobytes()

    def _measure_lead(self) -> None:
        # The device fills its whole buffer at start (a burst of callbacks), then pulls one
        # period per period: what it holds beyond the chunk now playing is the lead.
        b = self._burst
        if not b or self._lead:
            return
        t_first = b[0][0]
        burst = [n for t, n in b if t - t_first < 0.002]
        self._lead = max(0, sum(burst) - burst[-1]) / self.samplerate

    # -- the interface -----------------------------------------------------------------------

    @property
    def playing(self) -> bool:
        if self._playing and self.position() >= self.duration - 1e-6:
            self.pause()
            self.seek(self.duration)
        return self._playing

    def position(self) -> float:
        with self._lock:
            if not self._playing:
                return self._start_pos
            anchor = self._anchor
        if anchor is None:
            return self._start_pos
        self._measure_lead()
        a, n, t_cb = anchor
        dt = min(time.monotonic() - t_cb, n / self.samplerate)
        pos = a / self.samplerate - self._lead + dt
        return min(max(pos, self._start_pos), self.duration)

    def play(self) -> None:
        if not self._started:
            g = self._generator()
            next(g)
            self._device.start(g)
            self._started = True
        with self._lock:
            if self._start_pos >= self.duration - 1e-6:
                self._start_pos = 0.0
                self._frame = 0
            self._anchor = None
            self._playing = True

    def pause(self) -> None:
        pos = self.position()
        with self._lock:
            self._playing = False
            self._start_pos = pos
            self._frame = int(round(pos * self.samplerate))
            self._anchor = None

    def seek(self, t: float) -> None:
        t = min(max(float(t), 0.0), self.duration)
        with self._lock:
            self._start_pos = t
            self._frame = int(round(t * self.samplerate))
            self._anchor = None

    def close(self) -> None:
        with self._lock:
            self._playing = False
        if self._device is not None:
            try:
                self._device.close()
            finally:
                self._device = None
                self._sf.close()


def open_transport(audio: Path | None, duration: float, *, backend: str = "auto") -> tuple[Transport, str | None]:
    """The best transport for a show: its audio if it can be played, else the clock.

    Returns
    -------
    transport : Transport
    note : str or None
        Why there is no sound, for the status bar.
    """
    if audio is None:
        return ClockTransport(duration), None
    if backend == "none":
        return ClockTransport(duration, description="no audio: clock"), None
    try:
        return AudioTransport(audio, duration=duration, backend=backend), None
    except Exception as exc:  # noqa: BLE001 - any audio trouble: play silently by the clock
        return ClockTransport(duration, description="audio unavailable: clock"), f"cannot play {audio.name}: {exc}"
