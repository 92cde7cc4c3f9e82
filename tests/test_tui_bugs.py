"""Issue 11, bugs 2–9: each test failed before its fix."""

from __future__ import annotations

import unicodedata
from pathlib import Path

import pytest
from rich.color import Color
from textual import events
from textual.widgets import Input

from animatronic.tui.main_screen import SIDE_WIDTH
from animatronic.tui.timeline import GUTTER, MIN_TIME_CELLS, ROW_H, Timeline
from test_tui_app import SIZE, aio, keys_of, make_app, settle, show_path  # noqa: F401 - fixture


def burst(app, *keys: str) -> None:
    """Send keys the way a fast typist (or a paste) does: all queued before any is handled."""
    for key in keys:
        try:
            char = unicodedata.lookup(key.upper().replace("_", " ")) if len(key) > 1 else key
        except KeyError:
            char = None
        ev = events.Key(key, char)
        ev.set_sender(app)
        app._driver.send_message(ev)


def messages(app) -> list[str]:
    return [str(n.message) for n in app._notifications]


def bg_at(strip, x: int) -> Color | None:
    pos = 0
    for seg in strip:
        if pos <= x < pos + len(seg.text):
            return seg.style.bgcolor if seg.style else None
        pos += len(seg.text)
    return None


PLAYHEAD_RED = Color.parse("#d70000")


@aio
async def test_bug2_the_playhead_is_a_line_across_every_row(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press(*["right"] * 7)  # 0.35 s: cell 7
        tl = app.query_one(Timeline)
        x = GUTTER + 7
        rows = range(1, tl.top + 2 * ROW_H)
        strips = [tl.render_line(y) for y in rows]
        assert all(bg_at(s, x) == PLAYHEAD_RED for s in strips), [bg_at(s, x) for s in strips]
        assert not any(bg_at(s, x + 1) == PLAYHEAD_RED for s in strips)


@aio
async def test_bug3_a_focused_inspector_field_shows_what_you_type(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop", "enter")
        field = app.query_one("#key-v", Input)
        assert field.has_focus
        assert field.content_region.height >= 1 and field.region.height == 1  # no border eats the line
        await pilot.press("end", "backspace", "5")
        assert field.value == "0.5"


@aio
async def test_bug4_no_select_null_easing_after_a_gesture_at_the_end(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop", "end", "g", "enter")
        await pilot.pause(0.2)
        assert not [m for m in messages(app) if "easing" in m], messages(app)
        assert [e.label for e in app.editor._undo] == ["gesture 'nod' at 4.000 s"]


@aio
async def test_bug5_a_burst_of_easing_keys_ends_where_slow_keys_do(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop")
        burst(app, "e", "e", "e", "e")
        await pilot.pause(0.3)
        await settle(pilot)
        # smooth → ease-in → ease-out → bezier → step, four steps of history and no more.
        assert keys_of(app, 0)[1][2] == "step"
        assert [e.label for e in app.editor._undo] == [
            "easing ease-in on 'jaw'", "easing ease-out on 'jaw'", "easing bezier on 'jaw'", "easing step on 'jaw'"]
        for ease in ["bezier", "ease-out", "ease-in", "smooth"]:
            await pilot.press("ctrl+z")
            await pilot.pause()
            assert keys_of(app, 0)[1][2] == ease
        assert not app.editor.can_undo and not app.editor.dirty


# -- bug 7: --audio means one thing; edit --new makes what new makes ----------------------------------


class _Ran:
    app = None


def _fake_terminal(monkeypatch) -> type[_Ran]:
    import sys

    from animatronic.tui.app import EditorApp

    monkeypatch.setattr(sys.stdin, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True, raising=False)

    def run(self, *a, **kw):
        _Ran.app = self

    monkeypatch.setattr(EditorApp, "run", run)
    _Ran.app = None
    return _Ran


def test_bug7_edit_new_with_audio_generates_tracks_like_new(show_path: Path, monkeypatch, capsys) -> None:
    from animatronic.cli import main
    from animatronic.show import load_show

    ran = _fake_terminal(monkeypatch)
    new = show_path.parent / "x.show"
    assert main(["edit", "--new", str(new), "--audio", str(show_path.parent / "voice.wav")]) == 0
    show, _ = load_show(new)
    assert [t.name for t in show.tracks] == ["jaw", "nod", "brow", "tilt", "turn", "breath"]
    assert all(t.generator is not None for t in show.tracks) and show.audio == "voice.wav" and show.audio_sha256
    assert len(show.channels) == 9
    assert ran.app is not None and ran.app.audio_device == "default" and ran.app.show.path.name == "x.show"


def test_bug7_sound_output_is_audio_device_or_no_audio(show_path: Path, monkeypatch, capsys) -> None:
    from animatronic.cli import main

    ran = _fake_terminal(monkeypatch)
    assert main(["edit", str(show_path), "--audio-device", "null"]) == 0
    assert ran.app.audio_device == "null"
    assert main(["edit", str(show_path), "--no-audio"]) == 0
    assert ran.app.audio_device is None
    before = show_path.read_text()
    assert main(["edit", str(show_path), "--audio", "null"]) == 2
    err = capsys.readouterr().err
    assert "--audio is for a new show" in err and "--audio-device" in err and err.count("\n") == 1
    assert show_path.read_text() == before
    empty = show_path.parent / "empty.show"
    assert main(["edit", "--new", str(empty), "--duration", "12"]) == 0
    assert ran.app.duration == 12.0 and ran.app.show.tracks == []


# -- bug 8: narrow terminals ------------------------------------------------------------------------

MANY = """
format = "animatronic-show/1"
title = "many tracks"
rig = "head"
rate = 100
duration = 8.0
""" + "".join(
    f'\n[[tracks]]\nname = "t{i}"\ncontrol = "{c}"\nkeys = [[0.0, 0.0], [{1 + i % 5}.0, 0.5], [6.0, 0.0]]\n'
    for i, c in enumerate(["jaw", "nod", "tilt", "turn", "brow", "breath"] * 2)
)


@pytest.fixture
def many_path(tmp_path: Path) -> Path:
    p = tmp_path / "many.show"
    p.write_text(MANY, encoding="utf-8")
    return p


@pytest.mark.parametrize("size", [(80, 24), (60, 16)])
@aio
async def test_bug8_narrow_terminals_keep_a_usable_timeline(many_path: Path, size) -> None:
    app = make_app(many_path)
    async with app.run_test(size=size) as pilot:
        await settle(pilot)
        tl = app.timeline
        assert tl.view_width >= MIN_TIME_CELLS  # was 23 cells at 80×24, 3 at 60×16
        assert not app.screen.query_one("#side").display
        await pilot.press("I")  # asked for: the inspector comes, the timeline keeps room
        assert app.screen.query_one("#side").display and app.screen.query_one("#side").size.width >= 24
        await pilot.press("I")
        assert not app.screen.query_one("#side").display and tl.view_width >= MIN_TIME_CELLS


@aio
async def test_bug8_a_key_hides_the_inspector(many_path: Path) -> None:
    app = make_app(many_path)
    async with app.run_test(size=(120, 34)) as pilot:
        await settle(pilot)
        wide = app.timeline.view_width
        assert app.screen.query_one("#side").display
        await pilot.press("I")
        assert not app.screen.query_one("#side").display and app.timeline.view_width == wide + SIDE_WIDTH


def _track_on_screen(app) -> bool:
    tl = app.timeline
    y = app.state.track * ROW_H - tl.scroll_y
    return 0 <= y and y + ROW_H <= tl.tracks_height


@aio
async def test_bug8_the_selected_track_stays_in_view_after_a_resize(many_path: Path) -> None:
    app = make_app(many_path)
    async with app.run_test(size=(120, 50)) as pilot:
        await settle(pilot)
        await pilot.press(*["down"] * 10)
        assert app.state.track == 10 and _track_on_screen(app)
        await pilot.resize_terminal(80, 16)
        await pilot.pause()
        assert _track_on_screen(app)
        await pilot.resize_terminal(60, 24)
        await pilot.pause()
        assert _track_on_screen(app)


@aio
async def test_bug8_scrolling_never_shows_half_a_track(many_path: Path) -> None:
    app = make_app(many_path)
    async with app.run_test(size=(100, 20)) as pilot:
        await settle(pilot)
        tl = app.timeline
        for _ in range(4):  # a wheel that scrolls one line at a time
            tl.scroll_relative(y=1, animate=False)
            await pilot.pause()
            assert tl.scroll_y % ROW_H == 0
        assert tl.scroll_y > 0
        for _ in range(7):
            await pilot.press("down")
            assert tl.scroll_y % ROW_H == 0
        tl.scroll_relative(y=-2, animate=False)
        await pilot.pause()
        assert tl.scroll_y % ROW_H == 0


@aio
async def test_bug8_the_footer_fits_at_80_columns(many_path: Path) -> None:
    from textual.widgets import Footer

    app = make_app(many_path)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        footer = app.screen.query_one(Footer)
        keys = [w for w in footer.children if w.display]
        assert footer.compact and keys
        assert sum(w.outer_size.width for w in keys) <= 80
        # Below 70 columns there is no room for it: the status line says "? help" instead.
        await pilot.resize_terminal(60, 16)
        await pilot.pause()
        assert not footer.display and "? help" in str(app.state.status.render())


# -- bug 9: the small ones ----------------------------------------------------------------------------


@aio
async def test_bug9_zoom_label_and_zoom_stops_at_the_whole_show(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        app.state.cps = 46.4922
        await pilot.pause()
        text = str(app.state.status.render())
        assert "zoom 46.5 cells/s" in text and "46.4922" not in text
        for _ in range(12):
            await pilot.press("minus")
        assert app.state.cps == pytest.approx(app.timeline.view_width / app.state.duration)


def _ruler_time(app) -> str:
    return app.timeline.render_line(0).text[: app.timeline.gutter_w - 1].strip()


@aio
async def test_bug9_one_time_readout_during_play(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("space")
        texts = []
        for _ in range(6):
            await pilot.pause(0.05)
            status = str(app.state.status.render())
            # Playing: the ruler (at the playhead) is the one time readout; it is the clock's.
            texts.append((status.startswith("▶ playing / 4.000"), _ruler_time(app) == f"{app.state.playhead:.3f}"))
        await pilot.press("space")
        assert all(a and b for a, b in texts), texts
        # Stopped: both say the same.
        status = str(app.state.status.render()).split("/")[0].strip("▶■ ")
        assert status == _ruler_time(app) == f"{app.state.playhead:.3f}"


@aio
async def test_bug9_the_recovery_offer_shows_its_keys(show_path: Path) -> None:
    from animatronic.tui.screens import RecoveryScreen
    from textual.widgets import Button

    app = make_app(show_path)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        app.push_screen(RecoveryScreen("t.show", "today", "note"))
        await pilot.pause()
        labels = [str(b.label) for b in app.screen.query(Button)]
        assert labels == ["Restore [r]", "Discard [d]", "Not now [k/esc]"], labels
        assert all(b.region.right <= 80 and b.region.width > 0 for b in app.screen.query(Button))


@aio
async def test_bug9_the_span_is_shaded_across_the_tracks(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press(*["right"] * 10, "i", *["right"] * 10, "o")
        tl = app.timeline
        x_in, x_out = GUTTER + 15, GUTTER + 35
        for y in range(tl.top, tl.top + 2 * ROW_H):
            strip = tl.render_line(y)
            assert bg_at(strip, x_in) in (SPAN, SPAN_SEL) and bg_at(strip, x_out) not in (SPAN, SPAN_SEL)


SPAN, SPAN_SEL = Color.parse("#26263e"), Color.parse("#363656")


@aio
async def test_bug9_no_horizontal_scrollbar_under_the_gutter(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("plus", "plus", "plus")
        tl = app.timeline
        assert tl.max_scroll_x > 0 and tl.scrollbar_size_horizontal == 0


@aio
async def test_bug9_a_whole_number_for_a_float_parameter_is_saved_as_a_float(show_path: Path) -> None:
    text = show_path.read_text() + '\n[[tracks]]\nname = "auto"\ncontrol = "nod"\n[tracks.generator]\nkind = "nod"\nlead_ms = 80.0\n'
    show_path.write_text(text)
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("down", "down")
        await pilot.pause()
        field = next(w for w in app.query(Input) if w.name == "lead_ms")
        field.focus()
        field.value = "150"
        await pilot.press("enter", "ctrl+s")
        lead = app.show.tracks[2].generator.params["lead_ms"]
        assert lead == 150.0 and type(lead) is float  # in memory too, not only in the file
    assert "lead_ms = 150.0" in show_path.read_text()


@aio
async def test_bug9_page_up_and_down_move_a_screenful_of_tracks(many_path: Path) -> None:
    app = make_app(many_path)
    async with app.run_test(size=(120, 20)) as pilot:
        await settle(pilot)
        page = app.timeline.page_tracks()
        assert 1 < page < 12
        await pilot.press("pagedown")
        assert app.state.track == page and _track_on_screen(app)
        await pilot.press("pagedown", "pagedown", "pagedown")
        assert app.state.track == 11
        await pilot.press("pageup")
        assert app.state.track == 11 - page and _track_on_screen(app)


@aio
async def test_bug9_your_own_gestures_do_not_change_what_g_enter_inserts(show_path: Path) -> None:
    from animatronic.tui.gestures import Gesture, save_gesture
    from animatronic.show.model import Key

    save_gesture(Gesture("aaa first", {"jaw": [Key(0.0, 0.0), Key(0.5, 0.4), Key(1.0, 0.0)]}), show_path.parent / "gestures")
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("down", "shift+right", "shift+right", "g", "enter")
        await pilot.pause()
        assert app.editor._undo[-1].label == "gesture 'nod' at 1.000 s"


@aio
async def test_a_submitted_field_shows_the_value_the_edit_made(show_path: Path) -> None:
    """A typed value that is clamped or rounded is shown as it was set, not as typed
    (the field kept the typed text, so a clamp or a fitted handle went unseen)."""
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop")  # jaw key 2: 1.0 s, 0.8
        await pilot.press("enter")  # the value field
        field = app.screen.query_one("#key-v", Input)
        assert field.has_focus and field.value == "0.8"
        field.value = "7"
        await pilot.press("enter")
        await pilot.pause()
        assert app.show.tracks[0].keys[1].v == 1.0 and field.has_focus and field.value == "1"
        t = app.screen.query_one("#key-t", Input)
        t.focus()
        t.value = "1.23456"
        await pilot.press("enter")
        await pilot.pause()
        assert app.show.tracks[0].keys[1].t == 1.235 and t.value == "1.235"
        h = app.screen.query_one("#key-h", Input)
        h.focus()
        h.value = "0.2 0.5 0.6 30"
        await pilot.press("enter")
        await pilot.pause()
        k = app.show.tracks[0].keys[1]
        assert k.handles is not None and k.handles[3] < 30 and h.value == " ".join(f"{x:g}" for x in k.handles)
        # A bad value keeps what was typed (to be corrected), with the error said.
        field.focus()
        field.value = "abc"
        await pilot.press("enter")
        await pilot.pause()
        assert field.value == "abc" and app.show.tracks[0].keys[1].v == 1.0
