"""The real-speech harness: transcripts, forced alignment and the mouth figures themselves."""

from __future__ import annotations

import numpy as np
import pytest

import mouth_score as ms
import speech_truth as st
from audio_truth import TEXT_B, speak


def test_words_of_speaks_digits_symbols_and_drops_stage_directions():
    assert st.words_of("press 1 to accept this call, or 2 to reject it") == "press one to accept this call or two to reject it".split()
    assert st.words_of("press * to toggle pause, press # to enter") == "press star to toggle pause press pound to enter".split()
    assert st.words_of("IAX (note: does not say \"2\")") == ["iax"]
    assert st.words_of("<beep ascending>") == []
    assert st.words_of("...has joined the conference.") == "has joined the conference".split()
    assert st.words_of("I'm sorry, that's 162") == ["i'm", "sorry", "that's", "one", "hundred", "sixty", "two"]


def test_only_development_prompts_are_listed():
    text = "; comment\nconf-getpin: Please enter the conference pin number.\nvm-intro: held out\nfollowme/sorry: I'm sorry\n"
    assert st.parse_transcripts(text) == {"conf-getpin": "Please enter the conference pin number.", "followme/sorry": "I'm sorry"}
    names = [n for n, _ in st.dev_files()]
    assert names and all(st._is_dev(n) or n.startswith("alsa/") for n in names)


def test_committed_transcripts_are_development_prompts():
    tx = st.transcripts(full=False)
    assert len(tx) >= 6
    assert all(st._is_dev(n) for n in tx)


@pytest.fixture(scope="module")
def getpin():
    clips, skipped = st.dev_set(full=False, names=["conf-getpin"])
    assert not skipped
    return clips[0]


def test_alignment_of_a_prompt(getpin):
    c = getpin
    assert c.samplerate == 8000 and 2.0 < c.duration < 3.0
    names = [p.name for p in c.phones if p.name != "SIL"]
    # "please enter the conference pin number": P L IY Z ... P IH N ... M B ER
    assert names[:4] == ["P", "L", "IY", "Z"]
    assert "M" in names and "B" in names and names[-1] == "ER"
    starts = [p.start for p in c.phones]
    assert starts == sorted(starts)
    assert all(p.end > p.start for p in c.phones)
    assert c.phones[-1].end <= c.duration + 0.02
    # The voice is loud where the phones say vowels and quiet in the final silence.
    y = c.samples
    def level(a, b):
        seg = y[int(a * 8000) : int(b * 8000)]
        return 10 * np.log10(np.mean(seg**2) + 1e-12)
    vowels = [p for p in c.phones if p.name in st.VOWELS and p.end - p.start > 0.05]
    tail = [p for p in c.phones if p.name == "SIL"]
    assert min(level(p.start, p.end) for p in vowels) > level(tail[-1].start + 0.03, tail[-1].end) + 20


def test_resampling_is_deterministic_and_keeps_length():
    y = np.random.default_rng(1).standard_normal(8000).astype(np.float32)
    a, b = st.to_16k(y, 8000), st.to_16k(y, 8000)
    np.testing.assert_array_equal(a, b)
    assert len(a) == 16000 and len(st.to_16k(np.zeros(48000, np.float32), 48000)) == 16000


def test_aligned_truth_agrees_with_espeak_truth():
    """The aligner, run on espeak-ng speech, gives nearly espeak's own opening curve:
    the harness's truth for real speech is as good as the exact one."""
    s = speak(TEXT_B)
    y = s.samples.astype(np.float32) / 32768.0
    phones = st.align(st.to_16k(y, s.samplerate), st.words_of(TEXT_B))
    n = int(s.duration * 100) + 1
    aligned = ms.reference(ms.aligned_segments(phones, s.duration), n)
    exact = ms.reference(ms.espeak_segments(s), n)
    r = float(np.corrcoef(aligned, exact)[0, 1])
    assert r > 0.65, r  # 0.71–0.76 measured (espeak-ng's output depends a little on what it spoke before)
    # Onsets: the aligner's phones start where espeak's do (no bias, ~10 ms typical).
    def offsets(ours, exact):
        ours = np.array(ours)
        return np.array([ours[np.argmin(np.abs(ours - t))] - t for t in exact])
    closures = offsets([p.start for p in phones if p.name in st.CLOSED], [a for a, _, p in s.intervals() if p in ("m", "b", "p")])
    vowels = offsets([p.start for p in phones if p.name in st.VOWELS], [a for a, _, p in s.intervals() if any(ch in "aeiouAEIOU@03V" for ch in p)])
    assert abs(np.median(closures)) < 0.035 and np.median(np.abs(closures)) < 0.05
    assert abs(np.median(vowels)) < 0.02 and np.median(np.abs(vowels)) < 0.025


# -- the figures --------------------------------------------------------------------------


def _segs() -> list[ms.Seg]:
    return [
        ms.Seg(0.0, 0.3, 0.0, "pause"), ms.Seg(0.3, 0.4, 0.0, "closure"), ms.Seg(0.4, 0.6, 1.0, "vowel"),
        ms.Seg(0.6, 0.7, 0.2, "other"), ms.Seg(0.7, 0.8, 0.0, "closure"), ms.Seg(0.8, 1.0, 0.6, "vowel"),
        ms.Seg(1.0, 1.5, 0.0, "pause"),
    ]


def test_a_perfect_jaw_scores_perfectly():
    segs = _segs()
    ref = ms.reference(segs, 151)
    c = ms.score(ref, segs)
    r, lag = c.best()
    assert r == pytest.approx(1.0) and lag == 0
    assert (c.closures_ok, c.closures) == (2, 2)
    assert c.vowel_closed == 0 and c.vowel_frames > 20
    assert c.pause_closed_rate == 1.0


def test_figures_see_a_late_a_shut_and_a_flapping_jaw():
    segs = _segs()
    ref = ms.reference(segs, 151)
    late = np.concatenate((np.zeros(6), ref[:-6]))
    assert ms.score(late, segs).best() == (pytest.approx(1.0), 6)
    shut = ms.score(np.zeros(151), segs)
    assert shut.vowel_closed_rate == 1.0 and shut.closure_rate == 1.0
    wide = ms.score(np.ones(151), segs)
    assert wide.closure_rate == 0.0 and wide.pause_closed_rate == 0.0
    flap = ref.copy()
    flap[45:50] = 0.0  # the jaw drops inside the open vowel
    assert ms.score(flap, segs).vowel_closed == 5
