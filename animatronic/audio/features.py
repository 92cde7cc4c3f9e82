"""Speech features on a 100 Hz frame grid, computed as whole arrays.

One short-time spectrum (40 ms Hann window, 10 ms hop, at 16 kHz) gives every spectral
feature; pitch comes from ``librosa.yin`` at 4 kHz (fast; ``pyin`` is 30 times slower).
Long files are analysed in blocks with enough context on either side that the result
is the same as for the whole file at once; only the 100 Hz feature arrays are kept, so
a two-hour file needs a few tens of MB.

Frame ``i`` is centred on ``t = i / FEATURE_RATE`` seconds. The columns:

============== =====================================================================
loudness_db    energy in the voice band 100–4000 Hz (dB, full scale ≈ 0)
envelope       loudness scaled to 0..1 against the local speech level (the loudest speech
               within ±1 s, but at least the file's level − 20 dB), so a quiet phrase still
               opens the mouth
speech         1 where someone speaks (above the noise gate), else 0
voiced         1 for voiced frames (periodic, with hysteresis; see ``periodicity``)
periodicity    peak of the normalised autocorrelation at 2–16.7 ms lags (60–500 Hz) of the
               100–4000 Hz band: ~1 for a steady voice, ~0 for noise; level and bandwidth
               do not change it
f0_hz          pitch of voiced frames (``librosa.yin``), 0 elsewhere
onset          spectral flux of a 40-band log-mel spectrum (onset strength)
centroid_hz    spectral centroid 100–8000 Hz
flatness       spectral flatness 100–8000 Hz (0 tonal .. 1 noise)
low_db         energy in 200–1000 Hz, the first-formant region (dB)
hf_ratio_db    energy 4–8 kHz over the voice band (dB): fricatives are high
nasal_ratio_db energy 100–400 Hz over the voice band (dB): nasal murmur is high
mid_ratio_db   energy 1–3 kHz over the voice band (dB): low in closures
f1_hz, f2_hz   peaks of the cepstrally smoothed spectrum in 250–1000 / 900–2800 Hz
openness       jaw-openness estimate 0..1 from the F1 of an order-10 LPC model of the
               0–4 kHz band (F1 rises as the jaw opens; telephone audio has that band too)
nucleus        1 on syllable nuclei (envelope peaks in voiced speech)
stress         0..1 on nuclei: loudness and pitch above their neighbourhood
pause          1 in pauses of at least 150 ms
phrase_end     1 on the last speech frame before a pause of at least 250 ms
question       1 on phrase ends whose pitch rises (a question's intonation)
mel0_db ...    energy of 16 mel bands 100–3800 Hz (dB): the spectral shape of the voice
mel15_db       band, which the learned jaw opening reads (``animatronic.audio.openness``)
============== =====================================================================
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from animatronic.audio.load import ANALYSIS_SR, Progress, stream_audio
from animatronic.signal import runs as _runs  # start/end (exclusive) of the runs of True, shape=(k, 2)

__all__ = [
    "FEATURE_RATE",
    "FEATURE_VERSION",
    "RAW_COLUMNS",
    "COLUMNS",
    "Features",
    "features_from_array",
    "features_from_file",
    "derive",
]

#: Feature frames per second.
FEATURE_RATE = 100
#: Bumped whenever the analysis changes, so cached features are recomputed.
FEATURE_VERSION = 7  # 6: channels that cancel in the mean (one inverted) are not mixed to silence; 7: mel bands

_HOP = ANALYSIS_SR // FEATURE_RATE  # 160 samples
_WIN = 640  # 40 ms: long enough for the autocorrelation of 60 Hz voices
_NFFT = 1024
_CTX = 7 * _HOP  # context either side of a block: > half of every window used
_BLOCK = 30 * ANALYSIS_SR  # 30 s blocks (a multiple of the hop)
_YIN_SR = 4_000
_YIN_FRAME = 160  # 40 ms
_FMIN, _FMAX = 60.0, 500.0

#: Mel bands of the spectral-shape columns ``mel0_db`` ... (100–3800 Hz: telephone audio has them too).
N_MEL = 16
MEL_COLUMNS: tuple[str, ...] = tuple(f"mel{k}_db" for k in range(N_MEL))
RAW_COLUMNS: tuple[str, ...] = (
    "loudness_db", "f0_raw", "periodicity", "onset", "centroid_hz", "flatness", "low_db",
    "hf_ratio_db", "nasal_ratio_db", "mid_ratio_db", "f1_hz", "f2_hz", "f1_lpc_hz", *MEL_COLUMNS,
)
COLUMNS: tuple[str, ...] = (
    "loudness_db", "envelope", "speech", "voiced", "periodicity", "f0_hz", "onset", "centroid_hz", "flatness",
    "low_db", "hf_ratio_db", "nasal_ratio_db", "mid_ratio_db", "f1_hz", "f2_hz", "openness",
    "nucleus", "stress", "pause", "phrase_end", "question", *MEL_COLUMNS,
)


@dataclass
class Features:
    """Per-frame features of one recording.

    Attributes
    ----------
    columns : dict of str to np.ndarray, shape=(n,), dtype=float32
        See the module docstring; frame ``i`` is at ``i / rate`` s.
    rate : float
        Frames per second (:data:`FEATURE_RATE`).
    duration : float
        Length of the audio in seconds.
    speech_db : float
        The file's speech level (95th percentile of loudness in speech), dB.
    hf_vowel_db : float
        The speaker's typical ``hf_ratio_db`` on vowels (breathy voices are high).
    warnings : list of str
        Things about the audio worth telling the user (clipping, silence, ...).
    """

    columns: dict[str, np.ndarray]
    rate: float
    duration: float
    speech_db: float = 0.0
    hf_vowel_db: float = -30.0
    warnings: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.columns["loudness_db"])

    @property
    def t(self) -> np.ndarray:
        """Frame times in seconds, shape=(n,)."""
        return np.arange(len(self)) / self.rate


# -- frame-level analysis ----------------------------------------------------------------


@lru_cache(maxsize=1)
def _filters() -> tuple[np.ndarray, np.ndarray, np.float32]:
    import librosa

    freqs = librosa.fft_frequencies(sr=ANALYSIS_SR, n_fft=_NFFT)
    mel = librosa.filters.mel(sr=ANALYSIS_SR, n_fft=_NFFT, n_mels=40, fmin=60.0, fmax=7600.0).astype(np.float32)
    win = librosa.filters.get_window("hann", _WIN, fftbins=True)
    norm = np.float32(np.sum(win) ** 2 / 4.0)  # a full-scale sine has 0 dB in its band
    return freqs.astype(np.float32), mel, norm


@lru_cache(maxsize=1)
def _mel_voice() -> np.ndarray:
    """The :data:`N_MEL` mel filters of 100–3800 Hz, shape=(n_freq, N_MEL)."""
    import librosa

    fb = librosa.filters.mel(sr=ANALYSIS_SR, n_fft=_NFFT, n_mels=N_MEL, fmin=100.0, fmax=3800.0, norm=None)
    return np.ascontiguousarray(fb.T, dtype=np.float32)


@lru_cache(maxsize=1)
def _acf_setup() -> tuple[np.ndarray, np.ndarray, slice]:
    """Voice-band weights of the 0–4 kHz half of the power spectrum, the Hann window's
    own normalised autocorrelation at the lags of 60–500 Hz (to undo its taper), and
    those lags, at 8 kHz (the voice band needs no more)."""
    import librosa

    freqs = _filters()[0][: _LPC_N // 2 + 1]
    band = ((freqs >= 100) & (freqs < 4000)).astype(np.float32)
    win = librosa.filters.get_window("hann", _WIN, fftbins=True).astype(np.float64)
    wac = np.correlate(win, win, mode="full")[_WIN - 1 :]
    sr8 = ANALYSIS_SR // 2
    lags = slice(int(sr8 / _FMAX), int(sr8 / _FMIN) + 1)
    w = (wac / wac[0])[2 * lags.start : 2 * lags.stop : 2].astype(np.float32)
    return band, np.maximum(w, 1e-3), lags


@lru_cache(maxsize=1)
def _band_matrix() -> np.ndarray:
    """Rows: voice 100–4000, low 200–1000, high 4–8 kHz, nasal 100–400, mid 1–3 kHz,
    wide 100–8000 Hz (ones), and the wide band weighted by frequency (for the centroid)."""
    freqs = _filters()[0]
    rows = []
    for lo, hi in ((100, 4000), (200, 1000), (4000, 8000), (100, 400), (1000, 3000), (100, 8000)):
        rows.append(((freqs >= lo) & (freqs < hi)).astype(np.float32))
    rows.append(rows[-1] * freqs)
    return np.stack(rows)


def _bins(freqs: np.ndarray, lo: float, hi: float) -> slice:
    """FFT bins with ``lo <= f < hi`` (the bins are sorted: a slice, no copy)."""
    return slice(int(np.searchsorted(freqs, lo)), int(np.searchsorted(freqs, hi)))


def _db(x: np.ndarray) -> np.ndarray:
    return (10.0 * np.log10(np.maximum(x, 1e-12))).astype(np.float32)


_LPC_ORDER = 10  # 4 formants below 4 kHz and 2 poles for the spectral tilt
_LPC_N = 512  # the 0–4 kHz half of the 1024-point spectrum, as an 8 kHz signal's


@lru_cache(maxsize=1)
def _lpc_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cosines that turn the 0–4 kHz power spectrum into the first autocorrelation lags
    (with pre-emphasis |1 - 0.9 z^-1|^2 and the inverse FFT's edge weights), and the
    cosines and sines that evaluate an LPC polynomial on the same frequency grid."""
    half = _LPC_N // 2 + 1
    w = np.pi * np.arange(half) / (half - 1)
    emph = 1.0 + 0.9**2 - 2.0 * 0.9 * np.cos(w)
    edge = np.full(half, 2.0)
    edge[0] = edge[-1] = 1.0
    k = np.arange(_LPC_ORDER + 1)
    cos_r = (np.cos(np.outer(k, w)) * emph * edge / _LPC_N).astype(np.float32)
    return cos_r, np.cos(np.outer(k, w)).astype(np.float32), (-np.sin(np.outer(k, w))).astype(np.float32)


@lru_cache(maxsize=1)
def _lpc_grid() -> tuple[slice, np.ndarray, np.ndarray, np.ndarray]:
    """The frequencies where F1 is looked for (200–1100 Hz and a bin either side), and the
    cosines and sines that evaluate an LPC polynomial there."""
    half = _LPC_N // 2 + 1
    hz = np.arange(half) * 8000.0 / _LPC_N
    sl = slice(int(np.argmax(hz >= 200.0)) - 1, int(np.flatnonzero(hz <= 1100.0)[-1]) + 2)
    _, cos_e, sin_e = _lpc_tables()
    return sl, hz[sl].astype(np.float32), np.ascontiguousarray(cos_e[:, sl]), np.ascontiguousarray(sin_e[:, sl])


def _lpc_f1(p: np.ndarray) -> np.ndarray:
    """F1 of every frame from an all-pole (LPC) model of the 0–4 kHz spectrum.

    Linear prediction of order 10 on the autocorrelation of the pre-emphasised 0–4 kHz
    power spectrum (what an 8 kHz recording has, so telephone and studio audio get the
    same model); F1 is the first peak of the model's envelope in 200–1100 Hz. Unlike a
    peak of the smoothed spectrum, the model is not drawn to the strong low harmonics of
    a high voice.

    Parameters
    ----------
    p : np.ndarray, shape=(n, n_freq), dtype=float32
        Power spectrum of the 1024-point STFT at 16 kHz, a row per frame.

    Returns
    -------
    np.ndarray, shape=(n,), dtype=float32
    """
    half = _LPC_N // 2 + 1
    cos_r = _lpc_tables()[0]
    # The first lags of the autocorrelation (the inverse FFT of the pre-emphasised power
    # spectrum), as one matrix product: only 11 of its 512 lags are needed.
    r = (p[:, :half] @ cos_r.T).astype(np.float64)
    lag = np.exp(-0.5 * (2 * np.pi * 60.0 / 8000.0 * np.arange(_LPC_ORDER + 1)) ** 2)  # 60 Hz lag window
    r = r * lag
    r[:, 0] = r[:, 0] * 1.0001 + 1e-12
    # Levinson-Durbin over all frames at once.
    m = r.shape[0]
    a = np.zeros((m, _LPC_ORDER + 1))
    a[:, 0] = 1.0
    err = r[:, 0].copy()
    for i in range(1, _LPC_ORDER + 1):
        k = -(a[:, :i] * r[:, i:0:-1]).sum(axis=1) / err
        a[:, 1 : i + 1] = a[:, 1 : i + 1] + k[:, None] * a[:, i - 1 :: -1][:, :i]
        err = err * (1.0 - k * k)
    a32 = a.astype(np.float32)
    # The model's envelope is 1 / |A|^2, so its peaks are the minima of |A|^2 (no log), and
    # only the 200–1100 Hz bins (and their neighbours) are evaluated.
    _, hz, cos_e, sin_e = _lpc_grid()
    g = (a32 @ cos_e) ** 2 + (a32 @ sin_e) ** 2 + 1e-12
    peak = np.zeros_like(g, dtype=bool)
    peak[:, 1:-1] = (g[:, 1:-1] < g[:, :-2]) & (g[:, 1:-1] <= g[:, 2:])
    band = (hz >= 200.0) & (hz <= 1100.0)
    in1 = peak & band
    k1 = np.where(in1.any(axis=1), np.argmax(in1, axis=1), np.argmin(np.where(band, g, np.inf), axis=1))
    return hz[k1]


@lru_cache(maxsize=1)
def _window() -> np.ndarray:
    import librosa

    return librosa.filters.get_window("hann", _WIN, fftbins=True).astype(np.float32)


@lru_cache(maxsize=1)
def _smoothing() -> tuple[slice, slice, np.ndarray]:
    """The log-spectrum smoothing across frequency of F1/F2 as a matrix: a Gaussian of 5
    bins (``scipy.ndimage.gaussian_filter1d``, edges repeated) from the 100–3000 Hz bins to
    the 250–2800 Hz bins where the peaks are looked for; both bin ranges."""
    from scipy import ndimage

    freqs = _filters()[0]
    src = _bins(freqs, 100, 3000)
    dst = _bins(freqs, 250, 2800)
    g = ndimage.gaussian_filter1d(np.eye(src.stop - src.start), 5.0, axis=0, mode="nearest")  # column j: bin j's impulse response
    return src, dst, np.ascontiguousarray(g[dst.start - src.start : dst.stop - src.start].T, dtype=np.float32)


def _segment_features(seg: np.ndarray) -> dict[str, np.ndarray]:
    """Raw features of every frame centred on ``seg[j * hop]``.

    Parameters
    ----------
    seg : np.ndarray, shape=(m,), dtype=float32
        Mono audio at 16 kHz.

    Returns
    -------
    dict of str to np.ndarray, shape=(m // hop + 1,)
    """
    import librosa
    import scipy.fft
    import soxr
    from numpy.lib.stride_tricks import sliding_window_view

    freqs, mel_fb, norm = _filters()
    # The STFT as librosa's (frames centred on j * hop, zero padding, the 40 ms window in
    # the middle of the 1024-point frame), a row per frame. A power spectrum does not depend
    # on where in the frame the windowed samples sit, so each row is the FFT of the 640
    # windowed samples around its centre, zero-padded.
    nfr = 1 + len(seg) // _HOP
    padded = np.concatenate((np.zeros(_WIN // 2, np.float32), seg, np.zeros(_WIN // 2, np.float32)))
    frames = sliding_window_view(padded, _WIN)[: (nfr - 1) * _HOP + 1 : _HOP]
    spec = scipy.fft.rfft(frames * _window(), n=_NFFT, axis=1)
    p = (spec.real**2 + spec.imag**2) / norm  # (n_frames, n_freq) float32
    eps = np.float32(1e-12)

    # Every band sum (and the centroid's weighted sum) in one matrix product.
    sums = p @ _band_matrix().T
    voice, low, hf, nasal, mid, wsum, fsum = (sums + eps).T
    voice_db = _db(voice)
    out: dict[str, np.ndarray] = {
        "loudness_db": voice_db,
        "low_db": _db(low),
        "hf_ratio_db": _db(hf) - voice_db,
        "nasal_ratio_db": _db(nasal) - voice_db,
        "mid_ratio_db": _db(mid) - voice_db,
        "centroid_hz": (fsum / wsum).astype(np.float32),
    }
    wide_sl = _bins(freqs, 100, 8000)
    logw = np.log(p[:, wide_sl] + eps)
    out["flatness"] = (np.exp(logw.mean(axis=1)) / (wsum / (wide_sl.stop - wide_sl.start))).astype(np.float32)

    # Formant-like peaks of the log spectrum smoothed across frequency (the smoothing
    # removes most pitch harmonics): F1 in 250–1000 Hz, F2 in 900–2800 Hz; they sort
    # vowels into mouth classes. The jaw's opening grades vowels by an LPC model's F1.
    src, dst, smooth = _smoothing()
    env = logw[:, src.start - wide_sl.start : src.stop - wide_sl.start] @ smooth
    ef = freqs[dst]
    for name, lo, hi in (("f1_hz", 250, 1000), ("f2_hz", 900, 2800)):
        sl = _bins(ef, lo, hi)
        out[name] = ef[sl][np.argmax(env[:, sl], axis=1)].astype(np.float32)
    out["f1_lpc_hz"] = _lpc_f1(p)

    # Periodicity: the autocorrelation is the inverse FFT of the power spectrum (of the
    # 100–4000 Hz voice band, so hum and hiss do not count); its peak over the lags of 60–500 Hz,
    # divided by the window's own taper, is near 1 for a periodic voice.
    band, wac, lags = _acf_setup()
    acf = scipy.fft.irfft(p[:, : len(band)] * band, n=_LPC_N, axis=1)  # (n_frames, lag at 8 kHz)
    out["periodicity"] = np.clip(np.max(acf[:, lags] / wac[None, :], axis=1) / (acf[:, 0] + eps), 0.0, 1.0).astype(np.float32)

    # The spectral shape of the voice band: energy of mel bands 100–3800 Hz (dB).
    bands = _db(p @ _mel_voice() + eps)
    for k, name in enumerate(MEL_COLUMNS):
        out[name] = np.ascontiguousarray(bands[:, k])

    # Onset strength as librosa.onset.onset_strength has it (the mean rise of the 40-band
    # log-mel spectrum since the frame before, 0 on the first frame).
    mel = 10.0 * np.log10(np.maximum(p @ mel_fb.T, np.float32(1e-10)))
    onset = np.zeros(len(p), np.float32)
    onset[1:] = np.maximum(mel[1:] - mel[:-1], 0.0).mean(axis=1)
    out["onset"] = onset

    # Pitch at 4 kHz is plenty for voices (60–500 Hz) and 4× cheaper than at 16 kHz.
    seg4 = soxr.resample(seg, ANALYSIS_SR, _YIN_SR, quality="LQ")
    f0 = librosa.yin(seg4, fmin=_FMIN, fmax=_FMAX, sr=_YIN_SR, frame_length=_YIN_FRAME, hop_length=_HOP * _YIN_SR // ANALYSIS_SR, center=True, pad_mode="constant")
    n = p.shape[0]
    f0 = f0[:n] if len(f0) >= n else np.pad(f0, (0, n - len(f0)), mode="edge")
    out["f0_raw"] = f0.astype(np.float32)
    return out


def one_blas_thread() -> contextlib.AbstractContextManager[object]:
    """A context in which numpy's BLAS runs on one thread.

    The analysis multiplies thin matrices (frames × a few hundred bins by a few dozen
    columns): BLAS threads cost more to wake and synchronise than they save, and on a busy
    machine they spin, so the analysis took twice the CPU time with them.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _raw_features(blocks, *, block: int = _BLOCK) -> tuple[dict[str, np.ndarray], int, float]:
    """Raw features of a stream of 16 kHz blocks; also the sample count and clipped share."""
    with one_blas_thread():
        return _raw_features_1(blocks, block=block)


def _raw_features_1(blocks, *, block: int) -> tuple[dict[str, np.ndarray], int, float]:
    parts: dict[str, list[np.ndarray]] = {k: [] for k in RAW_COLUMNS}
    buf = np.zeros(_CTX, np.float32)  # the file starts after zeros, as center=True would pad
    total = 0
    clipped = 0
    k0 = _CTX // _HOP

    def emit(seg: np.ndarray, nframes: int) -> None:
        f = _segment_features(seg)
        for k in RAW_COLUMNS:
            parts[k].append(f[k][k0 : k0 + nframes])

    for chunk in blocks:
        total += len(chunk)
        clipped += int(np.count_nonzero(np.abs(chunk) >= 0.999))
        buf = np.concatenate((buf, chunk))
        while len(buf) >= _CTX + block + _CTX:
            emit(buf[: _CTX + block + _CTX], block // _HOP)
            buf = buf[block:]
    rest = len(buf) - _CTX
    emit(np.concatenate((buf, np.zeros(_CTX, np.float32))), rest // _HOP + 1)
    cols = {k: np.concatenate(v) if v else np.zeros(0, np.float32) for k, v in parts.items()}
    return cols, total, clipped / max(total, 1)


# -- whole-file features -----------------------------------------------------------------


def _fill_short(mask: np.ndarray, value: bool, shorter_than: int) -> np.ndarray:
    """Set runs of ``value`` shorter than ``shorter_than`` frames to ``not value``."""
    out = mask.copy()
    r = _runs(mask == value)
    short = r[(r[:, 1] - r[:, 0]) < shorter_than]
    delta = np.zeros(len(mask) + 1, np.int64)
    np.add.at(delta, short[:, 0], 1)
    np.add.at(delta, short[:, 1], -1)
    out[np.cumsum(delta[:-1]) > 0] = not value
    return out


def _with_core(mask: np.ndarray, core: np.ndarray) -> np.ndarray:
    """The runs of ``mask`` that contain at least one ``core`` frame."""
    r = _runs(mask)
    if not len(r):
        return mask.copy()
    c = np.concatenate(([0], np.cumsum(core & mask)))
    keep = r[c[r[:, 1]] > c[r[:, 0]]]
    out = np.zeros(len(mask), bool)
    delta = np.zeros(len(mask) + 1, np.int64)
    np.add.at(delta, keep[:, 0], 1)
    np.add.at(delta, keep[:, 1], -1)
    out[np.cumsum(delta[:-1]) > 0] = True
    return out


def derive(raw: dict[str, np.ndarray], *, duration: float, clipped: float = 0.0, samplerate: int | None = None) -> Features:
    """Whole-file features from the raw frame features (levels, voicing, syllables, pauses).

    Parameters
    ----------
    raw : dict of str to np.ndarray, shape=(n,)
        The :data:`RAW_COLUMNS`.
    duration : float
        Seconds of audio.
    clipped : float
        Share of samples at full scale.
    samplerate : int, optional
        The file's own sample rate (for a warning about narrow-band audio).
    """
    from scipy import ndimage, signal

    n = len(raw["loudness_db"])
    warnings: list[str] = []
    db = raw["loudness_db"].astype(np.float32)
    floor = float(np.percentile(db, 10)) if n else -120.0
    peak = float(db.max()) if n else -120.0
    above = db[db > floor + 10.0]
    ref = float(np.percentile(above if len(above) > 0.05 * n else db, 95)) if n else -120.0

    silent = peak < -70.0
    if silent:
        warnings.append(f"no speech found: the audio is silent (peak level {peak:.0f} dB); the mouth stays closed")
    if clipped > 0.001:
        warnings.append(f"the audio is clipped ({100 * clipped:.1f} % of samples at full scale); levels may be off")
    if samplerate is not None and samplerate < 16_000:
        warnings.append(f"the audio is sampled at {samplerate} Hz: nothing above {samplerate // 2} Hz, so fricatives are detected less well")

    range_db = 30.0
    # The local speech level: the loudest frame within ±1 s (about a phrase), but never
    # below the file's level − 20 dB (so a long silence does not blow up its noise).
    local_ref = np.maximum(ndimage.maximum_filter1d(db, 2 * FEATURE_RATE + 1, mode="nearest"), ref - 20.0)
    envelope = np.clip((db - (local_ref - range_db)) / range_db, 0.0, 1.0).astype(np.float32)
    gate = max(ref - 35.0, min(floor + 6.0, ref - 6.0), -75.0)
    speech = (db > gate) & (not silent)
    speech = _fill_short(speech, True, 4)  # blips under 40 ms are not speech
    speech = _fill_short(speech, False, 4)  # nor are gaps under 40 ms pauses
    if ref - floor < 6.0 and not silent:
        warnings.append("the audio has no quiet parts (a steady tone or noise?): no pauses found")

    hf = raw["hf_ratio_db"]
    f0r = raw["f0_raw"]
    # The speaker's own high-band level on loud (vowel) frames: breathy voices have far
    # more energy at 4–8 kHz than others, so voicing and fricatives are judged against it.
    loud = speech & (envelope > 0.7)
    hf_vowel = float(np.median(hf[loud])) if loud.sum() >= 10 else -30.0
    hf_vowel = min(max(hf_vowel, -40.0), -8.0)
    # Voicing from periodicity with hysteresis: a stretch above 0.45 is voiced when it
    # reaches 0.6 somewhere (Praat's voicing threshold is 0.45), so the voice does not
    # drop out inside a vowel; gaps under 30 ms inside voicing are voiced too.
    per = raw["periodicity"]
    voiced = _with_core(speech & (per >= 0.45), per >= 0.6)
    voiced = _fill_short(voiced, False, 3) & speech
    voiced = _fill_short(voiced, True, 3)
    f0 = np.where(voiced, f0r, 0.0).astype(np.float32)

    f1 = raw["f1_lpc_hz"]
    openness = np.where(voiced, np.clip((f1 - 250.0) / 500.0, 0.0, 1.0), 0.0).astype(np.float32)

    pause = _fill_short(~speech, True, 15)  # pauses are >= 150 ms
    phrase_end = np.zeros(n, np.float32)
    question = np.zeros(n, np.float32)
    semis = np.where(f0 > 0, 12.0 * np.log2(np.maximum(f0, 1.0) / 100.0), np.nan)
    # The end of the file ends a phrase too.
    tail_pause = _runs(~speech)
    ends = [(a, b) for a, b in _runs(pause) if b - a >= 25 and a > 0]
    if len(tail_pause) and tail_pause[-1, 1] == n and tail_pause[-1, 0] > 0 and (not ends or ends[-1][1] != n):
        ends.append((int(tail_pause[-1, 0]), n))
    elif n and speech[-1]:
        ends.append((n, n))
    for a, b in ends:
        if a > 0:
            phrase_end[a - 1] = 1.0
            # A question's pitch rises at the end: the last voiced 100 ms well above the
            # lowest point of the 500 ms before.
            tail = semis[max(0, a - 60) : a]
            tail = tail[np.isfinite(tail)]
            if len(tail) >= 15:
                end = float(np.median(tail[-10:]))
                low = float(np.percentile(tail[:-10], 10))
                if end - low >= 2.5:
                    question[a - 1] = 1.0

    # Syllable nuclei: peaks of the smoothed envelope in voiced speech.
    env_s = ndimage.gaussian_filter1d(envelope, 2.0)
    peaks, props = signal.find_peaks(np.where(voiced, env_s, 0.0), prominence=0.06, distance=10)
    nucleus = np.zeros(n, np.float32)
    nucleus[peaks] = 1.0
    stress = np.zeros(n, np.float32)
    if len(peaks):
        # Louder and higher than the other syllables within ±1.5 s: 0.5 is average.
        w = 3 * FEATURE_RATE + 1
        st = ndimage.maximum_filter1d(np.nan_to_num(semis, nan=-99.0), 7)[peaks]
        st = np.where(st > -90.0, st, np.nan)
        cnt = ndimage.uniform_filter1d(nucleus.astype(np.float64), w, mode="constant")[peaks] * w
        loud_sum = np.zeros(n)
        loud_sum[peaks] = db[peaks]
        loud_mu = ndimage.uniform_filter1d(loud_sum, w, mode="constant")[peaks] * w / np.maximum(cnt, 1)
        pitch_sum = np.zeros(n)
        pitch_cnt = np.zeros(n)
        okp = np.isfinite(st)
        pitch_sum[peaks[okp]] = st[okp]
        pitch_cnt[peaks[okp]] = 1.0
        pitch_mu = ndimage.uniform_filter1d(pitch_sum, w, mode="constant")[peaks] / np.maximum(
            ndimage.uniform_filter1d(pitch_cnt, w, mode="constant")[peaks], 1e-9)
        z = (db[peaks] - loud_mu) / 3.0 + np.where(okp, (st - pitch_mu) / 2.0, 0.0)
        stress[peaks] = 1.0 / (1.0 + np.exp(-2.0 * z))

    cols = {
        "loudness_db": db,
        "envelope": envelope,
        "speech": speech.astype(np.float32),
        "voiced": voiced.astype(np.float32),
        "periodicity": raw["periodicity"],
        "f0_hz": f0,
        "onset": raw["onset"],
        "centroid_hz": raw["centroid_hz"],
        "flatness": raw["flatness"],
        "low_db": raw["low_db"],
        "hf_ratio_db": raw["hf_ratio_db"],
        "nasal_ratio_db": raw["nasal_ratio_db"],
        "mid_ratio_db": raw["mid_ratio_db"],
        "f1_hz": raw["f1_hz"],
        "f2_hz": raw["f2_hz"],
        "openness": openness,
        "nucleus": nucleus,
        "stress": stress.astype(np.float32),
        "pause": pause.astype(np.float32),
        "phrase_end": phrase_end,
        "question": question,
        **{k: raw[k] for k in MEL_COLUMNS},
    }
    cols = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in cols.items()}
    return Features(columns=cols, rate=float(FEATURE_RATE), duration=duration, speech_db=ref, hf_vowel_db=hf_vowel, warnings=warnings)


def features_from_array(y: np.ndarray, sr: int) -> Features:
    """Features of audio in memory (mono or ``(n, channels)``; any sample rate).

    Parameters
    ----------
    y : np.ndarray, shape=(n,) or (n, channels)
    sr : int
    """
    import soxr

    y = np.asarray(y)
    x = y.astype(np.float32) / np.float32(np.iinfo(y.dtype).max) if y.dtype.kind in "iu" else y.astype(np.float32)
    if x.ndim == 2:
        from animatronic.audio.load import Downmix

        x = Downmix().mix(x)
    duration = len(x) / sr
    if sr != ANALYSIS_SR:
        x = soxr.resample(x, sr, ANALYSIS_SR, quality="HQ").astype(np.float32)
    raw, total, clipped = _raw_features(iter([x]))
    return derive(raw, duration=duration, clipped=clipped, samplerate=sr)


def features_from_file(path: str | os.PathLike[str], *, progress: Progress | None = None) -> Features:
    """Features of an audio file, streamed in blocks (bounded memory). No cache: see
    :func:`animatronic.audio.cache.cached_features`."""
    from animatronic.audio.load import Downmix, NonFinite, check_audio

    info = check_audio(path)
    repairs, downmix = NonFinite(), Downmix()
    raw, total, clipped = _raw_features(stream_audio(path, progress=progress, repairs=repairs, downmix=downmix))
    f = derive(raw, duration=info.duration, clipped=clipped, samplerate=info.samplerate)
    for w in (downmix.warning(), repairs.warning()):
        if w is not None:
            f.warnings.insert(0, w)
    return f
