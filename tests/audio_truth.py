"""Ground truth for the audio tests: espeak-ng speech with exact phoneme timing.

The reference jaw opening of each espeak-ng phoneme follows the usual lip-sync shapes
(Rhubarb's A–H): lips closed for m/b/p, nearly closed for other consonants, a little open
for close vowels (ee, oo), half open for mid vowels, wide open for open vowels (ah, ai).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from animatronic.audio.espeak import Speech, synthesize

CLOSED = {"m", "b", "p"}

_OPENNESS: dict[str, float] = {}
for _p in ["_", "_:", ":", "_!", "_^_", "m", "b", "p"]:
    _OPENNESS[_p] = 0.0
for _p in ["f", "v"]:
    _OPENNESS[_p] = 0.1
for _p in "t d k g n N s z S Z T D tS dZ h l r j w r- l/ t# d# z/ ? x".split():
    _OPENNESS[_p] = 0.2
for _p in "i: i I I# I2 i@ i@3 u: U".split():
    _OPENNESS[_p] = 0.35
for _p in "e E eI @ @2 @5 3 3: V a e@ a# @L aa O: O@ oU OI o@ O O2 aI3".split():
    _OPENNESS[_p] = 0.6
for _p in "A: A@ aI aU 0 aI@ aU@ A".split():
    _OPENNESS[_p] = 1.0


def openness(phoneme: str) -> float:
    """Reference jaw opening 0..1 of an espeak-ng phoneme (vowel-like if unknown)."""
    if phoneme in _OPENNESS:
        return _OPENNESS[phoneme]
    return 0.6 if any(c in "aeiouAEIOU@03V" for c in phoneme) else 0.2


def reference(speech: Speech, rate: float = 100.0, smooth_frames: int = 5) -> np.ndarray:
    """Reference opening on the frame grid ``i / rate``, smoothed over ``smooth_frames``
    (a jaw cannot jump), shape=(n,)."""
    n = int(speech.duration * rate) + 1
    ref = np.zeros(n)
    for a, b, p in speech.intervals():
        ref[int(round(a * rate)) : int(round(b * rate))] = openness(p)
    return np.convolve(ref, np.ones(smooth_frames) / smooth_frames, mode="same")


def closures(speech: Speech, jaw: np.ndarray, *, rate: float = 100.0, closed_at: float = 0.1, before_ms: float = 40.0) -> tuple[int, int]:
    """How many m/b/p the jaw closes for: at or below ``closed_at`` for at least two
    frames between ``before_ms`` ahead of the phoneme and its end. Returns (closed, total)."""
    ok = total = 0
    pre = int(round(before_ms * rate / 1000))
    for a, b, p in speech.intervals():
        if p not in CLOSED:
            continue
        total += 1
        i0, i1 = int(round(a * rate)), int(round(b * rate))
        seg = jaw[max(0, i0 - pre) : max(i1, i0 + 1)]
        ok += int(np.count_nonzero(seg <= closed_at) >= 2)
    return ok, total


def write_speech(path: Path, speech: Speech, *, samplerate: int | None = None, channels: int = 1, gain: float = 1.0, subtype: str | None = None) -> Path:
    """Write speech to an audio file, resampled / duplicated to stereo / amplified and clipped."""
    import soundfile as sf
    import soxr

    y = speech.samples.astype(np.float32) / 32768.0
    sr = speech.samplerate
    if samplerate is not None and samplerate != sr:
        y = soxr.resample(y, sr, samplerate).astype(np.float32)
        sr = samplerate
    y = np.clip(y * gain, -1.0, 1.0)
    if channels == 2:
        y = np.column_stack((y, 0.5 * y))
    sf.write(str(path), y, sr, subtype=subtype)
    return path


TEXT_A = (
    "My name is not important. What matters is the boat, the water, and the animal that sleeps "
    "at the other end. Every morning I open a tin of biscuits and count them twice. "
    "Maybe tomorrow a ship will pass. Maybe it will not."
)
TEXT_B = (
    "Big black birds came at noon. Bob put a map between the empty boxes, "
    "and Pam bumped her elbow on the brass lamp. Mum sang a happy song about a pumpkin."
)


def speak(text: str = TEXT_A, voice: str = "en-us") -> Speech:
    return synthesize(text, voice=voice)
