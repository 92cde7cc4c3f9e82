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
    # 0.87 measured with the learned opening (0.79 with its first inputs, 0.70 with the first
    # rules, 0.60 before issue 10; these clips are among the model's training clips:
    # bench/train_jaw.py and bench/voices.py print the held-out figure, 0.835)
    assert r >= 0.80, r
    assert abs(lag) <= 3
    assert c.closures >= 15 and c.closure_rate >= 0.9  # 17 of 17
    assert c.vowel_closed_rate <= 0.03  # 0.7 % (3.8 % with the first rules; 15 % before issue 10)
    assert c.pause_closed_rate >= 0.95


def test_level_does_not_change_the_mouth(clips):
    c = clips[0]
    loud = run_generator("jaw", features_from_array(c.samples, c.samplerate))
    quiet = run_generator("jaw", features_from_array(c.samples * 0.05, c.samplerate))  # −26 dB
    # Nearly the same jaw: 238 of 239 frames within 0.05 (232 with the first weights: a
    # closure that the learned opening's threshold, < 0.2 / < 0.35, can take at one level and
    # not at the other; the rules alone met atol 0.05 on every frame).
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
    assert n.best()[0] >= 0.72 and n.closure_rate >= 0.8 and n.vowel_closed_rate <= 0.04  # 0.785, 16 of 17, 0.7 %
    rv = pooled(clips, reverb)
    assert rv.best()[0] >= 0.70 and rv.closure_rate >= 0.8 and rv.vowel_closed_rate <= 0.05  # 0.775, 16 of 17, 1.3 %


def test_voice_over_music(clips):
    """A voice 6 dB over synthetic music (chords, bass, drums): closures stay, the jaw does
    not shut on the vowels the music hides from the speech gate, nor follow the drums in
    the pauses; in the music alone the jaw stays shut."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
    from voices import Item, music, over_music

    mixed = pooled(clips, lambda y, sr: (over_music(Item("", y, sr, [], "")).samples, sr))
    assert mixed.closure_rate >= 0.85  # 16 of 17
    assert mixed.best()[0] >= 0.7  # 0.77 (0.67 with the first weights)
    assert mixed.vowel_closed_rate <= 0.05  # 1.3 % (17 % on the whole set with the first weights)
    assert mixed.pause_closed_rate >= 0.9  # 96 %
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
    assert learned.best()[0] >= rules.best()[0] + 0.1  # 0.87 vs 0.71


def test_heard_widens_the_speech_gate_only_next_to_speech():
    """The frames the learned opening may open on: the speech gate, and frames within
    150 ms of it whose level is near the speech's (a vowel a music bed hid from the gate) —
    not the same level a second away from any speech, nor near-silence next to speech."""
    from animatronic.audio.features import Features
    from animatronic.audio.openness import HEARD_DB, HEARD_FRAMES, heard

    n = 400
    speech = np.zeros(n, np.float32)
    speech[100:150] = 1.0
    db = np.full(n, -20.0, np.float32)  # a bed 10 dB under the speech level everywhere
    db[150 + HEARD_FRAMES // 2] = -10.0 - HEARD_DB - 5.0  # one near-silent frame next to speech
    f = Features(columns={"speech": speech, "loudness_db": db}, rate=100.0, duration=4.0, speech_db=-10.0)
    h = heard(f)
    assert h[100:150].all()
    assert h[100 - HEARD_FRAMES : 100].all() and h[150 : 150 + HEARD_FRAMES // 2].all()
    assert not h[150 + HEARD_FRAMES // 2]
    assert not h[:100 - HEARD_FRAMES].any() and not h[150 + HEARD_FRAMES + 1 :].any()
