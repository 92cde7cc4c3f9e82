"""espeak-ng synthesis (the tests' and benches' speech with exact phoneme timing)."""

from __future__ import annotations

import numpy as np
import pytest

from animatronic.audio import espeak
from animatronic.audio.espeak import synthesize
from animatronic.errors import UserError

from audio_truth import TEXT_A, TEXT_B


def test_the_same_call_gives_the_same_audio_whatever_was_spoken_before():
    # libespeak-ng carries state between calls in one process (glottal phase, pitch flutter,
    # rand()): in-process, A spoken again after B differed by ~1000 samples (301231 vs
    # 302361-303521), so a fixture's audio depended on which tests ran before it.
    first = synthesize(TEXT_A)
    other = synthesize(TEXT_B, voice="en-us+f3", wpm=180, pitch=70)
    espeak._synthesize.cache_clear()  # speak A again for real, not from the memo
    again = synthesize(TEXT_A)
    assert len(first.samples) > 200_000 and np.abs(first.samples).max() > 3000
    assert len(other.samples) != len(first.samples)
    assert again.samples.tobytes() == first.samples.tobytes()
    assert again.starts.tolist() == first.starts.tolist() and again.phonemes == first.phonemes
    assert len(first.phonemes) > 100 and first.samplerate == 22050


def test_each_call_gets_its_own_arrays():
    a = synthesize("Maybe tomorrow.")
    b = synthesize("Maybe tomorrow.")
    a.samples[:] = 0
    assert np.abs(b.samples).max() > 3000


def test_unknown_voice_is_a_user_error():
    with pytest.raises(UserError, match="no voice 'xx-nonesuch'"):
        synthesize("Hello.", voice="xx-nonesuch")
    assert espeak.espeak_available()
