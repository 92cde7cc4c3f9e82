"""`animatronic new`, `regen`, `features`; phoneme sources; the shipped example."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.pipeline import render_show
from animatronic.show import load_show

from audio_truth import TEXT_B, closures, reference, speak, write_speech

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def speech():
    return speak(TEXT_B)


@pytest.fixture
def audio(tmp_path, speech):
    return write_speech(tmp_path / "voice.wav", speech)


def run(*argv: str) -> int:
    return main([str(a) for a in argv])


def test_new_writes_a_complete_playable_show(tmp_path, audio, capsys):
    show_path = tmp_path / "talk.show"
    assert run("new", show_path, "--audio", audio, "-q") == 0
    show, rig = load_show(show_path)
    assert show.audio == "voice.wav" and len(show.audio_sha256) == 64
    assert [t.name for t in show.tracks] == ["jaw", "nod", "brow", "tilt", "turn", "breath"]
    assert all(t.generator is not None and t.generator.kind == t.name for t in show.tracks)
    assert sorted(show.channels) == list("abcdefghi")
    assert [show.channels[s].id for s in "abcdefghi"] == list(range(1, 10))
    ch = show.channels["e"]
    assert ch.spool_radius_mm == 10.0 and ch.min < ch.zero < ch.max
    assert show.bus.port == "sim" and show.bus.baud == 1_000_000
    res = render_show(show, rig)
    assert not [w for w in res.warnings if w.kind in ("travel", "force")]
    # Ticks of every string stay inside the channel's limits.
    from animatronic.render import channels_for, to_units

    _, warnings = to_units(res.frames, channels_for(show, rig), "ticks")
    assert warnings == []
    # Comments say how it was made; the file is plain TOML.
    assert show_path.read_text().startswith("# Made by: animatronic new talk.show --audio voice.wav")


def test_new_refuses_to_overwrite(tmp_path, audio, capsys):
    show_path = tmp_path / "talk.show"
    show_path.write_text("# my work\n")
    assert run("new", show_path, "--audio", audio) == 2
    assert "exists" in capsys.readouterr().err
    assert show_path.read_text() == "# my work\n"
    assert run("new", show_path, "--audio", audio, "--force", "-q") == 0


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda d: d / "missing.wav", "audio file not found"),
        (lambda d: (d / "empty.wav").write_bytes(b"") and d / "empty.wav" or d / "empty.wav", "empty"),
        (lambda d: (d / "bad.flac").write_bytes(b"fLaC" + bytes(range(256)) * 8) and d / "bad.flac", "cannot read audio"),
        (lambda d: (d / "words.txt").write_text("hello\n" * 100) and d / "words.txt", "supported: wav, flac, ogg"),
    ],
)
def test_new_with_bad_audio_exits_2(tmp_path, capsys, make, needle):
    bad = make(tmp_path)
    assert run("new", tmp_path / "x.show", "--audio", bad) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and str(bad.name) in err
    assert not (tmp_path / "x.show").exists()


def test_new_on_a_rig_without_gestures_says_so(tmp_path, audio, capsys):
    shutil.copy(ROOT / "shows" / "bunny.rig", tmp_path / "bunny.rig")
    assert run("new", tmp_path / "b.show", "--audio", audio, "--rig", tmp_path / "bunny.rig") in (0, 2)
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_regen_after_new_audio_keeps_hand_edits(tmp_path, audio, speech, capsys):
    show_path = tmp_path / "talk.show"
    assert run("new", show_path, "--audio", audio, "-q") == 0
    text = show_path.read_text()
    # A hand-made keyframe layer on the jaw and a comment of the user's.
    text = text.replace('name = "jaw"\ncontrol = "jaw"\ngain = 1.0\nmute = false\nkeys = []',
                        'name = "jaw"\ncontrol = "jaw"\ngain = 1.0\nmute = false\n# wider at the start\nkeys = [\n  [0.0, 0.1, "linear"],\n  [1.0, 0.0, "linear"],\n]')
    assert "wider at the start" in text
    show_path.write_text(text)
    old_hash = load_show(show_path)[0].audio_sha256
    write_speech(audio, speak("A new recording, shorter than the old one."))
    assert run("regen", show_path) == 0
    err = capsys.readouterr().err
    assert "audio content changed" in err and "2 keys kept" in err
    show, rig = load_show(show_path)
    assert show.audio_sha256 != old_hash
    assert [(k.t, k.v) for k in show.track("jaw").keys] == [(0.0, 0.1), (1.0, 0.0)]
    assert "# wider at the start" in show_path.read_text()
    # And the render no longer warns that the audio changed.
    assert not [w for w in render_show(show, rig).warnings if w.kind == "hash"]


def test_regen_set_parameter_and_track(tmp_path, audio, capsys):
    show_path = tmp_path / "talk.show"
    assert run("new", show_path, "--audio", audio, "-q") == 0
    before = render_show(*load_show(show_path)).frames.controls["jaw"]
    assert run("regen", show_path, "--track", "jaw", "--set", "lead_ms=0", "--set", "openness={ open = 0.5 }") == 0
    show, rig = load_show(show_path)
    assert show.track("jaw").generator.params["lead_ms"] == 0
    openness = show.track("jaw").generator.params["openness"]
    assert openness["open"] == 0.5 and openness["closed"] == 0.0 and len(openness) == 7
    after = render_show(show, rig).frames.controls["jaw"]
    assert not np.allclose(before, after)
    # Bad input: unknown track, unknown parameter, out of range; the file is untouched.
    saved = show_path.read_text()
    capsys.readouterr()
    assert run("regen", show_path, "--track", "jw") == 2
    assert "did you mean 'jaw'" in capsys.readouterr().err
    assert run("regen", show_path, "--track", "jaw", "--set", "lead=5") == 2
    assert "did you mean 'lead_ms'" in capsys.readouterr().err
    assert run("regen", show_path, "--track", "jaw", "--set", "envelope=3") == 2
    assert "tracks[0].generator.envelope" in capsys.readouterr().err
    assert show_path.read_text() == saved


def test_features_csv_has_one_column_each(tmp_path, audio, speech, capsys):
    out = tmp_path / "f.csv"
    assert run("features", audio, "-o", out) == 0
    rows = list(csv.reader(out.open()))
    header = rows[0]
    assert header[0] == "time_s" and "loudness_db" in header and "f0_hz" in header and header[-1] == "mouth_class"
    assert len(rows) - 1 == int(speech.duration * 100) + 1
    data = np.array(rows[1:], dtype=float)
    assert data[1, 0] == pytest.approx(0.01)
    cls = data[:, header.index("mouth_class")]
    assert set(np.unique(cls)) <= set(range(7)) and len(np.unique(cls)) >= 5


def test_plot_option_writes_png(tmp_path, audio):
    png = tmp_path / "tracks.png"
    assert run("new", tmp_path / "t.show", "--audio", audio, "--plot", png, "-q") == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    png2 = tmp_path / "features.png"
    assert run("features", audio, "-o", tmp_path / "f.csv", "--plot", png2, "-q") == 0
    assert png2.stat().st_size > 20_000


# -- phoneme sources -----------------------------------------------------------------------


def test_rhubarb_tsv_drives_the_jaw(tmp_path, audio, speech):
    # A Rhubarb file made from espeak's own phonemes: the jaw must follow it closely.
    from audio_truth import openness

    shape = lambda p: "A" if p in ("m", "b", "p") else "X" if p.startswith("_") else "D" if openness(p) >= 1 else "C" if openness(p) >= 0.6 else "B"  # noqa: E731
    lines = [f"{a:.2f}\t{shape(p)}" for a, b, p in speech.intervals()]
    tsv = tmp_path / "voice.tsv"
    tsv.write_text("\n".join(lines) + f"\n{speech.duration:.2f}\tX\n")
    show_path = tmp_path / "r.show"
    assert run("new", show_path, "--audio", audio, "--phonemes", tsv, "-q") == 0
    show, rig = load_show(show_path)
    assert show.track("jaw").generator.params["phonemes"] == "voice.tsv"
    show.track("jaw").generator.params["lead_ms"] = 0.0
    from animatronic.pipeline import generated_values as generate_tracks

    t = np.arange(int(speech.duration * 100) + 1) / 100
    jaw = generate_tracks(show, rig, t)["jaw"]
    ref = reference(speech)
    m = min(len(jaw), len(ref))
    assert np.corrcoef(jaw[:m], ref[:m])[0, 1] > 0.75
    ok, total = closures(speech, jaw)
    assert ok >= 0.9 * total


def test_audacity_labels_and_errors(tmp_path):
    from animatronic.audio.mouth import CLOSED, OPEN, REST, ROUND
    from animatronic.audio.phonemes import intervals_to_frames, read_label_file
    from animatronic.errors import UserError

    p = tmp_path / "labels.txt"
    p.write_text("0.10\t0.30\tM\n\\\t0.0\t0.0\n0.30\t0.55\tAA1\n0.60\t0.80\tround\n")
    a, b, c = read_label_file(p)
    assert list(c) == [CLOSED, OPEN, ROUND]
    frames = intervals_to_frames(a, b, c, n=100, rate=100.0)
    assert frames[5] == REST and frames[15] == CLOSED and frames[40] == OPEN and frames[57] == REST and frames[70] == ROUND
    p.write_text("0.1\t0.3\tM\n0.3\t0.5\tQQ\n")
    with pytest.raises(UserError) as e:
        read_label_file(p)
    assert e.value.line == 2 and "unknown label 'QQ'" in e.value.message
    p.write_text("0.0\tA\n0.5\tZ\n")
    with pytest.raises(UserError) as e:
        read_label_file(p)
    assert e.value.line == 2 and "Rhubarb mouth shape" in e.value.message
    p.write_text("0.5\tA\n0.2\tB\n")
    with pytest.raises(UserError, match="before the previous"):
        read_label_file(p)
    p.write_text("")
    with pytest.raises(UserError, match="empty"):
        read_label_file(p)


def test_pocketsphinx_phones(tmp_path, audio, speech):
    pytest.importorskip("pocketsphinx")
    from animatronic.audio.cache import cached_phones

    starts, ends, phones = cached_phones(audio)
    assert len(phones) > 20 and np.all(ends > starts) and ends[-1] <= speech.duration + 0.1
    assert "SIL" in phones
    assert {"M", "B", "P"} & set(phones)  # a text full of m/b/p
    show_path = tmp_path / "ps.show"
    assert run("new", show_path, "--audio", audio, "--phonemes", "pocketsphinx", "-q") == 0
    show, rig = load_show(show_path)
    jaw = render_show(show, rig).frames.controls["jaw"]
    ref = reference(speech)
    m = min(len(jaw), len(ref))
    # Phone recognition on synthetic speech is rough; the jaw still follows the syllables.
    lead = 8
    assert np.corrcoef(jaw[: m - lead], ref[lead:m])[0, 1] > 0.5


# -- the shipped example ------------------------------------------------------------------


def test_life_of_pi_example():
    import soundfile as sf

    show, rig = load_show(ROOT / "shows" / "life_of_pi.show")
    info = sf.info(str(show.audio_path()))
    assert info.channels == 1 and 16000 <= info.samplerate <= 22050
    assert 45 <= info.duration <= 75
    from animatronic.fileio import file_sha256

    assert file_sha256(show.audio_path()) == show.audio_sha256
    assert [show.channels[s].id for s in "abcdefghi"] == list(range(1, 10))
    assert show.bus.port == "sim" and show.bus.baud == 1_000_000
    res = render_show(show, rig)
    jaw = res.frames.controls["jaw"]
    assert jaw.max() > 0.8 and np.mean(jaw > 0.3) > 0.15
    assert (ROOT / "shows" / "life_of_pi.txt").exists()
