"""A learned jaw opening: a tiny neural network from the per-frame features to how open
the mouth is.

Hand-made rules (loudness × an F1 estimate × the mouth class) follow espeak-ng well but
real voices less so: level, bandwidth, speaking rate and the speaker all move the rules'
thresholds. This model reads the same features that the rules read — loudness re the
phrase and the file, periodicity, the LPC and cepstral formant estimates, spectral tilt
and the 1–3 kHz closure dip, band ratios, onsets and the rule-based mouth class — at nine
offsets from 100 ms before to 100 ms after each frame, and gives the opening 0..1 through
one hidden layer of ``tanh`` units. Every input is relative (to the phrase, the file or
the speaker's own vowels), so level and bandwidth do not matter.

The weights (a few kB, :data:`MODEL_PATH`) were fitted by ``bench/train_jaw.py`` on
espeak-ng voices (eight voice variants at 130–200 words a minute, texts other than the
tests') and the real-speech development prompts of issue 10; nothing is downloaded and
the held-out prompts were never used. Plain numpy at run time: a few microseconds a frame.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from animatronic.audio.features import Features

__all__ = ["MODEL_PATH", "OFFSETS", "N_BASE", "frame_inputs", "design", "predict", "load_model"]

#: The shipped weights.
MODEL_PATH = Path(__file__).with_name("openness.npz")

#: Context: the inputs of these frames around each frame (10 ms a frame).
OFFSETS: tuple[int, ...] = (-10, -6, -3, -1, 0, 1, 3, 6, 10)

#: Inputs per frame (see :func:`frame_inputs`).
N_BASE = 24


def frame_inputs(f: Features, cls: np.ndarray) -> np.ndarray:
    """The model's inputs of every frame, all level- and bandwidth-free.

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
    # Outside speech only the level columns speak: the spectrum of near-silence depends on
    # the recording's noise floor (and so on its level), not on the mouth.
    sp = speech > 0
    cols = cols[:5] + [np.where(sp, c, 0.0) for c in cols[5:]]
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
