"""Phoneme-like mouth classes per frame.

Seven classes, the shapes a jaw-and-lips figure can show:

========== ===================== ============================================
class      sounds                 from the features
========== ===================== ============================================
rest       silence                no speech
closed     m, b, p (and the stop  nasal murmur (energy below 400 Hz, little at
           gaps of t, d, k, g)    1–3 kHz, quieter than the vowels around it),
                                  or a short silent gap inside speech
fricative  f/v, s/z, sh, th, h    much energy at 4–8 kHz
narrow     ee, i                  voiced, F1 low, F2 high
mid        e, a (cat), uh, er     voiced, F1 middle
open       ah, ai, ow             voiced, F1 high
round      oh, oo, aw, w          voiced, F2 low
========== ===================== ============================================

The same classes come from real phones (:mod:`animatronic.audio.phonemes`): pocketsphinx,
a Rhubarb Lip Sync TSV or an Audacity label file.
"""

from __future__ import annotations

import numpy as np

from animatronic.audio.features import Features
from animatronic.show.generators import DEFAULT_OPENNESS, MOUTH_CLASSES

__all__ = ["CLASSES", "REST", "CLOSED", "FRICATIVE", "NARROW", "MID", "OPEN", "ROUND", "DEFAULT_OPENNESS", "classify", "class_names"]

# The class names and their default jaw openings are part of the show file's schema
# (the keys of a jaw generator's ``openness`` table); they are declared there once.
CLASSES: tuple[str, ...] = MOUTH_CLASSES
REST, CLOSED, FRICATIVE, NARROW, MID, OPEN, ROUND = range(7)


def classify(features: Features) -> np.ndarray:
    """Mouth class of every feature frame.

    Returns
    -------
    np.ndarray, shape=(n,), dtype=int8
        Indices into :data:`CLASSES`.
    """
    from scipy import ndimage

    from animatronic.audio.features import _runs

    f = features
    n = len(f)
    speech = f["speech"] > 0
    voiced = f["voiced"] > 0
    db = f["loudness_db"]
    f1, f2 = f["f1_hz"], f["f2_hz"]

    cls = np.full(n, MID, np.int8)
    cls[~speech] = REST

    # Vowels and other voiced sounds by their formant-like peaks.
    v = speech & voiced
    cls[v & (f1 >= 620)] = OPEN
    cls[v & (f1 < 620) & (f2 < 1250)] = ROUND
    cls[v & (f1 < 400) & (f2 >= 1700)] = NARROW

    # Fricatives: strong high band.
    fric_db = max(f.hf_vowel_db + 14.0, -16.0)
    cls[speech & (f["hf_ratio_db"] > fric_db)] = FRICATIVE
    # Quiet unvoiced speech that is not a fricative: a stop's closure or burst.
    cls[speech & ~voiced & (f["hf_ratio_db"] <= fric_db)] = CLOSED

    # Nasal murmur / voiced closure: low-band heavy, weak 1–3 kHz, a dip below the
    # vowels around it (m, b and also n, ng, d; the jaw is nearly shut for all of them).
    peak_near = ndimage.maximum_filter1d(db, 31)
    murmur = speech & (f["nasal_ratio_db"] > -3.0) & (f["mid_ratio_db"] < -7.0) & (db < peak_near - 9.0)
    cls[murmur] = CLOSED

    # Short silent gaps inside speech are stop closures (p, b, t, d, k, g).
    gaps = _runs(~speech)
    if len(gaps):
        inner = gaps[(gaps[:, 0] > 0) & (gaps[:, 1] < n) & (gaps[:, 1] - gaps[:, 0] < 15)]
        delta = np.zeros(n + 1, np.int64)
        np.add.at(delta, inner[:, 0], 1)
        np.add.at(delta, inner[:, 1], -1)
        cls[np.cumsum(delta[:-1]) > 0] = CLOSED
    return cls


def class_names(codes: np.ndarray) -> list[str]:
    """Names of class codes."""
    return [CLASSES[int(c)] for c in codes]
