"""Issue 11: the editing people expect — several keys at once, copy/cut/paste (across
tracks and shows, through the gesture library), nudging in time and value, the value scale."""

from __future__ import annotations

from pathlib import Path

import pytest

from animatronic.tui.gestures import load_clipboard
from animatronic.tui.timeline import GUTTER, ROW_H, Timeline
from test_tui_app import SIZE, aio, keys_of, make_app, settle, show_path  # noqa: F401 - fixture


@aio
async def test_extend_the_selection_and_move_the_keys_together(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        s = app.state
        await pilot.press("full_stop", "right_curly_bracket")  # jaw keys 1 and 2
        assert (s.key, s.keys) == (2, (1, 2))
        await pilot.press("shift+up")  # +5 % of 0..1 on both
        assert [k[1] for k in keys_of(app, 0)] == [0.0, 0.85, 0.15]
        await pilot.press("greater_than_sign", "greater_than_sign")  # 2 cells = 0.1 s later
        assert [k[0] for k in keys_of(app, 0)] == [0.0, 1.1, 2.1]
        await pilot.press("e")  # the current key's next easing, on both
        assert [k[2] for k in keys_of(app, 0)] == ["smooth", "smooth", "smooth"]  # linear → smooth
        await pilot.press("e", "e", "e")  # → ease-in → ease-out → bezier: both get default handles
        assert [k.handles for k in app.show.tracks[0].keys] == [None, (0.42, 0.0, 0.58, 1.0), (0.42, 0.0, 0.58, 1.0)]
        # Moving earlier stops at the unselected neighbour (0.0 s): never past it.
        for _ in range(30):
            await pilot.press("less_than_sign")
        assert [k[0] for k in keys_of(app, 0)] == [0.0, 0.001, 1.001]
        await pilot.press("x")
        assert keys_of(app, 0) == [(0.0, 0.0, "smooth")]
        for _ in range(35):
            await pilot.press("ctrl+z")
        assert keys_of(app, 0) == [(0.0, 0.0, "smooth"), (1.0, 0.8, "smooth"), (2.0, 0.1, "linear")]


@aio
async def test_select_all_span_and_escape(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        s = app.state
        await pilot.press("ctrl+a")
        assert s.keys == (0, 1, 2)
        await pilot.press("escape")
        assert s.keys == (s.key,) == (0,)
        await pilot.press(*["shift+right"] * 2, "i", *["shift+right"] * 3, "o", "v")  # 1.0 … 2.5 s
        assert s.keys == (1, 2) and s.key == 1


@aio
async def test_shift_click_and_drag_over_a_track_select(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        tl = app.timeline
        s = app.state
        top = tl.top
        await pilot.click(Timeline, offset=(GUTTER + 20, top))  # jaw key 1 (1.0 s, 0.8: top line)
        assert (s.track, s.key, s.keys) == (0, 1, (1,))
        await pilot.click(Timeline, offset=(GUTTER + 40, top + 2), shift=True)  # key 2 (2.0 s, 0.1)
        assert s.keys == (1, 2)
        await pilot.click(Timeline, offset=(GUTTER + 20, top), shift=True)  # toggles key 1 off
        assert s.keys == (2,) and s.key == 2
        # Drag over empty track area: the keys of that range.
        await pilot.mouse_down(Timeline, offset=(GUTTER + 5, top + ROW_H + 1))
        await pilot.hover(Timeline, offset=(GUTTER + 35, top + ROW_H + 1))
        await pilot.mouse_up(Timeline, offset=(GUTTER + 35, top + ROW_H + 1))
        await pilot.pause()
        assert (s.track, s.keys) == (1, (0, 1))  # nod's keys at 0.5 and 1.5 s


@aio
async def test_dragging_one_of_several_selected_keys_moves_them_all(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("full_stop", "right_curly_bracket")  # keys 1, 2 of jaw
        x, y = GUTTER + 20, app.timeline.top  # key 1
        await pilot.mouse_down(Timeline, offset=(x, y))
        await pilot.hover(Timeline, offset=(x + 4, y))
        await pilot.mouse_up(Timeline, offset=(x + 4, y))
        await pilot.pause()
        assert [k[0] for k in keys_of(app, 0)] == [0.0, 1.2, 2.2]
        assert len(app.editor._undo) == 1


@aio
async def test_copy_paste_across_tracks_and_shows(show_path: Path, tmp_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("ctrl+a", "ctrl+c")  # jaw's three keys
        clip = load_clipboard(show_path.parent / "gestures")
        assert clip is not None and clip.absolute and clip.parts == {"jaw": app.show.tracks[0].keys}
        # Paste on the nod track at 2.5 s: same times (from the playhead), same values.
        await pilot.press("down", *["shift+right"] * 5, "ctrl+v")
        assert keys_of(app, 1) == [(0.5, 0.0, "smooth"), (1.5, 0.5, "smooth"), (2.5, 0.0, "smooth"),
                                   (3.5, 0.8, "smooth"), (4.5, 0.1, "linear")]
        assert app.state.keys == (2, 3, 4)
        # Cut: copied and gone.
        await pilot.press("ctrl+x")
        assert [k[0] for k in keys_of(app, 1)] == [0.5, 1.5]
        await pilot.press("ctrl+z", "ctrl+z")
        assert [k[0] for k in keys_of(app, 1)] == [0.5, 1.5]
    # Another show, another session: the clipboard is in the gesture library.
    other = tmp_path / "other.show"
    other.write_text(show_path.read_text().replace('name = "jaw"', 'name = "mouth"'))
    app2 = make_app(other)
    async with app2.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("down", "end", "home", *["shift+right"] * 4, "ctrl+v")
        assert [k[:2] for k in keys_of(app2, 1)][-3:] == [(2.0, 0.0), (3.0, 0.8), (4.0, 0.1)]
        assert any(g.name == "clipboard" for g in app2.gestures)


@aio
async def test_value_scale_on_the_selected_track(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        tl = app.timeline
        rows = [tl.render_line(tl.top + i).text[:GUTTER] for i in range(2 * ROW_H)]
        assert rows[0].rstrip().endswith("1 ┤") and rows[1].rstrip().endswith("0.5 ┤") and rows[2].rstrip().endswith("0 ┤")
        assert "┤" not in "".join(rows[3:])  # only the selected track has one
        await pilot.press("down")
        rows = [tl.render_line(tl.top + ROW_H + i).text[:GUTTER] for i in range(ROW_H)]
        assert [r.rstrip().split()[-2] for r in rows] == ["1", "0", "-1"]


@aio
async def test_paste_with_nothing_copied_says_so(show_path: Path) -> None:
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("ctrl+v")
        assert any("nothing to paste" in str(n.message) for n in app._notifications)
        assert not app.editor.dirty


@pytest.mark.parametrize("mode", ["absolute", "offsets"])
def test_clipboard_file_round_trip(tmp_path: Path, mode: str) -> None:
    from animatronic.show.model import Key
    from animatronic.tui.gestures import Gesture, load_gesture, save_gesture

    g = Gesture("x", {"nod": [Key(0.0, 0.2), Key(0.5, 0.7, "linear")]}, absolute=mode == "absolute")
    back = load_gesture(save_gesture(g, tmp_path))
    assert back.absolute == (mode == "absolute") and back.parts == g.parts
    assert ('values = "absolute"' in back.path.read_text()) == (mode == "absolute")
