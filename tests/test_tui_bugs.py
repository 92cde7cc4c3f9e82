"""Issue 11, bugs 2–9: each test failed before its fix."""

from __future__ import annotations

import unicodedata
from pathlib import Path

from rich.color import Color
from textual import events
from textual.widgets import Input

from animatronic.tui.timeline import GUTTER, ROW_H, Timeline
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
        # smooth → ease-in → ease-out → step → linear, four steps of history and no more.
        assert keys_of(app, 0)[1][2] == "linear"
        assert [e.label for e in app.editor._undo] == [
            "easing ease-in on 'jaw'", "easing ease-out on 'jaw'", "easing step on 'jaw'", "easing linear on 'jaw'"]
        for ease in ["step", "ease-out", "ease-in", "smooth"]:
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
