"""`new --transcript` / `regen --transcript`: the script aligned to the audio drives the jaw."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import mouth_score as ms
import speech_truth as st
from animatronic.audio.align import align_transcript, letter_phones, read_transcript, transcript_words
from animatronic.audio.features import features_from_array, features_from_file
from animatronic.audio.generators import mouth_classes, run_generator
from animatronic.cli import main
from animatronic.errors import UserError
from animatronic.show import load_show
from audio_truth import TEXT_B, speak, write_speech

GETPIN = st.ASTERISK_DIR / "conf-getpin.wav"
GETPIN_TEXT = "Please enter the conference pin number."


def test_transcript_words():
    assert transcript_words("Press 1 to mute—or 2! [laughs] It's Bob's 3D-printed rig & <beep> 162%") == [
        "press", "one", "to", "mute", "or", "two", "it's", "bob's", "three", "d", "printed", "rig", "and",
        "one", "hundred", "sixty", "two", "percent",
    ]
    assert transcript_words("2026") == ["two", "thousand", "twenty", "six"]
    assert transcript_words("Ça va, Zoë?") == ["ça", "va", "zoë"]


def test_letter_rules_put_vowels_and_closures_where_the_letters_are():
    assert letter_phones("blorptastic") == ["B", "L", "AO", "R", "P", "T", "AE", "S", "T", "IH", "K"]
    assert letter_phones("stone") == ["S", "T", "AA", "N"]  # silent final e
    assert letter_phones("bottle")[:3] == ["B", "AA", "T"]  # a double consonant is one sound
    assert letter_phones("zzz") == ["Z"]


@pytest.mark.parametrize("content,message", [
    (b"", "has no words"), (b"  \n...  \n", "has no words"), (b"\x7fELF\x02\x01\x00\x00", "not a text file"),
    (b"caf\xe9 ol\xe9", "not a UTF-8 text file"),
])
def test_bad_transcripts(tmp_path, content, message):
    p = tmp_path / "t.txt"
    p.write_bytes(content)
    with pytest.raises(UserError, match=message) as err:
        read_transcript(p)
    assert err.value.file == str(p)


def test_alignment_of_a_prompt():
    al = align_transcript(GETPIN, GETPIN_TEXT)
    assert [w.word for w in al.words] == transcript_words(GETPIN_TEXT)
    assert all(w.aligned for w in al.words) and not al.guessed
    assert al.words[0].start < 0.1 and 2.0 < al.words[-1].end < 2.4
    assert np.all(np.diff(al.starts) >= 0) and np.all(al.ends > al.starts)
    assert "M" in al.phones and "B" in al.phones  # "number"


def test_unknown_words_are_spelled_and_still_aligned():
    al = align_transcript(GETPIN, "Please enter the conference blorp number.")
    assert al.guessed == ["blorp"]
    assert [w.word for w in al.words][4] == "blorp"
    assert sum(w.aligned for w in al.words) >= 5


def test_transcript_mouth_on_real_and_espeak_speech(tmp_path):
    """The jaw from the aligned script follows the truth more closely than the features do."""
    clips, _ = st.dev_set(full=False, names=["conf-getpin", "privacy-prompt", "dir-nomatch", "followme/options"])
    pooled_t, pooled_f = ms.Counts(), ms.Counts()
    for c in clips:
        tx = tmp_path / "t.txt"
        tx.write_text(" ".join(c.words), encoding="utf-8")
        f = features_from_file(c.path)
        cls = mouth_classes(f, "transcript", audio=c.path, transcript=tx)
        segs = ms.aligned_segments(c.phones, c.duration)
        pooled_t.add(ms.score(run_generator("jaw", f, {"phonemes": "transcript"}, classes=cls), segs))
        pooled_f.add(ms.score(run_generator("jaw", f), segs))
    r_t, r_f = pooled_t.best()[0], pooled_f.best()[0]
    # 0.855 vs 0.826: the default mode's learned opening is fitted on these clips (in sample)
    # and came within 0.03 of the script's (it was 0.05 and more behind before its second
    # version); the script still wins.
    assert r_t >= 0.8 and r_t > r_f, (r_t, r_f)
    assert pooled_t.closure_rate >= 0.9 and pooled_t.vowel_closed_rate <= 0.05

    # espeak-ng: an independent truth (the same aligner is not the judge here).
    s = speak(TEXT_B)
    audio = write_speech(tmp_path / "b.wav", s)
    tx = tmp_path / "b.txt"
    tx.write_text(TEXT_B, encoding="utf-8")
    f = features_from_array(s.samples, s.samplerate)
    cls = mouth_classes(f, "transcript", audio=audio, transcript=tx)
    segs = ms.espeak_segments(s)
    c = ms.score(run_generator("jaw", f, {"phonemes": "transcript"}, classes=cls), segs)
    # Measured 0.905, lag +10 ms, vowels shut 0.9 % (0.72 before the aligner heard a noise
    # floor under espeak-ng's digital silence: no word could be placed, the mouth was the
    # features'; 0.87 and 3.3 % from the phones' classes alone, phone_blend = 0).
    r, lag = c.best()
    assert r >= 0.88 and abs(lag) <= 1 and c.closure_rate >= 0.9 and c.vowel_closed_rate <= 0.02, (r, lag, c.closure_rate, c.vowel_closed_rate)
    alone = ms.score(run_generator("jaw", f, {"phonemes": "transcript", "phone_blend": 0.0}, classes=cls), segs)
    assert r >= alone.best()[0] + 0.015, (r, alone.best())  # the learned opening grades the phones' classes


# Single-word prompts (the spy-* lines of core-sounds-en.txt say just the name) between
# sentences, with long silences: sparse speech, where a chunked alignment loses its place.
LONG = [
    ("conf-getpin", None, 1.0), ("spy-agent", "agent", 4.0), ("privacy-prompt", None, 0.5), ("spy-console", "console", 3.0),
    ("spy-jingle", "jingle", 5.0), ("dir-nomatch", None, 0.4), ("followme/options", None, 6.0), ("spy-zap", "zap", 2.5),
    ("conf-lockednow", None, 0.6), ("spy-local", "local", 3.5), ("agent-pass", None, 0.5), ("confbridge-pin-bad", None, 1.0),
]


def long_file(tmp_path, replace: dict[str, str] | None = None):
    """The LONG prompts joined at 16 kHz with their silences after them (≈ 50 s); their
    transcript (``replace``: other words for some prompts); each prompt's (start, end) s."""
    import soundfile as sf

    tx = st.transcripts(full=False)
    parts, text, spans = [], [], []
    t = 0.0
    for name, said, gap in LONG:
        y, sr = sf.read(str(st.ASTERISK_DIR / f"{name}.wav"), dtype="float32")
        y = st.to_16k(y, sr)
        spans.append((t, t + len(y) / 16000))
        parts += [y, np.zeros(int(gap * 16000), np.float32)]
        t = spans[-1][1] + gap
        text.append((replace or {}).get(name) or said or tx[name])
    audio = tmp_path / "long.wav"
    sf.write(str(audio), np.concatenate(parts), 16000, subtype="PCM_16")
    return audio, "\n".join(text), spans


def test_a_long_file_with_sparse_speech_is_aligned_chunk_by_chunk(tmp_path):
    audio, text, spans = long_file(tmp_path)
    from animatronic.audio import align

    assert len(align._pauses(align._with_floor(align._pcm(audio, None)[0]))[1]) - 1 >= 4  # chunks
    al = align_transcript(audio, text)
    assert not al.failed and [w.word for w in al.words] == transcript_words(text)
    assert sum(w.aligned for w in al.words) >= len(al.words) - 1  # measured: all 71
    k = 0
    for (a, b), line in zip(spans, text.splitlines()):
        ws = al.words[k : k + len(transcript_words(line))]
        k += len(ws)
        # Every word inside its own prompt (measured: within 0.1 s of its edges).
        assert a - 0.15 <= ws[0].start and ws[-1].end <= b + 0.15, (line, a, b, ws[0].start, ws[-1].end)


def test_a_line_the_audio_does_not_say_is_reported_and_the_rest_stays_in_place(tmp_path):
    wrong = "The tiger sleeps under the canvas while the sea is flat and grey."
    audio, text, spans = long_file(tmp_path, {"dir-nomatch": wrong})
    al = align_transcript(audio, text)
    k = 0
    for (a, b), (name, _, _), line in zip(spans, LONG, text.splitlines()):
        ws = al.words[k : k + len(transcript_words(line))]
        k += len(ws)
        if name == "dir-nomatch":
            # Its content words not aligned (measured: 5 of 13; short ones like "the" and
            # "is" find a place in any speech), reported at about the right time.
            assert sum(not w.aligned for w in ws) >= 4 and not any(w.aligned for w in ws if w.word in ("tiger", "canvas", "grey"))
            spans_bad = al.unaligned_spans()
            assert any(s0 < b + 1.0 and s1 > a - 1.0 for s0, s1, _ in spans_bad), spans_bad
        elif a > spans[6][0]:  # from the prompt after the next one on: back in place
            assert a - 0.15 <= ws[0].start and ws[-1].end <= b + 0.15, (line, a, b, ws[0].start, ws[-1].end)


def test_new_and_regen_with_a_transcript(tmp_path, capsys):
    audio = tmp_path / "voice.wav"
    shutil.copy(GETPIN, audio)
    (tmp_path / "script.txt").write_text(GETPIN_TEXT + "\n", encoding="utf-8")
    show_path = tmp_path / "a.show"
    assert main(["new", str(show_path), "--audio", str(audio), "--transcript", str(tmp_path / "script.txt"), "-q"]) == 0
    show, _ = load_show(show_path)
    assert show.transcript == "script.txt" and len(show.transcript_sha256) == 64
    assert show.track("jaw").generator.params["phonemes"] == "transcript"
    assert "could not be aligned" not in capsys.readouterr().err

    # Another text: a warning naming the span, and still a mouth (from the features).
    (tmp_path / "other.txt").write_text("The tiger sleeps under the canvas while the sea is flat and grey all day long.", encoding="utf-8")
    assert main(["regen", str(show_path), "--transcript", str(tmp_path / "other.txt")]) == 0
    err = capsys.readouterr().err
    assert "other.txt" in err and ("could not be aligned" in err or "does not match the audio" in err)
    assert " s " in err or " s)" in err  # times of the span
    show, rig = load_show(show_path)
    assert show.transcript == "other.txt"
    from animatronic.pipeline import render_show

    jaw = render_show(show, rig).frames.controls["jaw"]
    assert jaw.max() > 0.3  # the mouth still moves


def test_empty_or_binary_transcript_is_one_line_exit_2(tmp_path, capsys):
    audio = tmp_path / "voice.wav"
    shutil.copy(GETPIN, audio)
    (tmp_path / "empty.txt").write_text("\n", encoding="utf-8")
    (tmp_path / "bin.txt").write_bytes(bytes(range(256)))
    for name in ("empty.txt", "bin.txt"):
        assert main(["new", str(tmp_path / "a.show"), "--audio", str(audio), "--transcript", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0] and "Traceback" not in err[0]
        assert not (tmp_path / "a.show").exists()
    assert main(["new", str(tmp_path / "a.show"), "--audio", str(audio), "--transcript", str(tmp_path / "empty.txt"), "--phonemes", "pocketsphinx"]) == 2


def test_mouth_band_shows_the_aligned_words(tmp_path):
    from animatronic.tui.audio_link import mouth_band

    audio = tmp_path / "voice.wav"
    shutil.copy(GETPIN, audio)
    (tmp_path / "script.txt").write_text(GETPIN_TEXT, encoding="utf-8")
    show_path = tmp_path / "a.show"
    assert main(["new", str(show_path), "--audio", str(audio), "--transcript", str(tmp_path / "script.txt"), "-q", "--plot", str(tmp_path / "a.png")]) == 0
    assert (tmp_path / "a.png").stat().st_size > 10_000  # the picture draws the transcript's classes
    show, _ = load_show(show_path)
    band = mouth_band(show)
    assert [w for _, w in band.words] == transcript_words(GETPIN_TEXT)
    assert band.words[0][0] < 0.1 and all(a < b for (a, _), (b, _) in zip(band.words, band.words[1:]))


def test_a_chunk_without_alignment_is_named_with_its_times(tmp_path):
    from animatronic.audio.align import AlignedWord, Alignment, transcript_classes
    from animatronic.commands.new import transcript_notes

    al = Alignment(words=[AlignedWord("hello", 0.1, 0.5)], starts=np.array([0.1, 0.3]), ends=np.array([0.3, 0.5]), phones=["HH", "AA"], failed=[(1.0, 7.5)])
    notes = transcript_notes(al, tmp_path / "t.txt")
    assert len(notes) == 1 and "1.00–7.50 s" in notes[0] and "features" in notes[0]
    fallback = np.full(1000, 4, np.int8)
    cls = transcript_classes(al, fallback, rate=100.0)
    assert np.all(cls[100:750] == 4) and (cls[20], cls[40], cls[80]) == (2, 5, 0)  # the features there; hh, aa and rest before


def test_an_aligned_vowel_lasts_into_the_consonant_after_it():
    from animatronic.audio.align import VOWEL_HOLD_S, vowels_held

    starts, ends = vowels_held(np.array([0.0, 0.1, 0.2, 0.215, 0.4]), np.array([0.1, 0.2, 0.215, 0.4, 0.5]), ["SIL", "AA", "T", "IY", "SIL"])
    assert VOWEL_HOLD_S == 0.01
    # aa → t: 10 ms into the t; a 15 ms k would give at most half; t → iy and iy → silence stay.
    assert np.allclose(starts, [0.0, 0.1, 0.2075, 0.215, 0.4]) and np.allclose(ends, [0.1, 0.2075, 0.215, 0.4, 0.5])
    starts, ends = vowels_held(np.array([0.0, 0.1, 0.3]), np.array([0.1, 0.3, 0.4]), ["M", "AH", "N"])
    assert np.allclose(starts, [0.0, 0.1, 0.31]) and np.allclose(ends, [0.1, 0.31, 0.4])
