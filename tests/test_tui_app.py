"""The editor app driven by keys and mouse (App.run_test + Pilot): every editing action
changes the show as expected, undo/redo restore it, save → reload gives the same show,
the quit guard and the recovery file work."""

from __future__ import annotations

import asyncio
import dataclasses
import functools
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from animatronic.show import load_show
from animatronic.tui.app import EditorApp
from animatronic.tui.recovery import recovery_path
from animatronic.tui.screens import AddTrackScreen, GestureScreen, HelpScreen, NameScreen, QuitScreen, RecoveryScreen
from animatronic.tui.timeline import GUTTER, ROW_H, Timeline

SIZE = (120, 32)


def aio(fn):
    """Run an async test in its own event loop (no pytest plugin needed)."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        return asyncio.run(fn(*args, **kwargs))

    return run

SHOW = """
format = "animatronic-show/1"
title = "pilot test"
rig = "head"
rate = 100

[audio]
path = "voice.wav"

# the jaw, by hand
[[tracks]]
name = "jaw"
control = "jaw"
keys = [
  [0.0, 0.0, "smooth"],
  [1.0, 0.8, "smooth"],
  [2.0, 0.1, "linear"],
]

[[tracks]]
name = "nod"
control = "nod"
keys = [[0.5, 0.0, "smooth"], [1.5, 0.5, "smooth"]]
"""


@pytest.fixture
def show_path(tmp_path: Path) -> Path:
    sr = 8000
    t = np.arange(int(sr * 4.0)) / sr
    sf.write(tmp_path / "voice.wav", (0.4 * np.sin(2 * np.pi * 150 * t) * (t % 1.0 < 0.6)).astype(np.float32), sr)
    p = tmp_path / "t.show"
    p.write_text(textwrap.dedent(SHOW).lstrip(), encoding="utf-8")
    return p


def make_app(path: Path, **kw) -> EditorApp:
    show, rig = load_show(path)
    from animatronic.pipeline import show_duration

    kw.setdefault("audio_device", "null")
    kw.setdefault("gesture_folder", path.parent / "gestures")
    return EditorApp(show, rig, duration=show_duration(show), **kw)


def keys_of(app: EditorApp, ti: int) -> list[tuple[float, float, str]]:
    return [(k.t, k.v, k.ease) for k in app.show.tracks[ti].keys]


def state(app: EditorApp) -> list:
    return [(t.name, t.target, t.gain, t.mute, [(k.t, k.v, k.ease) for k in t.keys]) for t in app.show.tracks]


async def settle(pilot) -> None:
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


@aio
async def test_opens_and_draws_tracks_and_waveform(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        tl = app.query_one(Timeline)
        assert app.state.envelope is not None and app.state.envelope.duration == 4.0
        lines = [tl.render_line(y).text for y in range(tl.top + 2 * ROW_H)]
        assert lines[0][GUTTER:].startswith("▼")  # playhead at 0 on the ruler
        assert any(c in "⣿⣶⣤" for c in lines[1][GUTTER:])  # waveform
        assert "jaw" in lines[tl.top] and "→ jaw" in lines[tl.top + 1] and "3 keys" in lines[tl.top + 2]
        assert "◆" in "".join(lines[tl.top : tl.top + ROW_H])
        assert app.title == "pilot test" and app.sub_title == "t.show"


@aio
async def test_add_key_at_playhead_then_undo_redo(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        before = state(app)
        await pilot.press("shift+right")  # 10 cells at 20 cells/s
        assert app.state.playhead == pytest.approx(0.5)
        await pilot.press("k")
        ks = keys_of(app, 0)
        assert len(ks) == 4 and ks[1][0] == 0.5 and 0.3 < ks[1][1] < 0.5
        assert app.state.key == 1 and "modified" in app.sub_title
        after = state(app)
        await pilot.press("ctrl+z")
        assert state(app) == before and "modified" not in app.sub_title
        await pilot.press("ctrl+y")
        assert state(app) == after


@aio
async def test_select_next_key_delete_move_nudge_ease(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop")  # the next key after the playhead: jaw's second (1.0 s)
        assert app.state.key == 1 and app.state.playhead == 1.0
        await pilot.press("ctrl+right", "greater_than_sign")  # two cells later: +0.1 s
        assert keys_of(app, 0)[1][:2] == (1.1, 0.8)
        await pilot.press("less_than_sign")
        assert keys_of(app, 0)[1][0] == 1.05
        await pilot.press("shift+up")  # +5 % of 0..1
        assert keys_of(app, 0)[1][1] == 0.85
        await pilot.press("ctrl+down", "left_square_bracket")  # -1 % twice
        assert keys_of(app, 0)[1][1] == 0.83
        await pilot.press("e")
        assert keys_of(app, 0)[1][2] == "ease-in"
        await pilot.press("x")
        assert [k[0] for k in keys_of(app, 0)] == [0.0, 2.0]
        for _ in range(8):  # > < ctrl+→ shift+↑ ctrl+↓ [ e x
            await pilot.press("ctrl+z")
        assert keys_of(app, 0) == [(0.0, 0.0, "smooth"), (1.0, 0.8, "smooth"), (2.0, 0.1, "linear")]
        assert not app.editor.dirty


@aio
async def test_track_selection_mute_solo(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("down")
        assert app.state.track == 1
        await pilot.press("m")
        assert app.show.tracks[1].mute
        muted, serial = state(app), app.editor.serial
        await pilot.press("up", "s")
        assert app.state.solo == {"jaw"} and app.state.effective_mute(app.show.tracks[1])
        # Solo is a view setting, not a show edit: the show and its history are untouched.
        assert state(app) == muted and app.editor.serial == serial
        await pilot.press("ctrl+z")
        assert not app.show.tracks[1].mute and app.state.solo == {"jaw"}


@aio
async def test_add_and_remove_track(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("a")
        screen = app.screen
        assert isinstance(screen, AddTrackScreen)
        from textual.widgets import Input, Select

        screen.query_one(Select).value = "control:turn"
        await pilot.pause()
        assert screen.query_one("#name", Input).value == "turn"
        await pilot.press("enter")
        await pilot.pause()
        assert [t.name for t in app.show.tracks] == ["jaw", "turn", "nod"]
        assert app.show.tracks[1].control == "turn" and app.state.track == 1
        await pilot.press("k")  # a key on the new track
        assert keys_of(app, 1) == [(0.0, 0.0, "smooth")]
        await pilot.press("X")
        assert [t.name for t in app.show.tracks] == ["jaw", "nod"]
        await pilot.press("ctrl+z")
        assert [t.name for t in app.show.tracks] == ["jaw", "turn", "nod"] and len(keys_of(app, 1)) == 1
        # A raw-string track.
        await pilot.press("a")
        app.screen.query_one(Select).value = "string:e"
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        assert app.show.tracks[2].string == "e" and app.show.tracks[2].name == "string e"


@aio
async def test_insert_builtin_gesture_and_save_and_reuse_own(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("down", *["shift+right"] * 4)  # nod track, 2.0 s
        await pilot.press("g")
        assert isinstance(app.screen, GestureScreen)
        await pilot.press("enter")  # the first: nod
        await pilot.pause()
        nod = keys_of(app, 1)
        assert [k[0] for k in nod] == [0.5, 1.5, 2.0, 2.25, 2.5, 2.75, 3.0]
        assert nod[3][1] == 1.0  # 0.5 held + 0.5, clamped to the nod range
        # Mark 1.5–3.0 s and save it as a gesture.
        await pilot.press("comma")  # the key before the playhead
        assert app.state.playhead == 1.5
        await pilot.press("i", *["shift+right"] * 3, "o")
        assert (app.state.mark_in, app.state.mark_out) == (1.5, 3.0)
        await pilot.press("G")
        assert isinstance(app.screen, NameScreen)
        await pilot.press(*"double", "enter")
        await pilot.pause()
        path = show_path.parent / "gestures" / "double.gesture"
        assert path.exists() and app.gestures[-1].name == "double" and app.gestures[0].name == "nod"
        assert set(app.gestures[-1].parts) == {"jaw", "nod"}  # jaw has a key at 2.0 s
        # Reuse: the palette action inserts it on an empty new track.
        app.editor.add_track("nod 2", control="nod", index=0)
        app.state.edited()
        app.state.track = 0
        await pilot.press("end")
        app.state.playhead = 0.0
        await app.run_action("insert_named_gesture('double')", app.state)
        await pilot.pause()
        assert [k[:2] for k in keys_of(app, 0)] == [(0.0, 0.0), (0.5, 0.0), (0.75, 0.5), (1.0, -0.15), (1.25, 0.4), (1.5, 0.0)]


@aio
async def test_mouse_drag_moves_a_key_in_one_undo_step(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        tl = app.timeline
        # jaw key 1 at 1.0 s = cell 20, value 0.8 → dot row round(0.2 × 11) = 2, line 0.
        x, y = GUTTER + 20, tl.top + 0
        await pilot.mouse_down(Timeline, offset=(x, y))
        assert app.state.key == 1
        await pilot.hover(Timeline, offset=(x + 4, y + 1))
        await pilot.hover(Timeline, offset=(x + 6, y + 1))
        await pilot.mouse_up(Timeline, offset=(x + 6, y + 1))
        await pilot.pause()
        t, v, _ = keys_of(app, 0)[1]
        assert t == 1.3  # 6 cells at 20 cells/s
        assert v == pytest.approx(0.8 - 4 / 11, abs=1e-4)  # one line = 4 dot rows of 12
        assert len(app.editor._undo) == 1
        await pilot.press("ctrl+z")
        assert keys_of(app, 0)[1][:2] == (1.0, 0.8)


@aio
async def test_click_on_ruler_seeks_and_zoom(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.click(Timeline, offset=(GUTTER + 30, 0))
        assert app.state.playhead == 1.5 and app.transport.position() == 1.5
        await pilot.press("plus")
        assert app.state.cps == 30.0
        assert app.timeline.cell_of(1.5) == 30  # the playhead stays put on screen
        await pilot.press("minus")
        assert app.state.cps == pytest.approx(30 * 0.6667)
        await pilot.press("minus", "minus")  # never past the whole show (issue 11, bug 9)
        assert app.state.cps == app.state.fit_cps() == pytest.approx(app.timeline.view_width / 4.0)
        await pilot.press("f")
        assert app.state.cps * 4.0 == pytest.approx(app.timeline.view_width)
        await pilot.press("end")
        assert app.state.playhead == 4.0
        await pilot.press("home")
        assert app.state.playhead == 0.0


@aio
async def test_play_follows_the_audio_clock(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        # Every position the clock gives the UI, in order: the playhead must be the last one
        # (not a count of ticks), whatever the load on the machine.
        read: list[float] = []
        position = app.transport.position

        def recorded() -> float:
            read.append(position())
            return read[-1]

        app.transport.position = recorded  # type: ignore[method-assign]
        t0 = time.monotonic()
        await pilot.press("space")  # (Pilot waits for an idle process; playback keeps it busy)
        assert app.transport.playing
        # Wait for the work, not for a time: a loaded machine runs the UI's ticks and the
        # device's thread late (the audio lasts 4 s).
        deadline = time.monotonic() + 3.0
        while (app.state.playhead <= 0.2 or app.playhead_updates < 10) and time.monotonic() < deadline:
            await pilot.pause(0.02)
        ph, wall = app.state.playhead, time.monotonic() - t0
        # The audio clock runs at the wall clock's rate less the device's buffer lead.
        assert 0.2 < ph <= wall + 0.03 and ph == read[-1] and read == sorted(read)
        assert app.playhead_updates >= 10
        await pilot.press("space")
        p = app.transport.position()
        await pilot.pause(0.2)
        assert not app.transport.playing and app.transport.position() == p
        deadline = time.monotonic() + 3.0  # the tick after the stop shows where it stopped
        while app.state.playhead != p and time.monotonic() < deadline:
            await pilot.pause(0.02)
        assert app.state.playhead == p


@aio
async def test_inspector_edits_key_and_track(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop", "enter")
        from textual.widgets import Input

        field = app.query_one("#key-v", Input)
        assert field.has_focus and field.value == "0.8"
        field.value = "0.25"
        await pilot.press("enter")
        assert keys_of(app, 0)[1][1] == 0.25
        t_field = app.query_one("#key-t", Input)
        t_field.focus()
        t_field.value = "1.2345"
        await pilot.press("enter")
        assert keys_of(app, 0)[1][0] == 1.234 or keys_of(app, 0)[1][0] == 1.235
        g = app.query_one("#track-gain", Input)
        g.focus()
        g.value = "0.5"
        await pilot.press("enter")
        assert app.show.tracks[0].gain == 0.5
        g.value = "lots"
        await pilot.press("enter")
        assert app.show.tracks[0].gain == 0.5  # refused, with a notification
        n = app.query_one("#track-name", Input)
        n.focus()
        n.value = "mouth"
        await pilot.press("enter", "escape")
        assert app.show.tracks[0].name == "mouth" and app.timeline.has_focus
        from textual.widgets import Select

        app.query_one("#key-ease", Select).value = "step"
        await pilot.pause()
        assert keys_of(app, 0)[1][2] == "step"


@aio
async def test_inspector_edits_generator_parameters(show_path: Path) -> None:
    text = show_path.read_text() + textwrap.dedent(
        """
        [[tracks]]
        name = "auto jaw"
        control = "jaw"
        keys = []
        [tracks.generator]
        kind = "jaw"
        attack_ms = 15.0
        """
    )
    show_path.write_text(text)
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        tl = app.timeline
        first = app.state.generated.get("auto jaw")
        await pilot.press("down", "down")
        from textual.widgets import Input

        await pilot.pause()
        field = next(w for w in app.query(Input) if w.name == "attack_ms")
        assert field.value == "15.0"
        field.focus()
        field.value = "300.0"
        await pilot.press("enter")
        assert app.show.tracks[2].generator.params == {"attack_ms": 300.0}
        new = next(w for w in app.query(Input) if w.name == "+")
        new.focus()
        new.value = "release_ms = 400"
        await pilot.press("enter")
        await pilot.pause()
        assert app.show.tracks[2].generator.params == {"attack_ms": 300.0, "release_ms": 400}
        await settle(pilot)
        await pilot.pause(0.2)
        await settle(pilot)
        made_for, values = app.state.generated["auto jaw"].made_for, app.state.generated["auto jaw"].values
        assert made_for.generator.params == {"attack_ms": 300.0, "release_ms": 400}
        # Regenerated: slower attack/release, so a different, smoother curve …
        assert first is not None and not np.allclose(first.values, values)
        assert np.abs(np.diff(values)).mean() < np.abs(np.diff(first.values)).mean()
        # … and the very values the renderer uses.
        from animatronic.pipeline import render_show

        frames = render_show(dataclasses.replace(app.show, tracks=[app.show.tracks[2]]), app.editor.rig).frames
        assert np.allclose(frames.controls["jaw"], np.clip(values, 0, 1))
        assert app.state.mouth is not None and len(app.state.mouth.codes) > 0
        await pilot.press("ctrl+z", "ctrl+z")
        assert app.show.tracks[2].generator.params == {"attack_ms": 15.0}


@aio
async def test_save_then_reload_gives_the_same_show(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press(*["right"] * 7, "k", "shift+up", "down", "k", "e", "ctrl+s")
        assert not app.editor.dirty and not recovery_path(show_path).exists()
        edited = app.show.tracks
    again, _ = load_show(show_path)
    assert again.tracks == edited
    text = show_path.read_text()
    assert "# the jaw, by hand" in text and "[0.35, " in text


@aio
async def test_quit_guard(show_path: Path) -> None:
    original = show_path.read_text()
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("k", "right", "k")
        await pilot.press("q")
        assert isinstance(app.screen, QuitScreen)
        await pilot.press("escape")  # cancel: still editing
        assert not isinstance(app.screen, QuitScreen) and app.is_running
        await pilot.press("q", "d")  # discard
        await pilot.pause()
    assert not app.is_running
    assert show_path.read_text() == original and not recovery_path(show_path).exists()

    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("right", "k", "ctrl+q", "s")
        await pilot.pause()
    assert not app.is_running
    assert load_show(show_path)[0].tracks == app.show.tracks

    app = make_app(show_path)  # nothing changed: quits at once
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("q")
        await pilot.pause()
        assert not app.is_running


@aio
async def test_recovery_after_a_crash(show_path: Path) -> None:
    original = show_path.read_text()
    app = make_app(show_path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press(*["right"] * 5, "k", "shift+up", "down", "X")
        await pilot.pause(0.3)
        await settle(pilot)
        edited = state(app)
        assert recovery_path(show_path).exists()
        app.exit()  # the crash: no save, no quit dialog
    assert show_path.read_text() == original

    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.pause(0.1)
        assert isinstance(app.screen, RecoveryScreen)
        await pilot.press("r")
        await pilot.pause()
        assert state(app) == edited and app.editor.dirty
        await pilot.press("ctrl+s")
        assert not recovery_path(show_path).exists()
    assert [t.name for t in load_show(show_path)[0].tracks] == ["jaw"]


@aio
async def test_recovery_can_be_discarded(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("k", "shift+up")
        app.flush_recovery()
        app.exit()
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.pause(0.1)
        await pilot.press("d")
        await pilot.pause()
        assert not recovery_path(show_path).exists() and not app.editor.dirty


@aio
async def test_help_lists_every_binding(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=(120, 60)) as pilot:
        await pilot.press("question_mark")
        assert isinstance(app.screen, HelpScreen)
        from textual.widgets import DataTable

        table = app.screen.query_one(DataTable)
        rows = [table.get_row_at(i) for i in range(table.row_count)]
        from animatronic.tui.main_screen import MainScreen

        actions = {b.action for b in [*MainScreen.BINDINGS, *app.BINDINGS]}
        assert table.row_count == len(actions) + 1
        assert ["k", "Add a keyframe at the playhead"] in [list(map(str, r)) for r in rows]
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)


@aio
async def test_playback_goes_on_under_a_dialog(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("space", "question_mark")
        assert isinstance(app.screen, HelpScreen)
        p0 = app.state.playhead
        await pilot.pause(0.3)
        # The playhead (on the screen below) keeps following the audio.
        assert app.state.playhead > p0 or app.state.playhead == 4.0
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)


@aio
async def test_the_palette_taken_down_mid_search_does_not_crash_the_editor(show_path: Path) -> None:
    # Textual takes a screen down children first; the palette's search worker, its "no
    # matches" countdown and its watchers then looked for the gone list (NoMatches: a
    # traceback when the editor quit with the palette searching, keys in one burst on a
    # loaded machine). Here the list goes first, as in that teardown, and each runs after.
    from textual.command import CommandList, CommandPalette
    from textual.widgets import Input

    from animatronic.tui.commands import EditorPalette

    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("ctrl+p", *"zzq")
        palette = app.screen
        assert isinstance(palette, EditorPalette) and CommandPalette.is_open(app)
        for _ in range(50):  # the search for "zzq" found nothing: the countdown is set
            await pilot.pause(0.02)
            if palette.has_class("-ready") and palette._no_matches_timer is not None:
                break
        assert palette._no_matches_timer is not None
        await palette.query_one(CommandList).remove()
        palette._list_visible = not palette._list_visible  # the watcher
        palette._show_busy = True  # the async watcher
        palette.query_one(Input).value = "zzqx"  # a search starting after the list went
        await pilot.pause(0.8)  # past the 0.5 s "no matches" countdown
        assert app.is_running and app.return_code is None
        await pilot.press("escape")
        await pilot.pause(0.1)
        assert not CommandPalette.is_open(app) and app.is_running


@aio
async def test_command_palette_runs_actions(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        app.state.playhead = 0.25
        await pilot.press("ctrl+p")
        await pilot.press(*"add a key")
        await pilot.pause(0.5)
        await pilot.press("enter")
        await pilot.pause(0.2)
        assert keys_of(app, 0)[1][0] == 0.25
        await pilot.press("ctrl+p", *"re: talk")
        await pilot.pause(0.5)
        await pilot.press("enter")
        await pilot.pause(0.2)
        assert any(t.name == "jaw" and len(t.keys) > 6 for t in app.show.tracks)
