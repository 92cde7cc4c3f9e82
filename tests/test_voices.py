"""The default mouth on recorded human speech (issue 10): a handful of development prompts
(Debian asterisk-core-sounds-en-wav, 8 kHz; alsa-utils, 48 kHz) against forced-aligned truth.

The figures are asserted with margins below what was measured (in the comments), so a
regression fails and the suite stays fast; bench/voices.py prints them on the whole set.
"""

from __future__ import annotations

import numpy as np
import pytest

import mouth_score as ms
import speech_truth as st
from animatronic.audio.features import features_from_array
from animatronic.audio.generators import run_generator

ALSA = ["alsa/Front_Left", "alsa/Rear_Right", "alsa/Side_Left"]


@pytest.fixture(scope="module")
def clips():
    names = list(st.transcripts(full=False)) + ALSA
    clips, skipped = st.dev_set(full=False, names=names)
    assert not skipped and len(clips) == len(names)
    return clips


def pooled(clips, transform=lambda y, sr: (y, sr)) -> ms.Counts:
    out = ms.Counts()
    for c in clips:
        y, sr = transform(c.samples, c.samplerate)
        jaw = run_generator("jaw", features_from_array(y, sr))
        out.add(ms.score(jaw, ms.aligned_segments(c.phones, c.duration)))
    return out


def test_default_mouth_follows_real_voices(clips):
    c = pooled(clips)
    r, lag = c.best()
    # 0.79 measured with the learned opening (0.70 with the first rules, 0.60 before issue 10;
    # these clips are among the model's training clips: bench/train_jaw.py prints the
    # cross-source figures)
    assert r >= 0.72, r
    assert abs(lag) <= 3
    assert c.closures >= 15 and c.closure_rate >= 0.9  # 17 of 17
    assert c.vowel_closed_rate <= 0.05  # 1.8 % (3.8 % with the first rules; 15 % before issue 10)
    assert c.pause_closed_rate >= 0.95


def test_level_does_not_change_the_mouth(clips):
    c = clips[0]
    loud = run_generator("jaw", features_from_array(c.samples, c.samplerate))
    quiet = run_generator("jaw", features_from_array(c.samples * 0.05, c.samplerate))  # −26 dB
    # Nearly the same jaw: 232 of 239 frames within 0.05; the rest is one closure that the
    # learned opening's threshold (< 0.2 / < 0.35) takes at one level and not at the other
    # (the rules alone met atol 0.05 on every frame).
    assert np.mean(np.abs(quiet - loud) <= 0.05) >= 0.95
    assert np.corrcoef(quiet, loud)[0, 1] >= 0.9


def test_telephone_band_studio_voice(clips):
    """The 48 kHz speaker through an 8 kHz telephone band: nearly the same mouth."""
    import soxr

    alsa = [c for c in clips if c.name.startswith("alsa/")]
    wide = pooled(alsa)
    phone = pooled(alsa, lambda y, sr: (soxr.resample(y, sr, 8000).astype(np.float32), 8000))
    assert phone.best()[0] >= wide.best()[0] - 0.08
    assert phone.closures_ok >= wide.closures_ok - 1


def test_room_noise_and_reverb(clips):
    from scipy.signal import fftconvolve

    rng = np.random.default_rng(0)

    def noisy(y, sr):  # white noise 20 dB under the voice
        return y + (rng.standard_normal(len(y)) * np.sqrt(np.mean(y**2)) * 0.1).astype(np.float32), sr

    def reverb(y, sr):  # a small room: exponentially decaying noise, RT60 0.3 s
        t = np.arange(int(0.3 * sr)) / sr
        ir = rng.standard_normal(len(t)) * np.exp(-6.9 * t / 0.3)
        ir[0] = 8.0
        # By FFT: the same room to 1e-7 of the peak; np.convolve took 5-50 s on the 48 kHz
        # clips (a 14 400-tap response), most of this test's time.
        wet = fftconvolve(y, ir / np.sqrt(np.sum(ir**2)))[: len(y)]
        return (wet / np.abs(wet).max() * 0.9).astype(np.float32), sr

    n = pooled(clips, noisy)
    assert n.best()[0] >= 0.68 and n.closure_rate >= 0.75 and n.vowel_closed_rate <= 0.06  # 0.77, 88 %, 2.2 %
    rv = pooled(clips, reverb)
    assert rv.best()[0] >= 0.62 and rv.closure_rate >= 0.65 and rv.vowel_closed_rate <= 0.1  # 0.70, 82 %, 4.7 %


def test_voice_over_music(clips):
    """A voice 6 dB over synthetic music (chords, bass, drums): closures stay; in the music
    alone before the voice the jaw stays mostly shut."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
    from voices import Item, music, over_music

    mixed = pooled(clips, lambda y, sr: (over_music(Item("", y, sr, [], "")).samples, sr))
    assert mixed.closure_rate >= 0.85  # 17 of 17
    assert mixed.best()[0] >= 0.6  # 0.67
    # Music alone, at the level it has under a voice: the jaw is open (> 0.2) on 0 % of frames
    # (21 % with the first rules). The model was trained with this synthesis too, in other
    # keys and tempi (bench/train_jaw.py).
    jaw = run_generator("jaw", features_from_array(0.1 * music(6 * 16000, 16000), 16000))
    assert np.mean(jaw > 0.2) < 0.1


def test_learned_opening_and_the_rules(clips):
    """The shipped weights fit the inputs; model_blend = 0 gives the hand-made rules back,
    which follow the real voices less well."""
    from animatronic.audio.openness import N_BASE, OFFSETS, load_model

    m = load_model()
    assert m["W1"].shape[0] == N_BASE * len(OFFSETS) + 1 == len(m["mu"])
    rules, learned = ms.Counts(), ms.Counts()
    for c in clips:
        f = features_from_array(c.samples, c.samplerate)
        segs = ms.aligned_segments(c.phones, c.duration)
        rules.add(ms.score(run_generator("jaw", f, {"model_blend": 0.0}), segs))
        learned.add(ms.score(run_generator("jaw", f), segs))
    assert learned.best()[0] >= rules.best()[0] + 0.04  # 0.79 vs 0.70
