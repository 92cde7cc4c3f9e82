"""Issue 11: the face preview (the head of ``simulate`` at the playhead) and the live
warnings (the checker of ``check``, a list you can jump from)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from animatronic.pipeline import check_show, render_show
from animatronic.show import load_show
from animatronic.tui.preview import GAIN, FacePreview
from animatronic.tui.warnings import WarningsList
from test_tui_app import SIZE, aio, make_app, settle, show_path  # noqa: F401 - fixture


async def checked(pilot) -> None:
    """Wait for the checker (it starts a moment after an edit)."""
    await pilot.pause(0.5)
    await settle(pilot)
    await pilot.pause()


@aio
async def test_the_preview_is_the_simulated_head_at_the_playhead(show_path: Path) -> None:
    import cv2

    from animatronic.simulate import HeadView, pose_at

    app = make_app(show_path)
    async with app.run_test(size=(120, 40)) as pilot:
        await settle(pilot)
        await checked(pilot)
        pv = app.screen.query_one(FacePreview)
        assert not pv.display
        await pilot.press("p")
        await pilot.pause()
        assert pv.display and pv.picture is not None
        rest = pv.picture.copy()
        await pilot.press("full_stop")  # jaw key at 1.0 s: 0.8 open
        await pilot.pause(0.1)
        open_ = pv.picture.copy()
        assert pv.state.playhead == 1.0 and not np.array_equal(rest, open_)
        # Exactly simulate's head, posed by the rendered pulls at the playhead.
        frames = render_show(app.show, app.editor.rig).frames
        w, h = pv.content_size.width, pv.content_size.height - 1
        scale = max(1, int(np.ceil(64 / min(w, 2 * h))))
        view = HeadView(w * scale, 2 * h * scale, gain=GAIN)
        pulls = pose_at(frames, np.array([1.0]))[0]
        want = cv2.resize(view.frame(dict(zip(frames.strings, pulls))), (w, 2 * h), interpolation=cv2.INTER_AREA)[..., ::-1]
        assert np.array_equal(open_, want)
        # The mouth is darker with the jaw open (the lower middle of the face).
        mouth = (slice(int(1.2 * h), int(1.6 * h)), slice(w // 3, 2 * w // 3))
        assert open_[mouth].mean() < rest[mouth].mean() - 3
        # It follows scrubbing.
        n = pv.pictures
        for _ in range(5):
            await pilot.press("right")
            await pilot.pause(0.05)
        assert pv.pictures >= n + 3
        await pilot.press("p")
        assert not pv.display


@aio
async def test_the_preview_says_when_the_rig_is_not_the_head(tmp_path: Path) -> None:
    bunny = tmp_path / "bunny.rig"
    bunny.write_text(textwrap.dedent("""
        format = "animatronic-rig/1"
        name = "bunny"
        [strings.a]
        travel_mm = 5.0
        stiffness_n_per_mm = 0.05
        max_force_n = 2.0
        max_speed_mm_s = 50.0
        [strings.b]
        travel_mm = 5.0
        stiffness_n_per_mm = 0.86
        max_force_n = 5.0
        max_speed_mm_s = 50.0
        [controls.jaw]
        range = [0.0, 1.0]
        positive = { a = 4.0 }
    """).lstrip())
    show = tmp_path / "b.show"
    show.write_text('format = "animatronic-show/1"\nrig = "bunny.rig"\nduration = 2.0\n[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0.0, 0.0], [1.0, 1.0]]\n')
    app = make_app(show)
    async with app.run_test(size=(120, 40)) as pilot:
        await settle(pilot)
        await checked(pilot)
        await pilot.press("p")
        await pilot.pause()
        pv = app.screen.query_one(FacePreview)
        assert "head rig" in pv._note and pv.picture is None


TWO_JAWS = """
[[tracks]]
name = "more jaw"
control = "jaw"
keys = [[0.0, 0.0], [1.0, 0.9], [1.5, 0.99], [2.0, 0.0]]
"""


@aio
async def test_live_warnings_are_check_s_and_jump(show_path: Path) -> None:
    show_path.write_text(show_path.read_text() + textwrap.dedent(TWO_JAWS))
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await checked(pilot)
        s = app.state
        # Two jaw tracks summing past 1: clamped, as check says.
        expected = [w.message for w in check_show(*load_show(show_path), check_hash=False).warnings]
        assert [w.message for w in s.warnings] == expected and any("add up to" in m for m in expected)
        assert "1 warning" in str(s.status.render()) or f"{len(expected)} warnings" in str(s.status.render())
        # A gesture at the end writes keys past the end: a warning appears without 'check'.
        await pilot.press("down", "end", "g", "enter")
        await checked(pilot)
        late = [w for w in s.warnings if w.kind == "keys"]
        assert len(late) == 1 and "'nod' has keys after the end" in late[0].message
        # The list, and a jump: the playhead goes to the warning, its track is selected.
        await pilot.press("w")
        lst = app.screen.query_one(WarningsList)
        assert lst.display and lst.has_focus and lst.option_count == len(s.warnings)
        await pilot.press("home")
        idx = list(s.warnings).index(late[0])
        for _ in range(idx):
            await pilot.press("down")
        await pilot.press("home", "enter") if idx == 0 else await pilot.press("enter")
        await pilot.pause()
        assert s.playhead == 4.0 and s.show.tracks[s.track].name == "nod" and app.timeline.has_focus
        # Undo: the warning goes.
        await pilot.press("ctrl+z")
        await checked(pilot)
        assert not [w for w in s.warnings if w.kind == "keys"]
        await pilot.press("w")
        assert not lst.display


@aio
async def test_w_then_enter_jumps_to_the_first_warning(show_path: Path) -> None:
    """The list opens on its first warning: w, enter jumps there (it used to open with
    nothing highlighted, so enter did nothing and the list kept the keys)."""
    app = make_app(show_path)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        s = app.state
        await pilot.press("down", "end", "g", "enter")  # a nod at the end: keys past it
        await checked(pilot)
        assert [w.kind for w in s.warnings] == ["keys"] and s.warnings[0].start == 4.0
        await pilot.press("home")
        assert s.playhead == 0.0
        await pilot.press("w", "enter")
        await pilot.pause()
        assert s.playhead == 4.0 and app.timeline.has_focus
        await pilot.press("home")  # the timeline has the keys again
        assert s.playhead == 0.0
