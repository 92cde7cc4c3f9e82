"""Reading audio for analysis: any file soundfile reads, mixed to mono, resampled.

Analysis runs at :data:`ANALYSIS_SR` (16 kHz: the voice band and the fricative band up to
8 kHz, and what pocketsphinx wants). Files are streamed in blocks, so a two-hour
recording needs no more memory than a minute of it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animatronic.audio.info import AudioInfo, audio_info
from animatronic.errors import UserError

__all__ = ["ANALYSIS_SR", "MIN_SR", "MAX_SR", "NonFinite", "Downmix", "check_audio", "stream_audio", "read_audio", "audio_hash"]

#: Sample rate of every analysis (Hz).
ANALYSIS_SR = 16_000
#: Range of input sample rates the analysis is made for.
MIN_SR, MAX_SR = 8_000, 192_000

#: ``progress(seconds_done, seconds_total)`` is called after every block.
Progress = Callable[[float, float], None]

_hash_memo: dict[tuple[str, int, int], str] = {}


@dataclass
class NonFinite:
    """Samples that were NaN or infinite in the file and were replaced by silence.

    Attributes
    ----------
    count : int
        Sample frames (one per channel set) with a non-finite value.
    first : int or None
        Index of the first such frame in the file, at the file's own rate.
    samplerate : int
    """

    count: int = 0
    first: int | None = None
    samplerate: int = 0

    def add(self, x: np.ndarray, offset: int) -> np.ndarray:
        """Count and zero the non-finite frames of block ``x`` (shape (m, channels))
        that starts at frame ``offset``; returns the block (repaired in place)."""
        bad = ~np.isfinite(x)
        if bad.any():
            rows = bad.any(axis=1)
            if self.first is None:
                self.first = offset + int(np.argmax(rows))
            self.count += int(rows.sum())
            x[bad] = 0.0
        return x

    def warning(self) -> str | None:
        if not self.count or self.first is None:  # first is set with the first count
            return None
        at = f"{self.first / self.samplerate:.3f} s" if self.samplerate else f"sample {self.first}"
        return (f"the audio has {self.count} non-finite sample{'s' * (self.count != 1)} (NaN or infinity), "
                f"the first at {at} (sample {self.first}); they were replaced by silence")


@dataclass
class Downmix:
    """Channels mixed to mono: their mean, unless they cancel out in it (one channel
    inverted: a microphone wired the other way round, a polarity flip in the editor; the
    mean is then near silence and the analysis finds no speech). Then a stereo file's
    difference of the two channels is used, and of more channels the loudest one.

    Decided once, at the first block with sound in it, so that the whole file is mixed
    the same way.

    Attributes
    ----------
    fallback : str or None
        ``"difference"`` or ``"channel N"`` (1-based) when the mean was not used.
    cancel_db : float
        How far below its channels the mean was, in dB (when not used).
    """

    #: The mean this far (or more) below the channels' level counts as cancelled.
    CANCELLED_DB = 20.0
    #: Below this level (RMS, full scale 1) a block is silence and decides nothing.
    FLOOR = 1e-4

    fallback: str | None = None
    cancel_db: float = 0.0
    _decided: bool = False
    _channel: int = 0

    def mix(self, x: np.ndarray) -> np.ndarray:
        """Block ``x`` (shape (m, channels), float32) as mono, shape (m,)."""
        if x.shape[1] == 1:
            return x[:, 0]
        mean = x.mean(axis=1, dtype=np.float32)
        if not self._decided:
            levels = np.sqrt(np.mean(np.square(x, dtype=np.float64), axis=0))
            if levels.max() > self.FLOOR:
                self._decided = True
                ratio = float(np.sqrt(np.mean(np.square(mean, dtype=np.float64)))) / float(levels.mean())
                if ratio < 10 ** (-self.CANCELLED_DB / 20):
                    self.cancel_db = -20 * np.log10(max(ratio, 1e-10))
                    self._channel = int(np.argmax(levels))
                    self.fallback = "difference" if x.shape[1] == 2 else f"channel {self._channel + 1}"
        if self.fallback is None:
            return mean
        if x.shape[1] == 2:
            return ((x[:, 0] - x[:, 1]) * np.float32(0.5)).astype(np.float32)
        return np.ascontiguousarray(x[:, self._channel])

    def warning(self) -> str | None:
        if self.fallback is None:
            return None
        what = "the difference of the two channels" if self.fallback == "difference" else f"{self.fallback}, the loudest,"
        return (f"the audio's channels cancel out when mixed to mono (the mix is {self.cancel_db:.0f} dB below them: "
                f"one channel is inverted?); {what} is analysed instead")


def check_audio(path: str | os.PathLike[str]) -> AudioInfo:
    """Open an audio file's header and check that it can be analysed.

    Raises
    ------
    UserError
        Missing, empty, corrupt or unsupported file; no samples; a sample rate outside
        8 kHz .. 192 kHz.
    """
    info = audio_info(path)
    if info.frames <= 0:
        raise UserError("audio file has no samples", file=info.path)
    from animatronic.limits import MAX_DURATION_S

    if info.duration > MAX_DURATION_S:
        raise UserError(f"the audio lasts {info.duration / 3600:.1f} hours; the longest show is {MAX_DURATION_S / 3600:g} hours",
                        file=info.path)
    if not MIN_SR <= info.samplerate <= MAX_SR:
        raise UserError(
            f"sample rate {info.samplerate} Hz is not supported (expected {MIN_SR // 1000}..{MAX_SR // 1000} kHz)",
            file=info.path,
        )
    return info


def audio_hash(path: str | os.PathLike[str]) -> str:
    """SHA-256 of the file's bytes (memoised per path, size and modification time)."""
    from animatronic.fileio import file_sha256

    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    h = _hash_memo.get(key)
    if h is None:
        h = _hash_memo[key] = file_sha256(p)
    return h


def stream_audio(
    path: str | os.PathLike[str],
    *,
    sr: int = ANALYSIS_SR,
    block_s: float = 20.0,
    progress: Progress | None = None,
    repairs: NonFinite | None = None,
    downmix: Downmix | None = None,
) -> Iterator[np.ndarray]:
    """Yield the file as mono float32 blocks at ``sr``.

    Channels are averaged (see :class:`Downmix`: ``downmix`` says how); the resampler (soxr) runs as a stream, so block edges are
    seamless. Blocks are about ``block_s`` seconds long (the last is shorter). NaN and
    infinite samples (a float file can hold them) are replaced by silence and counted in
    ``repairs``; a file with no finite sample at all is refused.

    Yields
    ------
    np.ndarray, shape=(m,), dtype=float32

    Raises
    ------
    UserError
        See :func:`check_audio`; also a file that turns out corrupt while decoding, or
        one whose samples are all NaN or infinite.
    """
    import soundfile as sf
    import soxr

    info = check_audio(path)
    total = info.duration
    native = max(1, int(block_s * info.samplerate))
    rs = None if info.samplerate == sr else soxr.ResampleStream(info.samplerate, sr, 1, dtype="float32", quality="HQ")
    done = 0
    fixed = repairs if repairs is not None else NonFinite()
    fixed.samplerate = info.samplerate
    mixer = downmix if downmix is not None else Downmix()
    try:
        with sf.SoundFile(str(info.path)) as fh:
            while True:
                x = fixed.add(fh.read(native, dtype="float32", always_2d=True), done)
                last = len(x) < native
                if last and fixed.count and fixed.count >= done + len(x):
                    raise UserError("every sample of the audio file is NaN or infinite", file=info.path)
                mono = mixer.mix(x)
                done += len(x)
                out = mono if rs is None else rs.resample_chunk(mono, last=last)
                if len(out):
                    yield np.ascontiguousarray(out, dtype=np.float32)
                if progress is not None:
                    progress(done / info.samplerate, total)
                if last:
                    break
    except (sf.LibsndfileError, RuntimeError) as exc:
        raise UserError(f"audio file is corrupt after {done / info.samplerate:.1f} s ({exc})", file=info.path) from None


def read_audio(path: str | os.PathLike[str], *, sr: int = ANALYSIS_SR) -> np.ndarray:
    """The whole file as one mono float32 array at ``sr`` (for short files and tests)."""
    blocks = list(stream_audio(path, sr=sr))
    return np.concatenate(blocks) if blocks else np.zeros(0, np.float32)
