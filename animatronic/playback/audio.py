"""Audio out through ``miniaudio``, with the clock the servos follow.

:class:`Transport` is the small non-blocking object the player and the terminal editor
share: ``start(at=)`` begins playback from show time ``at`` and returns at once (the
device runs on its own thread), ``position()`` is the show time the listener hears now
(from the audio clock, so a playhead drawn from it never drifts from the sound),
``stop()`` halts. It may be started and stopped many times (scrubbing).

Devices: ``"default"`` (the system's), ``"null"`` (miniaudio's null device: silent, but
it pulls samples in real time, so the clock is real), a name (or part of one) from
:func:`playback_devices`, or ``None`` for no audio at all (show time from the system
clock). When the default device cannot be opened — a machine without a sound card — the
transport falls back to the null device and says so in :attr:`Transport.warnings`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
import time
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from animatronic.errors import UserError
from animatronic.playback.clock import MONOTONIC, AudioClock, Timer, WallClock

if TYPE_CHECKING:
    import miniaudio

__all__ = ["Transport", "load_audio", "playback_devices", "NULL", "DEFAULT"]

NULL = "null"
DEFAULT = "default"


def load_audio(path: str | os.PathLike[str], *, warnings: list[str] | None = None) -> tuple[np.ndarray, int]:
    """Read a whole audio file for playback (NaN and infinite samples become silence,
    with a line in ``warnings``).

    Returns
    -------
    samples : np.ndarray of float32, shape=(n, channels)
        At most two channels (more are mixed down to stereo).
    samplerate : int

    Raises
    ------
    UserError
        The file is missing or unreadable.
    """
    import soundfile as sf

    from animatronic.fileio import check_input_file

    p = check_input_file(path, what="audio file")
    try:
        data, sr = sf.read(str(p), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, OSError) as exc:
        raise UserError(f"cannot read audio ({exc}); supported: wav, flac, ogg, aiff", file=p) from None
    from animatronic.audio.load import NonFinite

    repairs = NonFinite(samplerate=int(sr))
    data = repairs.add(data, 0)
    if repairs.count and warnings is not None:
        warnings.append(repairs.warning() or "")
    if data.shape[1] > 2:
        data = np.stack([data[:, 0::2].mean(axis=1), data[:, 1::2].mean(axis=1)], axis=1).astype(np.float32)
    return np.ascontiguousarray(data), int(sr)


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[list[str]]:
    """Keep the C libraries' chatter (ALSA's 'cannot find card') off the user's terminal.

    The text is captured; the caller may show it if the device fails.
    """
    out: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace"))


def playback_devices() -> list[str]:
    """Names of the playback devices miniaudio can see (may be empty)."""
    import miniaudio

    with _quiet_stderr():
        try:
            return [d["name"] for d in miniaudio.Devices().get_playbacks()]
        except miniaudio.MiniaudioError:
            return []


class Transport:
    """Audio playback from any show time, and the clock of what is heard now.

    Parameters
    ----------
    samples : np.ndarray of float32, shape=(n, channels), or None
        The audio (:func:`load_audio`); ``None`` plays silence of unlimited length.
    samplerate : int
    device : str or None
        ``"default"``, ``"null"``, a device name (or part of one), or ``None`` for no
        audio (the wall clock).
    period_ms : int
        Audio callback period; the clock's resolution follows it.
    periods : int
        Periods the device buffers.
    latency_ms : float, optional
        Output latency to assume; default ``(periods - 1) × period`` (what the buffer
        holds ahead of the sample being heard).
    record : bool
        Keep every callback's time in :attr:`callback_log` (for the benchmark).
    timer : Timer
        The clock of ``device=None`` (default: ``time.monotonic``; tests inject a fake).

    Notes
    -----
    Thread-safe for one controlling thread; :meth:`position` and :meth:`when` may be
    called from any thread. The audio callback only copies a slice of ``samples``.
    """

    def __init__(
        self,
        samples: np.ndarray | None,
        samplerate: int = 48_000,
        *,
        device: str | None = DEFAULT,
        period_ms: int = 10,
        periods: int = 3,
        latency_ms: float | None = None,
        record: bool = False,
        timer: Timer = MONOTONIC,
    ) -> None:
        if samples is not None and samples.ndim == 1:
            samples = samples[:, None]
        self.samples = None if samples is None else np.ascontiguousarray(samples, dtype=np.float32)
        self.samplerate = int(samplerate)
        self.nchannels = 1 if self.samples is None else self.samples.shape[1]
        self.device_name = device
        self.period_ms = period_ms
        self.periods = periods
        self.latency = (latency_ms if latency_ms is not None else (periods - 1) * period_ms) / 1000.0
        self.warnings: list[str] = []
        self.backend = "none" if device is None else ""
        self.callback_log: list[tuple[float, int]] | None = [] if record else None
        self._device: miniaudio.PlaybackDevice | None = None
        self._lock = threading.Lock()
        self._wall = WallClock(timer)
        self._audio = AudioClock(self.samplerate, self.latency, warmup=periods, log=self.callback_log)
        self._clock: AudioClock | WallClock = self._wall if device is None else self._audio
        self._at = 0.0
        #: Show time of the first sample delivered since the last :meth:`start`.
        self.origin = 0.0
        self.playing = False

    # -- device ---------------------------------------------------------------------------

    def open(self) -> None:
        """Open the output device now (``start`` does it on first use)."""
        if self.device_name is not None:
            self._open(self.device_name)

    def _open(self, name: str) -> miniaudio.PlaybackDevice:
        """The output device ``name``, opened on first use."""
        if self._device is not None:
            return self._device
        import miniaudio

        kw = dict(
            output_format=miniaudio.SampleFormat.FLOAT32, nchannels=self.nchannels, sample_rate=self.samplerate,
            buffersize_msec=self.period_ms, callback_periods=self.periods,
        )
        device: miniaudio.PlaybackDevice | None = None
        if name == NULL:
            device = miniaudio.PlaybackDevice(backends=[miniaudio.Backend.NULL], **kw)
        elif name == DEFAULT:
            with _quiet_stderr():
                try:
                    device = miniaudio.PlaybackDevice(**kw)
                except miniaudio.MiniaudioError:
                    device = None
            if device is None or device.backend.lower() == "null":
                if device is None:
                    device = miniaudio.PlaybackDevice(backends=[miniaudio.Backend.NULL], **kw)
                self.warnings.append("no sound device found; playing on the null audio device (silent, real time)")
        else:
            names = playback_devices()
            match = [n for n in names if n == name] or [n for n in names if name.lower() in n.lower()]
            if not match:
                have = ", ".join(repr(n) for n in names) or "none"
                raise UserError(f"no audio device matches {name!r}; devices: {have} (or use --audio null)")
            devices = miniaudio.Devices()
            info = next(d for d in devices.get_playbacks() if d["name"] == match[0])
            with _quiet_stderr():
                device = miniaudio.PlaybackDevice(device_id=info["id"], **kw)
        self._device = device
        self.backend = device.backend
        return device

    def close(self) -> None:
        self.stop()
        if self._device is not None:
            self._device.close()
            self._device = None

    # -- transport -------------------------------------------------------------------------

    def _generator(self, first: int) -> Generator[bytes, int, None]:
        """Feed the device from sample ``first`` on (negative: silence before the audio)."""
        samples = self.samples
        nch = self.nchannels
        n_total = 0 if samples is None else len(samples)
        pos = first
        delivered = 0
        clock = self._audio
        want = yield b""
        while True:
            clock.callback(delivered, time.monotonic())
            end = pos + want
            if samples is None:  # a device without audio: its clock alone
                data = bytes(want * nch * 4)
            elif pos >= 0 and end <= n_total:
                data = samples[pos:end].tobytes()
            elif end <= 0 or pos >= n_total:
                data = bytes(want * nch * 4)
            else:
                chunk = np.zeros((want, nch), np.float32)
                lo, hi = max(pos, 0), min(end, n_total)
                chunk[lo - pos : hi - pos] = samples[lo:hi]
                data = chunk.tobytes()
            pos = end
            delivered += want
            want = yield data

    def start(self, at: float = 0.0, *, preroll: float = 0.0) -> None:
        """Play from show time ``at`` (seconds; past the end plays silence). Returns at once.

        ``preroll`` seconds of silence come first, so that the clock has settled (the
        device's start-up burst is over) before show time ``at`` is heard.
        """
        with self._lock:
            self._stop_locked()
            self._at = float(at)
            if self.device_name is None:
                self.origin = self._at - preroll
                self._wall.start(self.origin)
            else:
                device = self._open(self.device_name)
                first = int(round(self._at * self.samplerate)) - int(round(preroll * self.samplerate))
                self.origin = first / self.samplerate
                self._audio.start(self.origin)
                gen = self._generator(first)
                next(gen)
                device.start(gen)
            self.playing = True

    def _stop_locked(self) -> None:
        if self.playing:
            self._at = self.position()
        if self._device is not None:
            self._device.stop()
        self._clock.stop()
        self.playing = False

    def stop(self) -> None:
        """Stop playing; :meth:`position` then stays where it stopped."""
        with self._lock:
            self._stop_locked()

    def position(self, now: float | None = None) -> float:
        """Show time heard now (or at monotonic ``now``): the playhead."""
        p = self._clock.position(now)
        return self._at if p is None else p

    def when(self, t: float) -> float | None:
        """Monotonic time at which show time ``t`` is heard; ``None`` until the clock runs
        (the first audio callback)."""
        return self._clock.when(t)

    @property
    def clock(self) -> AudioClock | WallClock:
        return self._clock

    def __enter__(self) -> "Transport":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
