"""Per-string leads: ``[channels.X] lead_ms`` moves one string's frames earlier in render,
play's frames and FSEQ, on top of the bus lead; check and the analysis keep the show's timing."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.errors import UserError
from animatronic.pipeline import apply_leads, render_show
from animatronic.render import channels_for
from animatronic.rig import load_rig
from animatronic.show import Channel, Key, Show, Track, load_show, save_show

RIG = load_rig("head")
E = RIG.string_ids.index("e")
B = RIG.string_ids.index("b")


def ramp_show(**leads: float) -> Show:
    # jaw ramps 0 → 1 over 1 s (e: 0 → 3 mm), nod ramps 0 → 1 (b: 0 → 5 mm)
    show = Show(tracks=[
        Track("jaw", control="jaw", keys=[Key(0, 0, "linear"), Key(1, 1, "linear"), Key(2, 1, "linear")]),
        Track("nod", control="nod", keys=[Key(0, 0, "linear"), Key(1, 1, "linear"), Key(2, 1, "linear")]),
    ])
    for i, sid in enumerate(RIG.strings):
        if sid in leads:
            show.channels[sid] = Channel(string=sid, id=i + 1, lead_ms=leads[sid])
    return show


def test_a_lead_moves_only_its_string_earlier() -> None:
    show = ramp_show(e=50.0)
    plain = render_show(show, RIG).frames.pulls
    led = render_show(show, RIG, leads=True).frames.pulls
    # frame i of e is the show's frame i + 5 (50 ms at 100 Hz); the end holds
    np.testing.assert_allclose(led[:-5, E], plain[5:, E])
    np.testing.assert_allclose(led[-5:, E], plain[-1, E])
    assert led[10, E] == pytest.approx(0.15 * 3.0)  # at 0.10 s the show's 0.15 s
    np.testing.assert_array_equal(np.delete(led, E, axis=1), np.delete(plain, E, axis=1))


def test_fractional_and_negative_leads_interpolate_and_hold() -> None:
    show = ramp_show(e=25.0, b=-30.0)
    led = render_show(show, RIG, leads=True).frames.pulls
    assert led[40, E] == pytest.approx(0.425 * 3.0)  # 2.5 frames between two frames
    assert led[40, B] == pytest.approx(0.37 * 5.0)   # 30 ms later
    assert led[0, B] == 0.0 and led[2, B] == 0.0     # before the start: the first pose holds


def test_no_lead_gives_the_same_object() -> None:
    fr = render_show(ramp_show(), RIG).frames
    assert apply_leads(fr, channels_for(ramp_show(), RIG)) is fr


def test_lead_in_the_file_round_trips_and_keeps_comments(write_show) -> None:
    p = write_show("""
        format = "animatronic-show/1"
        rig = "head"
        duration = 2.0

        [channels.e]   # the chin
        id = 5
        lead_ms = 120   # measured on video
        """)
    show, _ = load_show(p)
    assert show.channels["e"].lead_ms == 120.0
    show.channels["e"].lead_ms = 95.5
    save_show(show)
    text = p.read_text()
    assert "lead_ms = 95.5   # measured on video" in text and "# the chin" in text
    assert load_show(p)[0].channels["e"].lead_ms == 95.5
    # a channel without a lead writes none
    show.channels["e"].lead_ms = 0.0
    save_show(show)
    assert load_show(p)[0].channels["e"].lead_ms == 0.0


def test_a_lead_out_of_range_names_line_and_key(write_show, capsys) -> None:
    p = write_show("""
        format = "animatronic-show/1"
        rig = "head"
        duration = 2.0

        [channels.e]
        id = 5
        lead_ms = 1500
        """)
    with pytest.raises(UserError) as exc:
        load_show(p)
    assert "channels.e.lead_ms" in str(exc.value) and ":7:" in str(exc.value)
    assert main(["check", str(p)]) == 2
    assert "1000" in capsys.readouterr().err


def _csv(path: Path) -> np.ndarray:
    rows = list(csv.reader(path.open()))
    return np.array(rows[1:], float)


def test_render_csv_and_fseq_carry_the_lead(write_show, tmp_path: Path) -> None:
    text = """
        format = "animatronic-show/1"
        rig = "head"
        duration = 2.0
        [channels.e]
        id = 5
        {lead}
        [[tracks]]
        name = "jaw"
        control = "jaw"
        keys = [[0.0, 0.0, "linear"], [1.0, 1.0, "linear"], [2.0, 1.0, "linear"]]
        """
    plain = write_show(text.format(lead=""), "plain.show")
    led = write_show(text.format(lead="lead_ms = 100"), "led.show")
    for p in (plain, led):
        assert main(["render", str(p), "-o", str(tmp_path / (p.stem + ".csv")), "-q"]) == 0
    a, b = _csv(tmp_path / "plain.csv"), _csv(tmp_path / "led.csv")
    np.testing.assert_allclose(b[:-10, 1 + E], a[10:, 1 + E], atol=1e-4)
    np.testing.assert_array_equal(b[:, 0], a[:, 0])  # the time column is the show's
    # FSEQ: the same frames, as ticks
    for p in (plain, led):
        assert main(["render", str(p), "-o", str(tmp_path / (p.stem + ".fseq")), "-q"]) == 0
    fa, fb = (tmp_path / "plain.fseq").read_bytes(), (tmp_path / "led.fseq").read_bytes()
    assert fa != fb and len(fa) > 0


def test_play_frames_carry_the_lead() -> None:
    from animatronic.playback.player import bus_frames

    show = ramp_show(e=50.0)
    fr = bus_frames(show, RIG, render_show(show, RIG, leads=True).frames, "ticks")
    base = bus_frames(show, RIG, render_show(show, RIG).frames, "ticks")
    a, b = np.asarray(base.values), np.asarray(fr.values)
    np.testing.assert_array_equal(b[:-5, E], a[5:, E])


@pytest.mark.realtime
def test_play_sends_the_led_frames(write_show, tmp_path: Path) -> None:
    p = write_show("""
        format = "animatronic-show/1"
        rig = "head"
        duration = 0.4
        [channels.e]
        id = 5
        lead_ms = 100
        [[tracks]]
        name = "jaw"
        control = "jaw"
        keys = [[0.0, 0.0, "linear"], [0.4, 1.0, "linear"]]
        """)
    log, out = tmp_path / "log.csv", tmp_path / "r.csv"
    assert main(["play", str(p), "--port", "sim", "--no-audio", "-q", "--log", str(log)]) == 0
    assert main(["render", str(p), "-o", str(out), "--units", "ticks", "-q"]) == 0
    sent = list(csv.DictReader(log.open()))
    ticks = _csv(out)
    assert len(sent) > 20
    for row in sent:
        assert int(row["e"]) == ticks[int(row["frame"]), 1 + E]
    # frame 0 of e is already the pull at 0.1 s (a quarter of the way)
    assert int(sent[0]["e"]) == round(2048 + 0.25 * 3.0 / (2 * np.pi * 10) * 4096)


def test_info_lists_the_leads_only_when_a_string_has_one(write_show, capsys) -> None:
    text = """
        format = "animatronic-show/1"
        rig = "head"
        duration = 1.0
        [channels.e]
        id = 5
        {lead}
        """
    plain = write_show(text.format(lead=""), "plain.show")
    led = write_show(text.format(lead="lead_ms = 120"), "led.show")
    assert main(["info", str(plain)]) == 0
    assert "lead ms" not in capsys.readouterr().out
    assert main(["info", str(led)]) == 0
    out = capsys.readouterr().out
    assert "lead ms" in out and any(line.startswith("│ e ") and line.rstrip("│ ").endswith("120") for line in out.splitlines())
