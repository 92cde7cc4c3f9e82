"""The sixth easing: a cubic Bézier per segment, ``[t, v, "bezier", [x1, y1, x2, y2]]``
(issue 11) — its values, the show file, the editor and the drawing, never past the rig's limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from animatronic.curves import DEFAULT_HANDLES, EASE_CODE, bezier_parameter, sample_keys
from animatronic.errors import UserError
from animatronic.render import frame_times, track_values
from animatronic.show import load_show, save_show
from animatronic.show.model import Key
from animatronic.tui.draw import KeyCurve, key_envelope
from animatronic.tui.edits import ShowEditor, split_handles

B = EASE_CODE["bezier"]


def bezier_points(h, n=20001):
    """The Bézier itself, by its definition: points (x(s), y(s)) for s in 0..1."""
    s = np.linspace(0, 1, n)
    x1, y1, x2, y2 = h
    bx = 3 * x1 * s * (1 - s) ** 2 + 3 * x2 * s**2 * (1 - s) + s**3
    by = 3 * y1 * s * (1 - s) ** 2 + 3 * y2 * s**2 * (1 - s) + s**3
    return bx, by


@pytest.mark.parametrize("h", [(0.42, 0.0, 0.58, 1.0), (0.1, 0.9, 0.3, 1.0), (0.8, -0.2, 0.9, 0.4), (1 / 3, 0.0, 2 / 3, 1.0)])
def test_a_bezier_segment_is_the_css_cubic_bezier(h) -> None:
    tk, vk = np.array([1.0, 3.0]), np.array([0.2, 0.7])
    ek = np.array([B, B], np.int8)
    handles = np.array([h, (np.nan,) * 4])
    bx, by = bezier_points(h)
    t = 1.0 + 2.0 * bx  # times along the curve …
    got = sample_keys(tk, vk, ek, t, handles)
    np.testing.assert_allclose(got, 0.2 + 0.5 * by, atol=2e-6)  # … give its values
    # Unsorted times take the other path of sample_keys: same values.
    idx = np.random.default_rng(0).permutation(len(t))[:500]
    np.testing.assert_allclose(sample_keys(tk, vk, ek, t[idx], handles), got[idx], atol=1e-12)
    # Holds outside the keys.
    np.testing.assert_allclose(sample_keys(tk, vk, ek, np.array([0.0, 5.0]), handles), [0.2, 0.7])


def test_the_parameter_solves_x_of_s() -> None:
    x1, x2 = np.full(5, 0.9), np.full(5, 0.05)
    u = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    s = bezier_parameter(u, x1, x2)
    x = 3 * x1 * s * (1 - s) ** 2 + 3 * x2 * s**2 * (1 - s) + s**3
    np.testing.assert_allclose(x, u, atol=1e-7)


def test_the_drawing_shows_where_a_bezier_turns() -> None:
    # An overshooting handle: the curve rises above both keys inside the segment.
    h = (0.3, 1.6, 0.7, 1.6)
    tk, vk = np.array([0.0, 1.0]), np.array([0.0, 0.5])
    ek = np.array([B, B], np.int8)
    handles = np.array([h, (np.nan,) * 4])
    curve = KeyCurve(tk, vk, ek, handles)
    dense = sample_keys(tk, vk, ek, np.linspace(0, 1, 100001), handles)
    lo, hi = key_envelope(curve, np.array([0.0, 1.0]))  # the whole segment in one column
    assert hi[0] == pytest.approx(dense.max(), abs=1e-6) and dense.max() > 0.6  # past the key value 0.5
    assert lo[0] == pytest.approx(0.0)
    t = np.linspace(0, 1, 333)
    np.testing.assert_allclose(curve.at(t), sample_keys(tk, vk, ek, t, handles), atol=1e-12)


SHOW = """
format = "animatronic-show/1"
title = "bezier"
rig = "head"
rate = 100
duration = 4.0

[[tracks]]
name = "jaw"
control = "jaw"
keys = [
  [0.0, 0.1, "bezier", [0.1, 0.9, 0.3, 1.0]],
  [1.0, 0.9, "smooth"],
  [2.0, 0.2, "linear"],
]
"""


def test_show_file_round_trip_and_render(write_show) -> None:
    path = write_show(SHOW)
    show, rig = load_show(path)
    k = show.tracks[0].keys
    assert k[0].ease == "bezier" and k[0].handles == (0.1, 0.9, 0.3, 1.0) and k[1].handles is None
    save_show(show, path)
    assert '[0.0, 0.1, "bezier", [0.1, 0.9, 0.3, 1.0]],' in path.read_text()
    again, _ = load_show(path)
    assert again.tracks == show.tracks
    # The renderer draws the same curve.
    t = frame_times(4.0, 100.0)
    bx, by = bezier_points(k[0].handles, 2001)
    v = track_values(show.tracks[0], t)
    np.testing.assert_allclose(np.interp(bx, t, v), 0.1 + 0.8 * by, atol=2e-3)  # frames are 10 ms apart


@pytest.mark.parametrize("row, message", [
    ('[0.0, 0.1, "bezier"]', "a bezier key needs its handles"),
    ('[0.0, 0.1, "smooth", [0.1, 0.2, 0.3, 0.4]]', "handles are for the bezier easing only"),
    ('[0.0, 0.1, "bezier", [1.5, 0.2, 0.3, 0.4]]', "x1 = 1.5 must be within 0..1"),
    ('[0.0, 0.1, "bezier", [0.1, 0.2, 0.3]]', "needs its handles"),
    ('[0.0, 0.1, "bezier", [0.1, 1.4, 0.3, 0.4]]', "takes the curve to 1.22, outside the range 0..1"),
])
def test_bad_handles_name_the_line(write_show, row: str, message: str) -> None:
    text = SHOW.replace('[0.0, 0.1, "bezier", [0.1, 0.9, 0.3, 1.0]]', row)
    path = write_show(text)
    with pytest.raises(UserError) as err:
        load_show(path)
    assert message in str(err.value) and "t.show:11:" in str(err.value) and "tracks[0].keys[0]" in str(err.value)


@pytest.fixture
def editor(write_show) -> ShowEditor:
    show, rig = load_show(write_show(SHOW))
    return ShowEditor(show, rig)


def test_a_key_added_inside_a_bezier_segment_changes_nothing(editor: ShowEditor) -> None:
    before = editor.show.tracks[0]
    t = np.linspace(0, 1, 501)
    v0 = track_values(before, t)
    ki = editor.add_key(0, 0.37)
    after = editor.show.tracks[0]
    assert ki == 1 and after.keys[1].ease == "bezier" and after.keys[1].handles is not None
    np.testing.assert_allclose(track_values(after, t), v0, atol=5e-4)  # handles rounded to 1e-4


def test_split_handles_are_exact() -> None:
    h = (0.25, 0.1, 0.25, 1.0)
    left, right = split_handles(h, 0.3)
    tk, vk = np.array([0.0, 1.0]), np.array([0.0, 1.0])
    whole = sample_keys(tk, vk, np.array([B, B], np.int8), np.linspace(0, 1, 101), np.array([h, (np.nan,) * 4]))
    m = float(np.interp(0.3, np.linspace(0, 1, 101), whole))
    tk2, vk2 = np.array([0.0, 0.3, 1.0]), np.array([0.0, m, 1.0])
    split = sample_keys(tk2, vk2, np.array([B, B, B], np.int8), np.linspace(0, 1, 101), np.array([left, right, (np.nan,) * 4]))
    np.testing.assert_allclose(split, whole, atol=2e-3)


def test_handles_never_take_the_curve_past_the_rig(editor: ShowEditor) -> None:
    # Handles asked for that would overshoot jaw's 0..1: the control values are kept inside.
    editor.set_handles(0, 0, (0.2, 3.0, 0.5, -2.0))
    tr = editor.show.tracks[0]
    _, y1, _, y2 = tr.keys[0].handles
    assert 0.1 + y1 * 0.8 == pytest.approx(1.0) and 0.1 + y2 * 0.8 == pytest.approx(0.0)
    v = track_values(tr, np.linspace(0, 1, 10001))
    assert v.max() <= 1.0 + 1e-9 and v.min() >= 0.0 - 1e-9
    # Moving the next key changes the segment's size: still inside.
    editor.move_key(0, 1, v=0.15)
    v = track_values(editor.show.tracks[0], np.linspace(0, 1, 10001))
    assert v.max() <= 1.0 + 1e-9 and v.min() >= 0.0 - 1e-9
    # And the file still loads (the loader checks the same rule).
    save_show(editor.show)
    assert load_show(editor.show.path)[0].tracks == editor.show.tracks


def test_easing_bezier_gives_default_handles_and_leaving_it_drops_them(editor: ShowEditor) -> None:
    editor.set_ease(0, 1, "bezier")
    assert editor.show.tracks[0].keys[1].handles == DEFAULT_HANDLES
    editor.set_ease(0, 1, "linear")
    assert editor.show.tracks[0].keys[1].handles is None
    editor.undo()
    assert editor.show.tracks[0].keys[1].handles == DEFAULT_HANDLES


def test_gesture_files_carry_handles(tmp_path: Path, editor: ShowEditor) -> None:
    from animatronic.tui.gestures import Gesture, load_gesture, save_gesture

    g = Gesture("b", {"jaw": [Key(0.0, 0.0, "bezier", (0.2, 0.8, 0.4, 1.0)), Key(1.0, 0.5)]})
    back = load_gesture(save_gesture(g, tmp_path))
    assert back.parts == g.parts


def test_the_inspector_sets_handles(write_show) -> None:
    import asyncio

    from textual.widgets import Input

    from test_tui_app import make_app, settle

    path = write_show(SHOW)

    async def run() -> None:
        app = make_app(path)
        async with app.run_test(size=(120, 40)) as pilot:
            await settle(pilot)
            await pilot.press("full_stop")  # key 2 (1.0 s, smooth)
            field = app.query_one("#key-h", Input)
            assert field.value == ""
            field.focus()
            field.value = "0.2, 0.5, 0.6, 1"
            await pilot.press("enter")
            k = app.show.tracks[0].keys[1]
            assert (k.ease, k.handles) == ("bezier", (0.2, 0.5, 0.6, 1.0))
            field.value = "0.2 0.5"
            await pilot.press("enter")
            assert any("four numbers" in str(n.message) for n in app._notifications)
            assert app.show.tracks[0].keys[1].handles == (0.2, 0.5, 0.6, 1.0)

    asyncio.run(run())


def test_fitted_handles_are_rounded_inward(editor: ShowEditor) -> None:
    # jaw 0.1 → 0.9 (a change of 0.8), then 0.9 → 0.2 (0.7): y = 30 takes the second
    # segment to 0.9 + 30 × (−0.7); the most it may be is 0.9/0.7 = 1.2857142857...
    editor.set_handles(0, 1, (0.2, 0.5, 0.6, 30.0))
    x1, y1, x2, y2 = editor.show.tracks[0].keys[1].handles
    assert (x1, y1, x2) == (0.2, 0.5, 0.6) and y2 == 1.2857  # 1e-4, as every edited value
    assert 0.0 <= 0.9 + y2 * (0.2 - 0.9) <= 1.0  # rounded inward: still inside the range
    editor.set_handles(0, 1, (0.2, -30.0, 0.6, 1.0))
    assert editor.show.tracks[0].keys[1].handles[1] == -0.1428  # (0.9 − 1) / 0.7 = −0.142857...
    save_show(editor.show)
    assert load_show(editor.show.path)[0].tracks == editor.show.tracks


def test_h_steps_through_handle_shapes_kept_inside_the_range(editor: ShowEditor) -> None:
    """Handles without typing numbers: anticipation and overshoot, the animator's shapes."""
    from animatronic.tui.edits import HANDLE_SHAPES

    names = []
    for _ in range(len(HANDLE_SHAPES) + 1):
        name, h = editor.cycle_handle_shape(0, [1], 1)  # key 2: 0.9 at 1 s, down to 0.2 at 2 s
        names.append(name)
        k = editor.show.tracks[0].keys[1]
        assert k.ease == "bezier" and k.handles == h
        v = track_values(editor.show.tracks[0], np.linspace(0, 4, 40001))
        assert v.max() <= 1.0 + 1e-9 and v.min() >= 0.0 - 1e-9  # jaw's range, overshoot or not
    assert names == [n for n, _ in HANDLE_SHAPES] + [HANDLE_SHAPES[0][0]]  # from smooth: the first; then round
    # Anticipation on the way down from 0.9 would rise past 1.0 (y1 -0.3 × -0.7 = +0.21): fitted.
    for _ in range(len(HANDLE_SHAPES)):  # back to the first step
        editor.undo()
    assert editor.show.tracks[0].keys[1].handles == DEFAULT_HANDLES
    _, h = editor.cycle_handle_shape(0, [1], 1)
    assert h[0] == 0.36 and -0.3 < h[1] < 0.0 and 0.9 - 0.7 * h[1] == pytest.approx(1.0, abs=1e-3)
    # All selected keys take the shape (overshoot, kept inside 0..1 each), in one undo step.
    editor.cycle_handle_shape(0, [0, 1], 1)
    hs = [k.handles for k in editor.show.tracks[0].keys[:2]]
    assert all(h[0] == 0.34 and h[2] == 0.64 and 1.0 < h[3] <= 1.3 for h in hs), hs
    editor.undo()
    assert editor.show.tracks[0].keys[0].handles == (0.1, 0.9, 0.3, 1.0)


def test_h_in_the_editor(write_show) -> None:
    import asyncio

    from test_tui_app import make_app, settle

    path = write_show(SHOW)

    async def run() -> None:
        app = make_app(path)
        async with app.run_test(size=(120, 40), notifications=True) as pilot:
            await settle(pilot)
            await pilot.press("full_stop", "h", "h")  # key 2: ease-in-out, then anticipate
            await pilot.pause()
            k = app.show.tracks[0].keys[1]
            assert k.ease == "bezier" and k.handles[0] == 0.36
            assert any(str(n.message).startswith("handles: anticipate (0.36 ") for n in app._notifications)
            await pilot.press("ctrl+z", "ctrl+z")
            assert app.show.tracks[0].keys[1].ease == "smooth" and app.show.tracks[0].keys[1].handles is None

    asyncio.run(run())
