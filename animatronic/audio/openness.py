"""A learned jaw opening: a small neural network from the per-frame features to how open
the mouth is.

Hand-made rules (loudness × an F1 estimate × the mouth class) follow espeak-ng well but
real voices less so: level, bandwidth, speaking rate and the speaker all move the rules'
thresholds. This model reads the features that the rules read — loudness re the phrase
and the file, periodicity, the LPC and cepstral formant estimates, spectral tilt and the
1–3 kHz closure dip, band ratios, onsets and the rule-based mouth class — and the spectral
shape (the cepstrum of 16 mel bands of 100–3800 Hz less its mean over the file's speech)
and how far each part of the spectrum stands above its own floor (a music bed, room
noise), at nine offsets from 100 ms before to 100 ms after each frame, and gives the
opening 0..1 through one hidden layer of ``tanh`` units. Every input is relative (to the
phrase, the file, the speaker's own vowels or the floor), so level and bandwidth do not
matter.

The weights (about 70 kB, :data:`MODEL_PATH`) were fitted by ``bench/train_jaw.py`` on
espeak-ng voices (eight voice variants at 130–200 words a minute, texts other than the
tests'), the real-speech development prompts of issue 10, both again over synthetic music
(other keys and tempi than the tests'), and music alone; nothing is downloaded and the
held-out prompts were never used. Plain numpy at run time: a few microseconds a frame.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from animatronic.audio.features import Features

__all__ = ["MODEL_PATH", "OFFSETS", "N_BASE", "N_CEPS", "HEARD_FRAMES", "HEARD_DB", "heard", "frame_inputs", "design", "predict", "load_model"]

#: The shipped weights.
MODEL_PATH = Path(__file__).with_name("openness.npz")

#: Context: the inputs of these frames around each frame (10 ms a frame).
OFFSETS: tuple[int, ...] = (-10, -6, -3, -1, 0, 1, 3, 6, 10)

#: Cepstral coefficients of the mel bands (c1 ... c_N_CEPS; c0 is the level).
N_CEPS = 8
#: Inputs per frame (see :func:`frame_inputs`).
N_BASE = 24 + N_CEPS + 8


#: Speech-gate dilation (frames) of :func:`heard` (0: the speech gate alone).
HEARD_FRAMES = 15
#: ... and only frames within this many dB of the file's speech level.
HEARD_DB = 25.0


def heard(f: Features) -> np.ndarray:
    """Frames the model reads in full and may open the jaw on; shape=(n,), dtype=bool.

    The speech gate, widened by :data:`HEARD_FRAMES` where the level is within
    :data:`HEARD_DB` of the speech: over a music bed the quieter vowels of a word fall
    under the gate.
    """
    speech = f["speech"] > 0
    if HEARD_FRAMES <= 0:
        return speech
    from scipy import ndimage

    near = ndimage.maximum_filter1d(speech.astype(np.uint8), 2 * HEARD_FRAMES + 1) > 0
    return speech | (near & (f["loudness_db"] > f.speech_db - HEARD_DB))


@lru_cache(maxsize=1)
def _dct() -> np.ndarray:
    """DCT-II rows 1..N_CEPS over the mel bands, shape=(N_MEL, N_CEPS)."""
    from animatronic.audio.features import N_MEL

    j = np.arange(N_MEL)
    return (np.cos(np.pi * np.outer(np.arange(1, N_CEPS + 1), j + 0.5) / N_MEL).T * np.sqrt(2.0 / N_MEL)).astype(np.float32)


def frame_inputs(f: Features, cls: np.ndarray) -> np.ndarray:
    """The model's inputs of every frame, all level- and bandwidth-free.

    The rules' features (loudness re the file and the neighbourhood, the speech and
    voicing gates, periodicity, the formant estimates, centroid re the speaker's vowels,
    flatness, band ratios, the closure dip, onsets), the spectral shape (cepstrum of the
    100–3800 Hz mel bands less its mean over the file's speech: the channel and the
    speaker's average cancel), how far each pair of mel bands stands above its own floor
    (the quietest within ±1 s: a steady music bed or room noise) and the rule class.

    Parameters
    ----------
    f : Features
    cls : np.ndarray, shape=(n,), dtype=int8
        The rule-based mouth classes (:func:`animatronic.audio.mouth.classify`).

    Returns
    -------
    np.ndarray, shape=(n, N_BASE), dtype=float32
    """
    from scipy import ndimage

    from animatronic.audio.features import MEL_COLUMNS
    from animatronic.audio.mouth import _dip

    db = f["loudness_db"]
    speech, voiced = f["speech"], f["voiced"]
    rel_file = np.clip((db - f.speech_db) / 30.0, -2.0, 0.5)
    rel_local = np.clip((db - ndimage.maximum_filter1d(db, 51, mode="nearest")) / 30.0, -2.0, 0.0)  # re the loudest within ±250 ms
    mid_db = db + f["mid_ratio_db"]
    depth = _dip(mid_db, 12, around=np.where(speech > 0, mid_db, mid_db.min(initial=-120.0)))
    v = (speech > 0) & (voiced > 0)
    vowel_centroid = float(np.median(f["centroid_hz"][v])) if v.sum() >= 10 else 1500.0
    onset = f["onset"]
    on95 = float(np.percentile(onset, 95)) + 1e-6 if len(onset) else 1.0
    cols = [
        f["envelope"], rel_file, rel_local, speech, voiced, f["periodicity"], f["openness"],
        f["f1_hz"] / 1000.0 * voiced, f["f2_hz"] / 3000.0 * voiced,
        np.clip(np.log2(np.maximum(f["centroid_hz"], 1.0) / vowel_centroid), -3.0, 3.0), np.clip(f["flatness"], 0.0, 1.0),
        np.clip((f["low_db"] - db) / 20.0, -3.0, 1.0), np.clip(f["mid_ratio_db"] / 20.0, -3.0, 1.0),
        np.clip(f["nasal_ratio_db"] / 20.0, -3.0, 1.0), np.clip(f["hf_ratio_db"] / 20.0, -3.0, 1.0),
        np.clip(depth / 20.0, -2.0, 2.0), np.clip(onset / on95, 0.0, 3.0),
    ]
    mel = np.column_stack([f[c] for c in MEL_COLUMNS])
    ceps = mel @ _dct()
    sp_gate = speech > 0
    mu = ceps[sp_gate].mean(axis=0) if sp_gate.sum() >= 10 else ceps.mean(axis=0) if len(ceps) else np.zeros(N_CEPS, np.float32)
    cols += list(np.clip((ceps - mu) / 10.0, -4.0, 4.0).T)
    # Far from speech only the level columns speak: the spectrum of near-silence depends
    # on the recording's noise floor (and so on its level), not on the mouth.
    sp = heard(f)
    cols = cols[:5] + [np.where(sp, c, 0.0) for c in cols[5:]]
    pairs = 0.5 * (mel[:, 0::2] + mel[:, 1::2])
    floor = ndimage.minimum_filter1d(ndimage.uniform_filter1d(pairs, 5, axis=0, mode="nearest"), 201, axis=0, mode="nearest")
    cols += list(np.clip((pairs - floor) / 20.0, 0.0, 2.5).T)
    onehot = np.eye(7, dtype=np.float32)[np.asarray(cls, np.int64)]
    return np.column_stack(cols + [onehot]).astype(np.float32)


def design(f: Features, cls: np.ndarray) -> np.ndarray:
    """:func:`frame_inputs` at every offset of :data:`OFFSETS` (edges repeated), and a 1.

    Returns
    -------
    np.ndarray, shape=(n, N_BASE * len(OFFSETS) + 1), dtype=float32
    """
    x = frame_inputs(f, cls)
    n = len(x)
    idx = np.arange(n)
    parts = [x[np.clip(idx + o, 0, max(n - 1, 0))] for o in OFFSETS]
    return np.concatenate(parts + [np.ones((n, 1), np.float32)], axis=1)


@lru_cache(maxsize=1)
def load_model(path: Path = MODEL_PATH) -> dict[str, np.ndarray]:
    """The weights: input mean ``mu`` and scale ``sd``, ``W1``, ``b1``, ``W2``, ``b2``."""
    with np.load(path) as z:
        return {k: z[k].astype(np.float32) for k in ("mu", "sd", "W1", "b1", "W2", "b2")}


def mlp(model: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """The network's output for a design matrix, shape=(n,)."""
    z = (x - model["mu"]) / model["sd"]
    return np.tanh(z @ model["W1"] + model["b1"]) @ model["W2"] + model["b2"][0]


def predict(f: Features, cls: np.ndarray, model: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """Jaw opening 0..1 of every frame.

    Returns
    -------
    np.ndarray, shape=(n,), dtype=float32
    """
    if len(f) == 0:
        return np.zeros(0, np.float32)
    from animatronic.audio.features import one_blas_thread

    m = load_model() if model is None else model
    with one_blas_thread():
        return np.clip(mlp(m, design(f, cls)), 0.0, 1.0).astype(np.float32)
