"""Phoneme-like mouth classes per frame.

Seven classes, the shapes a jaw-and-lips figure can show:

========== ===================== ============================================
class      sounds                 from the features
========== ===================== ============================================
rest       silence, breath        no speech; unvoiced noise 100 ms or more from
                                  any voiced sound
closed     m, b, p (and n, d and  a dip of 12 dB or more in the 1–3 kHz band below
           the stop gaps of t,    the speech on both sides (within 120 ms), or a
           k, g)                  short silent gap inside speech
fricative  f/v, s/z, sh, th       unvoiced, much energy at 4–8 kHz or a spectrum
                                  centred far above the speaker's vowels
narrow     ee, i; h, bursts       voiced, F1 low, F2 high; other unvoiced speech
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


#: A closure's dip in the 1–3 kHz band below the speech on both sides (dB).
DIP_DB = 12.0


def _dip(x: np.ndarray, w: int, around: np.ndarray | None = None) -> np.ndarray:
    """How far each value lies below the larger of its neighbours on both sides: below
    ``min(max(a[i-w:i]), max(a[i+1:i+w+1]))`` with ``a = around`` (default ``x``);
    ``w`` even. Negative where it is not below."""
    from scipy import ndimage

    n = len(x)
    a = x if around is None else around
    m = np.pad(ndimage.maximum_filter1d(a, w, mode="nearest"), w + 1, mode="edge")  # m[i + w + 1] covers i - w/2 .. i + w/2 - 1
    before = m[w + 1 - w // 2 : w + 1 - w // 2 + n]  # frames i - w .. i - 1
    after = m[w + 1 + w // 2 + 1 : w + 1 + w // 2 + 1 + n]  # frames i + 1 .. i + w
    return np.minimum(before, after) - x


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

    cls = np.full(n, NARROW, np.int8)  # unvoiced, not a fricative, not a gap: h, k/t bursts
    cls[~speech] = REST

    # Vowels and other voiced sounds by their formant-like peaks.
    v = speech & voiced
    cls[v] = MID
    cls[v & (f1 >= 620)] = OPEN
    cls[v & (f1 < 620) & (f2 < 1250)] = ROUND
    cls[v & (f1 < 400) & (f2 >= 1700)] = NARROW

    # How far each frame dips below the speech on both sides (the louder frame within
    # 120 ms before, and within 120 ms after), in the 1–3 kHz band: with the lips (or the
    # tongue) closed, only a low murmur or voice bar comes out (m, b, n, d) or nothing (p,
    # t, k), while every open vowel has its second formant there. A relative measure, so
    # level and bandwidth (telephone to studio) do not matter.
    mid_db = db + f["mid_ratio_db"]
    depth = _dip(mid_db, 12, around=np.where(speech, mid_db, mid_db.min(initial=-120.0)))

    # Fricatives: unvoiced noise with much energy at 4–8 kHz, or (telephone audio has
    # nothing there) a spectrum centred far above the speaker's vowels.
    vowel_centroid = float(np.median(f["centroid_hz"][v])) if v.sum() >= 10 else 1500.0
    fric_db = max(f.hf_vowel_db + 14.0, -16.0)
    fric = speech & ~voiced & ((f["hf_ratio_db"] > fric_db) | (f["centroid_hz"] > 1.8 * vowel_centroid))
    cls[fric] = FRICATIVE
    cls[speech & ~fric & (depth >= DIP_DB)] = CLOSED
    # Unvoiced sound that is neither a fricative nor next to a voiced one (within 100 ms)
    # is breath or room noise, not speech the mouth shows.
    # Only as long as a pause (150 ms): a shorter one is a consonant's noise.
    near_voiced = ndimage.maximum_filter1d(v.astype(np.uint8), 21) > 0
    noise = _runs(speech & ~voiced & ~fric & ~near_voiced)
    long_noise = noise[noise[:, 1] - noise[:, 0] >= 15] if len(noise) else noise
    for a, b in long_noise:
        cls[a:b] = REST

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
