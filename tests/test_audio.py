"""Audio in, features and the jaw out: checked against espeak-ng's exact phoneme timing."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from animatronic.audio.cache import cached_features, clear_memo
from animatronic.audio.features import COLUMNS, features_from_array, features_from_file
from animatronic.audio.generators import run_generator
from animatronic.audio.load import ANALYSIS_SR, check_audio, read_audio
from animatronic.audio.mouth import CLOSED, classify
from animatronic.errors import UserError

from audio_truth import TEXT_A, TEXT_B, closures, reference, speak, write_speech


@pytest.fixture(scope="module")
def speech_a():
    return speak(TEXT_A)


@pytest.fixture(scope="module")
def speech_b():
    return speak(TEXT_B)


def jaw_of(features):
    return run_generator("jaw", features)


def corr(jaw, speech) -> float:
    ref = reference(speech)
    m = min(len(jaw), len(ref))
    return float(np.corrcoef(jaw[:m], ref[:m])[0, 1])


# -- the jaw follows the phonemes ---------------------------------------------------------


@pytest.mark.parametrize("voice", ["en-us", "en", "en-us+f3"])
@pytest.mark.parametrize("which", ["a", "b"])
def test_jaw_follows_espeak_phonemes(voice, which):
    speech = speak(TEXT_A if which == "a" else TEXT_B, voice=voice)
    f = features_from_array(speech.samples, speech.samplerate)
    jaw = jaw_of(f)
    assert len(jaw) == len(f) == int(speech.duration * 100) + 1
    c = corr(jaw, speech)
    # r 0.83–0.88 measured with the learned opening of issue 10 (0.72–0.81 before the
    # real-speech work, 0.65–0.79 with its first rules); closed (jaw <= 0.1) for 15–19 of 19
    # and 27–29 of 29 m/b/p: text A with espeak-ng's British voice is the 15 of 19 (the
    # margin was 0.8 before issue 10, 0.7 with the first rules).
    assert c >= 0.7, f"jaw/phoneme correlation {c:.3f}"
    ok, total = closures(speech, jaw)
    assert total >= 5
    assert ok >= 0.75 * total, f"mouth closed for {ok} of {total} m/b/p"


def test_lead_moves_the_jaw_earlier(speech_a, tmp_path):
    from animatronic.audio.generators import on_grid as _on_grid

    f = features_from_array(speech_a.samples, speech_a.samplerate)
    jaw = jaw_of(f)
    t = np.arange(len(f)) / 100.0
    early = _on_grid(jaw, f, t, 80.0)
    np.testing.assert_allclose(early[:-8], jaw[8:], atol=1e-9)
    assert np.all(early[-8:] <= jaw[-8:] + 1e-9)  # past the end of the audio: rest


def test_mouth_classes_on_closures_and_vowels(speech_b):
    f = features_from_array(speech_b.samples, speech_b.samplerate)
    cls = classify(f)
    # Frames inside espeak's m/b/p are mostly classed closed; open vowels almost never.
    iv = speech_b.intervals()
    closed_frames = np.concatenate([cls[int(a * 100) : int(b * 100)] for a, b, p in iv if p in "mbp"])
    open_frames = np.concatenate([cls[int(a * 100) : int(b * 100)] for a, b, p in iv if p in ("aI", "A:", "aU", "a")])
    assert np.mean(closed_frames == CLOSED) > 0.25  # the bottom of each dip; the jaw holds it
    assert np.mean(open_frames == CLOSED) < 0.2


def test_features_have_every_column_on_the_frame_grid(speech_a):
    f = features_from_array(speech_a.samples, speech_a.samplerate)
    assert set(f.columns) == set(COLUMNS)
    for name, col in f.columns.items():
        assert col.shape == (len(f),), name
        assert np.all(np.isfinite(col)), name
    # espeak speaks about 4 syllables a second at 165 wpm.
    rate = f["nucleus"].sum() / speech_a.duration
    assert 2.5 < rate < 6.0
    assert f["phrase_end"].sum() >= 4  # sentence ends
    voiced_f0 = f["f0_hz"][f["voiced"] > 0]
    assert 70 < np.median(voiced_f0) < 160  # espeak's male voice


def test_question_is_detected():
    s = speak("The sea was flat this morning. Do you think he knows my name?")
    f = features_from_array(s.samples, s.samplerate)
    q = np.flatnonzero(f["question"]) / 100.0
    ends = np.flatnonzero(f["phrase_end"]) / 100.0
    assert len(ends) == 2
    assert len(q) == 1 and abs(q[0] - ends[1]) < 0.01


# -- inputs: formats, rates, channels, bad audio --------------------------------------------


@pytest.mark.parametrize("fmt,kw", [("wav", {}), ("flac", {}), ("ogg", {"subtype": "VORBIS"})])
def test_formats_read_alike(speech_a, tmp_path, fmt, kw):
    p = write_speech(tmp_path / f"s.{fmt}", speech_a, **kw)
    f = features_from_file(p)
    assert corr(jaw_of(f), speech_a) >= 0.7


@pytest.mark.parametrize("rate", [8000, 16000, 44100, 96000])
def test_sample_rates(speech_a, tmp_path, rate):
    p = write_speech(tmp_path / "s.wav", speech_a, samplerate=rate)
    f = features_from_file(p)
    assert abs(f.duration - speech_a.duration) < 0.01
    assert len(f) == int(round(f.duration * 100)) + 1 or len(f) == int(f.duration * 100) + 1
    c = corr(jaw_of(f), speech_a)
    # 8 kHz loses the fricative band: a little worse, still clearly following the speech.
    assert c >= (0.6 if rate == 8000 else 0.7)
    if rate == 8000:
        assert any("8000 Hz" in w for w in f.warnings)


def test_stereo_is_mixed_to_mono(speech_a, tmp_path):
    p = write_speech(tmp_path / "s.wav", speech_a, channels=2)
    assert check_audio(p).channels == 2
    y = read_audio(p)
    assert y.ndim == 1
    f = features_from_file(p)
    assert corr(jaw_of(f), speech_a) >= 0.7


@pytest.mark.parametrize("channels", [2, 3])
def test_a_channel_inverted_does_not_mix_to_silence(speech_a, tmp_path, channels):
    """One channel inverted (a microphone wired the other way round) cancels the mean: the
    analysis found no speech and the jaw stayed shut. The difference of the channels (or the
    loudest one) is analysed instead, with a warning that says so."""
    y = speech_a.samples.astype(np.float32) / 32768.0
    cols = [y, -y] if channels == 2 else [0.3 * y, 0.3 * y, -0.6 * y]
    p = tmp_path / "inv.wav"
    sf.write(p, np.column_stack(cols), speech_a.samplerate)
    f = features_from_file(p)
    assert corr(jaw_of(f), speech_a) >= 0.7
    expected = "the difference of the two channels" if channels == 2 else "channel 3, the loudest,"
    assert any(w.startswith("the audio's channels cancel out when mixed to mono") and expected in w for w in f.warnings), f.warnings
    assert np.abs(read_audio(p)).max() > 0.1  # every reader mixes it the same way
    # An ordinary stereo file is still mixed to the mean, without a word.
    sf.write(p, np.column_stack([y, 0.5 * y]), speech_a.samplerate)
    assert not any("cancel" in w for w in features_from_file(p).warnings)
    assert np.allclose(read_audio(p), 0.75 * read_audio(write_speech(tmp_path / "m.wav", speech_a)), atol=1e-4)


def test_clipped_speech_warns_and_still_follows(speech_a, tmp_path):
    p = write_speech(tmp_path / "s.wav", speech_a, gain=12.0)
    f = features_from_file(p)
    assert any("clipped" in w for w in f.warnings)
    assert corr(jaw_of(f), speech_a) >= 0.6


def test_silence_keeps_the_mouth_closed(tmp_path):
    p = tmp_path / "silence.wav"
    sf.write(p, np.zeros(3 * 22050, np.int16), 22050)
    f = features_from_file(p)
    assert any("silent" in w for w in f.warnings)
    assert f["speech"].sum() == 0
    for kind in ("jaw", "nod", "brow", "tilt", "turn"):
        np.testing.assert_array_equal(run_generator(kind, f), 0.0)


def test_noise_does_not_flap_the_jaw(tmp_path):
    rng = np.random.default_rng(0)
    p = tmp_path / "noise.wav"
    sf.write(p, (0.3 * rng.standard_normal(4 * 16000)).astype(np.float32), 16000)
    f = features_from_file(p)
    jaw = jaw_of(f)[20:-20]
    assert jaw.max() <= 0.35  # noise is a fricative at most
    assert np.std(jaw) < 0.05


@pytest.mark.parametrize("freq", [150.0, 440.0])
def test_steady_tone_gives_a_steady_jaw(tmp_path, freq):
    t = np.arange(4 * 16000) / 16000
    p = tmp_path / "tone.wav"
    sf.write(p, (0.5 * np.sin(2 * np.pi * freq * t)).astype(np.float32), 16000)
    f = features_from_file(p)
    jaw = jaw_of(f)[30:-30]
    assert np.std(jaw) < 0.05  # no flapping on a tone
    assert f["nucleus"].sum() <= 2
    assert np.median(f["f0_hz"][f["voiced"] > 0]) == pytest.approx(freq, rel=0.03)


def test_bad_files_raise_user_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        check_audio(tmp_path / "missing.wav")
    (tmp_path / "empty.wav").write_bytes(b"")
    with pytest.raises(UserError, match="empty"):
        check_audio(tmp_path / "empty.wav")
    (tmp_path / "junk.wav").write_bytes(b"RIFF\x00\x00\x00\x00WAVEjunkjunkjunk" * 20)
    with pytest.raises(UserError, match="cannot read audio"):
        check_audio(tmp_path / "junk.wav")
    (tmp_path / "notes.txt").write_text("not audio at all\n" * 50)
    with pytest.raises(UserError, match="supported: wav, flac, ogg"):
        check_audio(tmp_path / "notes.txt")
    sf.write(tmp_path / "low.wav", np.zeros(4000, np.int16), 4000)
    with pytest.raises(UserError, match="sample rate 4000 Hz is not supported"):
        check_audio(tmp_path / "low.wav")
    with pytest.raises(UserError, match="folder"):
        check_audio(tmp_path)


def test_truncated_flac_is_read_or_refused_cleanly(speech_a, tmp_path):
    p = write_speech(tmp_path / "s.flac", speech_a)
    data = p.read_bytes()
    cut = tmp_path / "cut.flac"
    cut.write_bytes(data[: len(data) // 2])
    try:
        f = features_from_file(cut)
    except UserError as exc:
        assert "cut.flac" in str(exc)
    else:
        assert 0 < f["speech"].sum()


# -- blocks, cache -------------------------------------------------------------------------


def test_block_processing_equals_whole_file(speech_a, tmp_path, monkeypatch):
    import animatronic.audio.features as feat

    p = write_speech(tmp_path / "s.wav", speech_a, samplerate=16000)
    whole = features_from_file(p)
    # Blocks of 1.6 s: a dozen block edges inside the speech.
    monkeypatch.setattr(feat, "_BLOCK", 160 * 160)
    blocked = features_from_file(p)
    assert len(blocked) == len(whole)
    for name in ("loudness_db", "f1_hz", "onset", "centroid_hz", "envelope", "voiced"):
        a, b = whole[name], blocked[name]
        close = np.isclose(a, b, rtol=1e-3, atol=1e-2)
        assert close.mean() > 0.995, name
    np.testing.assert_allclose(jaw_of(whole), jaw_of(blocked), atol=0.05)


def test_cache_makes_a_rerun_instant(speech_a, tmp_path, monkeypatch):
    import animatronic.audio.cache as cache

    p = write_speech(tmp_path / "s.flac", speech_a)
    calls = []
    real = cache.features_from_file
    monkeypatch.setattr(cache, "features_from_file", lambda *a, **k: calls.append(1) or real(*a, **k))
    first = cached_features(p)
    files = list((tmp_path.parent).rglob("*.npz")) + list(cache.cache_dir().rglob("*.npz"))
    assert files, "a cache entry was written"
    clear_memo()  # a new process: only the file cache is left
    second = cached_features(p)
    assert calls == [1]
    for name in COLUMNS:
        np.testing.assert_array_equal(first[name], second[name])
    assert second.warnings == first.warnings and second.duration == first.duration
    # New content, new analysis.
    clear_memo()
    write_speech(p, speech_a, gain=0.5)
    cached_features(p)
    assert calls == [1, 1]


def test_cache_entry_missing_a_column_is_recomputed(speech_a, tmp_path):
    """An entry written by code that used the same FEATURE_VERSION with other columns (a
    branch) is analysed again, not returned without the column."""
    import animatronic.audio.cache as cache

    p = write_speech(tmp_path / "s.wav", speech_a)
    cached_features(p)
    entries = list(cache.cache_dir().rglob("*.npz"))
    assert entries
    for entry in entries:
        with np.load(entry) as z:
            arrays = {k: z[k] for k in z.files if k != "mel0_db"}
        with open(entry, "wb") as fh:
            np.savez(fh, **arrays)
    clear_memo()
    again = cached_features(p)
    assert set(again.columns) == set(COLUMNS)


def test_damaged_cache_entry_is_recomputed(speech_a, tmp_path):
    import animatronic.audio.cache as cache

    p = write_speech(tmp_path / "s.wav", speech_a)
    first = cached_features(p)
    for entry in cache.cache_dir().rglob("*.npz"):
        entry.write_bytes(b"garbage")
    clear_memo()
    again = cached_features(p)
    np.testing.assert_array_equal(first["envelope"], again["envelope"])


def test_analysis_rate_is_16k():
    assert ANALYSIS_SR == 16000
