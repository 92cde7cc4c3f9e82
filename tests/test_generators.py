"""Generators in a show: validation, the pipeline contract, gestures, determinism, layers."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from animatronic.audio.features import features_from_array
from animatronic.audio.generators import GENERATORS, run_generator
from animatronic.errors import UserError
from animatronic.pipeline import generated_values as generate_tracks
from animatronic.pipeline import render_show
from animatronic.show import load_show

from audio_truth import TEXT_A, speak, write_speech

QUESTION_TEXT = (
    "<speak>The sea was flat this morning. <break time=\"1500ms\"/> I counted the biscuits again. "
    "<break time=\"1200ms\"/> Do you think he knows my name?</speak>"
)


@pytest.fixture(scope="module")
def speech():
    return speak(TEXT_A)


@pytest.fixture
def audio(tmp_path, speech):
    return write_speech(tmp_path / "voice.flac", speech)


def show_text(tracks: str, audio: str = "voice.flac") -> str:
    return textwrap.dedent(
        f"""
        format = "animatronic-show/1"
        rig = "head"
        rate = 100.0

        [audio]
        path = "{audio}"
        """
    ).lstrip() + textwrap.dedent(tracks)


def write(tmp_path, tracks: str, name: str = "t.show"):
    p = tmp_path / name
    p.write_text(show_text(tracks), encoding="utf-8")
    return p


ALL = "".join(
    f"""
[[tracks]]
name = "{k}"
control = "{k}"

[tracks.generator]
kind = "{k}"
"""
    for k in GENERATORS
)


def test_generate_tracks_contract(tmp_path, audio, speech):
    show, rig = load_show(write(tmp_path, ALL))
    t = np.arange(0, speech.duration + 0.5, 0.01)
    out = generate_tracks(show, rig, t)
    assert set(out) == set(GENERATORS)
    for name, v in out.items():
        assert v.shape == t.shape, name
        assert np.all(np.isfinite(v)), name
        lo, hi = rig.controls[name].lo, rig.controls[name].hi
        assert lo <= v.min() and v.max() <= hi, name
        # After the audio the head is at rest (no jaw left open).
        assert np.all(np.abs(v[t > speech.duration + 0.05]) < 1e-3), name
    # Every gesture actually moves during the speech (breath needs long pauses: none here).
    for name in ("jaw", "nod", "brow", "tilt", "turn"):
        assert np.ptp(out[name]) > 0.05, name


def test_pipeline_renders_generated_show(tmp_path, audio):
    show, rig = load_show(write(tmp_path, ALL))
    res = render_show(show, rig)
    jaw = res.frames.controls["jaw"]
    e = res.frames.strings.index("e")
    np.testing.assert_allclose(res.frames.pulls[:, e], np.clip(jaw * 3.0, 0, 3.0), atol=0.2)  # jaw → chin string (speed-limited)
    assert jaw.max() > 0.5


def test_muted_track_is_not_generated(tmp_path, audio):
    show, rig = load_show(write(tmp_path, ALL.replace('name = "nod"\n', 'name = "nod"\nmute = true\n')))
    out = generate_tracks(show, rig, np.arange(0, 1, 0.01))
    assert "nod" not in out and "jaw" in out


def test_keyframe_layer_adds_to_generated_values(tmp_path, audio):
    base = """
[[tracks]]
name = "jaw"
control = "jaw"
gain = 0.5
{keys}
[tracks.generator]
kind = "jaw"
"""
    show0, rig = load_show(write(tmp_path, base.format(keys=""), "a.show"))
    show1, _ = load_show(write(tmp_path, base.format(keys='keys = [[0.0, 0.2, "step"], [100.0, 0.2, "step"]]'), "b.show"))
    r0, r1 = render_show(show0, rig), render_show(show1, rig)
    np.testing.assert_allclose(r1.frames.controls["jaw"], np.clip(r0.frames.controls["jaw"] + 0.5 * 0.2, 0, 1), atol=1e-9)


def test_raw_string_track_gets_millimetres(tmp_path, audio):
    show, rig = load_show(write(tmp_path, '\n[[tracks]]\nname = "chin"\nstring = "e"\n\n[tracks.generator]\nkind = "jaw"\n'))
    show2, _ = load_show(write(tmp_path, '\n[[tracks]]\nname = "jaw"\ncontrol = "jaw"\n\n[tracks.generator]\nkind = "jaw"\n', "c.show"))
    t = np.arange(0, 3, 0.01)
    mm = generate_tracks(show, rig, t)["chin"]
    units = generate_tracks(show2, rig, t)["jaw"]
    np.testing.assert_allclose(mm, units * rig.strings["e"].travel_mm)


def test_deterministic_and_seeded(tmp_path, audio):
    show, rig = load_show(write(tmp_path, ALL))
    t = np.arange(0, 5, 0.01)
    a = generate_tracks(show, rig, t)
    b = generate_tracks(show, rig, t)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    show.track("turn").generator.params["seed"] = 7
    c = generate_tracks(show, rig, t)
    assert not np.allclose(a["turn"], c["turn"])


@pytest.mark.parametrize(
    "generator,where,message",
    [
        ('kind = "jow"', "tracks[0].generator.kind", "did you mean 'jaw'"),
        ('kind = "jaw"\nlead_m = 80', "tracks[0].generator.lead_m", "did you mean 'lead_ms'"),
        ('kind = "jaw"\nlead_ms = "soon"', "tracks[0].generator.lead_ms", "expected a number"),
        ('kind = "jaw"\nenvelope = 1.5', "tracks[0].generator.envelope", "above the maximum 1"),
        ('kind = "jaw"\nopenness = { opn = 0.9 }', "tracks[0].generator.openness.opn", "did you mean 'open'"),
        ('kind = "jaw"\nphonemes = "nowhere.tsv"', "tracks[0].generator.phonemes", "does not exist"),
        ('kind = "turn"\nseed = 1.5', "tracks[0].generator.seed", "expected an integer"),
    ],
)
def test_bad_generator_parameters(tmp_path, audio, generator, where, message):
    # Checked when the show is loaded (not first at render time), with the line.
    p = write(tmp_path, f'\n[[tracks]]\nname = "x"\ncontrol = "jaw"\n\n[tracks.generator]\n{generator}\n')
    with pytest.raises(UserError) as err:
        load_show(p)
    e = err.value
    assert e.where == where
    assert message in e.message
    assert e.file == str(p)
    assert e.line is not None and e.line >= 9


def test_bad_generator_set_in_memory_is_caught_at_render(tmp_path, audio):
    p = write(tmp_path, '\n[[tracks]]\nname = "x"\ncontrol = "jaw"\n\n[tracks.generator]\nkind = "jaw"\nenvelope = 0.5\n')
    show, rig = load_show(p)
    show.tracks[0].generator.params["envelope"] = 1.5
    with pytest.raises(UserError) as err:
        generate_tracks(show, rig, np.arange(0, 1, 0.01))
    assert err.value.where == "tracks[0].generator.envelope" and "above the maximum 1" in err.value.message
    assert err.value.line == 14  # the line of envelope (the header has 7 lines)


def test_bad_generator_through_the_cli(tmp_path, audio, capsys):
    from animatronic.cli import main

    p = write(tmp_path, '\n[[tracks]]\nname = "x"\ncontrol = "jaw"\n\n[tracks.generator]\nkind = "jaw"\nattack_ms = -5\n')
    assert main(["render", str(p), "-o", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "tracks[0].generator.attack_ms" in err and "below the minimum" in err and "Traceback" not in err
    assert not (tmp_path / "o.csv").exists()


def test_missing_audio_is_a_user_error(tmp_path):
    p = write(tmp_path, ALL)
    show, rig = load_show(p)
    with pytest.raises(UserError, match="not found"):
        render_show(show, rig)


# -- gestures -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def question_features():
    from animatronic.audio.espeak import synthesize

    s = synthesize(QUESTION_TEXT, ssml=True)
    # A recording ends with a little silence after the last word.
    y = np.concatenate((s.samples, np.zeros(int(1.5 * s.samplerate), np.int16)))
    return features_from_array(y, s.samplerate), s


def test_tilt_at_phrase_ends_bigger_for_questions(question_features):
    f, s = question_features
    tilt = run_generator("tilt", f)
    ends = np.flatnonzero(f["phrase_end"])
    q = np.flatnonzero(f["question"])
    assert len(ends) == 3 and len(q) == 1
    # Peak |tilt| in the second after each phrase end; the question's is the largest.
    peaks = [np.abs(tilt[e : e + 100]).max() for e in ends]
    assert peaks[-1] == max(peaks) and peaks[-1] > 0.3
    # Mid-sentence (well before the first phrase end) the head is upright.
    assert np.abs(tilt[: max(ends[0] - 120, 1)]).max() < 0.05


def test_turn_is_slow_and_small(question_features):
    f, _ = question_features
    turn = run_generator("turn", f)
    assert np.abs(turn).max() <= 0.2 + 1e-9
    speed = np.abs(np.diff(turn)) * f.rate
    assert speed.max() < 1.0  # under one full unit per second


def test_breath_only_in_long_pauses(question_features):
    f, _ = question_features
    b = run_generator("breath", f, {"min_pause_ms": 500.0})
    speech = f["speech"] > 0
    assert b[speech].max() < 0.05
    assert b.max() > 0.05


def test_nods_on_stressed_syllables(question_features):
    f, _ = question_features
    nod = run_generator("nod", f, {"threshold": 0.5, "min_gap_ms": 500.0})
    peaks = np.flatnonzero((nod[1:-1] > nod[:-2]) & (nod[1:-1] >= nod[2:]) & (nod[1:-1] > 0.05)) + 1
    assert len(peaks) >= 2
    nuclei = np.flatnonzero(f["nucleus"] > 0)
    # Each nod peaks at a syllable nucleus.
    assert all(np.min(np.abs(nuclei - p)) <= 1 for p in peaks)
    assert np.min(np.diff(peaks)) >= 50


def test_brow_rises_on_pitch_peaks(question_features):
    f, _ = question_features
    brow = run_generator("brow", f, {"min_gap_ms": 500.0})
    assert 0 <= brow.min() and brow.max() <= 0.5 + 1e-9
    assert (brow > 0.1).mean() < 0.6  # not raised all the time
    assert brow.max() > 0.3


def test_jaw_openness_table_scales_the_mouth(speech):
    f = features_from_array(speech.samples, speech.samplerate)
    wide = run_generator("jaw", f)
    narrow = run_generator("jaw", f, {"openness": {"open": 0.5, "mid": 0.3, "round": 0.2}})
    assert narrow.max() < wide.max()
    assert np.percentile(narrow, 95) < np.percentile(wide, 95)


def test_jaw_closures_held_at_least_min_closed(speech):
    f = features_from_array(speech.samples, speech.samplerate)
    jaw = run_generator("jaw", f, {"min_closed_ms": 60.0, "max_speed": 0.0, "attack_ms": 0.0, "release_ms": 0.0})
    closed = jaw <= 1e-9
    d = np.diff(np.concatenate(([0], closed.astype(int), [0])))
    lengths = np.flatnonzero(d == -1) - np.flatnonzero(d == 1)
    inner = lengths[1:-1]  # not the silence at either end
    assert len(inner) > 5 and inner.min() >= 6


def test_jaw_speed_limit(speech):
    f = features_from_array(speech.samples, speech.samplerate)
    jaw = run_generator("jaw", f, {"max_speed": 20.0})
    assert np.abs(np.diff(jaw)).max() <= 20.0 / 100 + 1e-9


def test_every_generator_kind_has_code_and_a_schema():
    from animatronic.show.generators import GENERATOR_SCHEMAS

    assert list(GENERATORS) == list(GENERATOR_SCHEMAS)
