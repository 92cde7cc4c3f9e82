"""Show file: load/save round trips, comments kept, atomic writes, and every bad input."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from animatronic.errors import UserError
from animatronic.show import Generator, Key, Track, dumps_show, load_show, loads_show, save_show

HEADER = 'format = "animatronic-show/1"\nrig = "head"\n'


def test_load_simple(simple_show: Path) -> None:
    show, rig = load_show(simple_show)
    assert rig.name == "head"
    assert show.rate == 100.0
    assert show.title == "simple"
    assert [k.t for k in show.tracks[0].keys] == [0.0, 1.0, 2.0]
    assert show.tracks[0].keys[1].ease == "linear"
    ch = show.channels["e"]
    assert (ch.id, ch.zero, ch.direction) == (5, 1000.0, -1)


def test_round_trip_equal(simple_show: Path, tmp_path: Path) -> None:
    show, _ = load_show(simple_show)
    show.tracks.append(
        Track(name="gen", control="jaw", generator=Generator("jaw", {"lead_ms": 80.0, "openness": {"open": 1.0}, "phonemes": "features"}),
              keys=[Key(0.5, -0.1, "ease-in")], gain=0.5, mute=True)
    )
    show.audio = "voice.wav"
    show.audio_sha256 = "ab" * 32
    out = tmp_path / "copy.show"
    save_show(show, out)
    again, _ = load_show(out)
    assert again == show
    # And the canonical text is stable.
    assert dumps_show(again) == dumps_show(show)


def test_save_keeps_comments(write_show) -> None:
    p = write_show(
        """
        format = "animatronic-show/1"
        # my favourite show
        rig = "head"  # the paper's head

        [[tracks]]
        # the mouth track
        name = "jaw"
        control = "jaw"
        keys = [[0.0, 0.0, "linear"], [1.0, 1.0, "linear"]]
        """
    )
    show, _ = load_show(p)
    show.tracks[0].gain = 0.5
    save_show(show)
    text = p.read_text()
    assert "# my favourite show" in text
    assert "# the paper's head" in text
    assert "# the mouth track" in text
    again, _ = load_show(p)
    assert again.tracks[0].gain == 0.5
    assert again == show


def test_save_is_atomic_and_keeps_old_file_on_failure(simple_show: Path, monkeypatch) -> None:
    before = simple_show.read_bytes()
    show, _ = load_show(simple_show)
    show.tracks[0].keys[0].v = float("nan")  # cannot be written as TOML
    with pytest.raises(ValueError):
        save_show(show)
    assert simple_show.read_bytes() == before
    assert [p.name for p in simple_show.parent.iterdir() if p.name.endswith(".tmp")] == []


def test_save_preserves_permissions(simple_show: Path) -> None:
    os.chmod(simple_show, 0o640)
    show, _ = load_show(simple_show)
    save_show(show)
    assert simple_show.stat().st_mode & 0o777 == 0o640


def test_rig_file_relative_to_show(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parent.parent
    (tmp_path / "bunny.rig").write_text((root / "shows" / "bunny.rig").read_text())
    sub = tmp_path / "s.show"
    sub.write_text('format = "animatronic-show/1"\nrig = "bunny.rig"\n[[tracks]]\nname = "e"\ncontrol = "right_ear"\nkeys = [[0.0, 1.0]]\n')
    show, rig = load_show(sub)
    assert rig.name == "bunny"
    assert rig.string_ids == list("abcdefgh")


def _err(text: str) -> UserError:
    with pytest.raises(UserError) as info:
        loads_show(text, file="bad.show")
    return info.value


@pytest.mark.parametrize(
    "text, where, words, line",
    [
        ("format = \n", None, "not valid TOML", 1),
        ('rig = "head"\n', None, "missing format version", None),
        ('format = "animatronic-show/9"\n', "format", "unsupported show format", 1),
        ('format = "something"\n', "format", "expected 'animatronic-show/1'", 1),
        (HEADER + "rat = 100\n", "rat", "did you mean 'rate'", 3),
        (HEADER + 'rate = "fast"\n', "rate", "expected a number, got a string", 3),

        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[-1.0, 0.5]]\n', "tracks[0].keys[0]", "negative", 6),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[nan, 0.5]]\n', "tracks[0].keys[0]", "finite", 6),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [\n  [1.0, 0.5],\n  [0.5, 0.2],\n]\n', "tracks[0].keys[1]", "sorted", 8),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0.0, 1.5]]\n', "tracks[0].keys[0]", "outside the range 0..1", 6),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jw"\n', "tracks[0].control", "did you mean 'jaw'", 5),
        (HEADER + '[[tracks]]\nname = "j"\nstring = "z"\n', "tracks[0].string", "unknown string 'z'", 5),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0.0, 0.5, "bouncy"]]\n', "tracks[0].keys[0]", "unknown easing 'bouncy'", 6),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nmute = "yes"\n', "tracks[0].mute", "expected true or false", 6),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\nstring = "e"\n', "tracks[0]", "exactly one of", 3),
        (HEADER + '[[tracks]]\nname = "j"\ncontrol = "jaw"\n[[tracks]]\nname = "j"\ncontrol = "nod"\n', "tracks[1].name", "used twice", 7),
        (HEADER + '[channels.q]\nid = 1\n', "channels.q", "unknown string 'q'; expected one of: a, b", 3),
        (HEADER + '[channels.a]\nid = 1\ndirection = 2\n', "channels.a.direction", "expected 1 or -1", 5),
        (HEADER + '[channels.a]\nid = 1\n[channels.b]\nid = 1\n', "channels.b.id", "also used by string 'a'", 6),
        (HEADER + '[channels.a]\nid = 1\nzero = 5000\n', "channels.a.zero", "outside min..max", 5),
        (HEADER + '[channels.a]\nide = 1\n', "channels.a.ide", "did you mean 'id'", 4),
        (HEADER + '[audio]\npath = 3\n', "audio.path", "expected a string", 4),
        (HEADER + '[audio]\npath = "a.wav"\nsha256 = "xyz"\n', "audio.sha256", "64 hexadecimal", 5),
    ],
)
def test_bad_input_names_place(text: str, where: str | None, words: str, line: int | None) -> None:
    e = _err(text)
    assert e.file == "bad.show"
    assert words in e.message
    assert e.where == where or (where is None and e.where in (None, "(top level)"))
    if line is not None:
        assert e.line == line
        assert f"bad.show:{line}:" in str(e)


def test_unknown_rig() -> None:
    e = _err('format = "animatronic-show/1"\nrig = "hed"\n')
    assert e.where == "rig" and "did you mean 'head'" in e.message


def test_missing_rig_file(tmp_path: Path) -> None:
    p = tmp_path / "x.show"
    p.write_text('format = "animatronic-show/1"\nrig = "nothere.rig"\n')
    with pytest.raises(UserError) as info:
        load_show(p)
    assert "rig file not found" in str(info.value)
    assert "nothere.rig" in str(info.value)


def test_missing_and_non_text_files(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="show file not found"):
        load_show(tmp_path / "nope.show")
    b = tmp_path / "bin.show"
    b.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(UserError, match="not a text file"):
        load_show(b)
    with pytest.raises(UserError, match="is a folder"):
        load_show(tmp_path)


def test_loading_never_runs_code(tmp_path: Path) -> None:
    # TOML has no code; a string that looks like code stays a string.
    marker = tmp_path / "pwned"
    p = tmp_path / "x.show"
    p.write_text(f'format = "animatronic-show/1"\ntitle = "__import__(\'os\').system(\'touch {marker}\')"\n')
    show, _ = load_show(p)
    assert "__import__" in show.title
    assert not marker.exists()
