"""Calibrated channels into the show file: only the four keys change, atomically."""

from __future__ import annotations

from pathlib import Path

import pytest

from animatronic.calibrate.showfile import calibrated_channel, write_channels
from animatronic.errors import UserError
from animatronic.show import load_show
from animatronic.show.model import Channel
from animatronic.tui.calibrate_view import gauge

PLAIN = """\
format = "animatronic-show/1"
rig = "head"
duration = 1.0

[[tracks]]
name = "jaw"
control = "jaw"
keys = [[0.0, 0.0, "linear"], [1.0, 1.0, "linear"]]
"""


def test_direction_and_limits_follow_the_marks():
    ch = Channel("e", 5, spool_radius_mm=8.0)
    up = calibrated_channel(ch, 2100, 2400)
    assert (up.zero, up.direction, up.min, up.max) == (2100, 1, 2036, 2400)
    down = calibrated_channel(ch, 2100, 1800)
    assert (down.zero, down.direction, down.min, down.max) == (2100, -1, 1800, 2164)
    edge = calibrated_channel(ch, 30, 400)
    assert edge.min == 0 and edge.spool_radius_mm == 8.0 and edge.id == 5
    with pytest.raises(ValueError):
        calibrated_channel(ch, 2000, 2000)


def test_a_show_without_channels_gets_tables_that_load(tmp_path: Path):
    p = tmp_path / "plain.show"
    p.write_text(PLAIN, encoding="utf-8")
    show, _ = load_show(p)
    new = {"e": calibrated_channel(Channel("e", 5), 2150, 2350), "a": calibrated_channel(Channel("a", 1), 2000, 1700)}
    write_channels(show, PLAIN, new)
    text = p.read_text(encoding="utf-8")
    # Nothing the file had moved: the new channel tables go between the head and the tracks.
    head, tracks = PLAIN[: PLAIN.index("[[tracks]]")], PLAIN[PLAIN.index("[[tracks]]") :]
    assert text.startswith(head) and text.endswith("\n\n" + tracks)
    assert text[len(head) :].startswith("[channels.e]\nid = 5\nzero = 2150.0\n")
    again, _ = load_show(p)
    assert again.channels["e"] == new["e"] and again.channels["a"] == new["a"]
    assert again.tracks == show.tracks


def test_a_show_changed_on_disk_meanwhile_is_not_overwritten(tmp_path: Path):
    p = tmp_path / "plain.show"
    p.write_text(PLAIN, encoding="utf-8")
    show, _ = load_show(p)
    edited = PLAIN.replace("duration = 1.0", "duration = 1.5")
    p.write_text(edited, encoding="utf-8")
    with pytest.raises(UserError, match="changed on disk.*marked: e: zero 2150, direction \\+1"):
        write_channels(show, PLAIN, {"e": calibrated_channel(Channel("e", 5), 2150, 2350)})
    assert p.read_text(encoding="utf-8") == edited
    assert not [q for q in tmp_path.iterdir() if q.name.endswith(".tmp")]


def test_gauge_marks_taut_max_goal_and_present():
    line = gauge(41, present=2200, goal=2200, zero=2100, max_pull=2300).plain
    cells = line[:41]
    assert cells.index("│") < cells.index("●") < cells.index("┃")
    assert cells.index("●") == 20  # half way between taut and max
    assert line.endswith("2050..2350")


def test_the_files_number_style_is_kept(tmp_path: Path):
    text = PLAIN + "\n[channels.e]\nid = 5\nzero = 2048.0  # from 'new'\ndirection = 1\nmin = 1984.0\nmax = 2308.0\n"
    p = tmp_path / "floats.show"
    p.write_text(text, encoding="utf-8")
    show, _ = load_show(p)
    write_channels(show, text, {"e": calibrated_channel(show.channels["e"], 2198, 1900)})
    assert p.read_text(encoding="utf-8") == text.replace("zero = 2048.0", "zero = 2198.0").replace(
        "direction = 1\nmin = 1984.0\nmax = 2308.0", "direction = -1\nmin = 1900.0\nmax = 2262.0")
