"""The user's text is shown as it is, never read as Rich/Textual markup (issue 12).

A track called ``[/]``, a show titled ``[bold]…[/]``, a rig whose strings and controls are
named ``[/x]``, a gesture named ``[/]``: each raised MarkupError (the editor crashed on
open, on a dialog or on a toast), and ``[red]`` in a file name silently vanished. Each
test reads what the screen really draws.
"""

from __future__ import annotations

import textwrap
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import pytest
from textual.widgets import Button, DataTable

from animatronic.tui.screens import AddTrackScreen, GestureScreen, HelpScreen, QuitScreen
from test_tui_app import SIZE, aio, make_app, settle

SHOW = """
format = "animatronic-show/1"
title = "[bold]T[/] [/]"
rig = "head"
rate = 100
duration = 2.0

[[tracks]]
name = "[/]"
control = "jaw"
keys = [[0.0, 0.0, "smooth"], [1.0, 0.8, "smooth"], [2.5, 0.1, "linear"]]

[[tracks]]
name = "[bold red]x"
control = "nod"
keys = [[0.5, 0.0, "smooth"], [1.5, 0.5, "smooth"]]
"""

GESTURE = """
format = "animatronic-gesture/1"
name = "[/]"
description = "[bold]odd[/] [/]"

[parts]
jaw = [[0.0, 0.0], [0.5, 0.3]]
"""

RIG = """
format = "animatronic-rig/1"
name = "[/]"
description = "[/b]"

[strings."[/x]"]
travel_mm = 4
stiffness_n_per_mm = 1
max_force_n = 10
max_speed_mm_s = 100
description = "[red]"

[controls."[/c]"]
range = [0, 1]
description = "[/]"
positive = { "[/x]" = 4 }
"""


def screen_text(app) -> str:
    """Every character the current screen draws."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


@asynccontextmanager
async def editor(path: Path, **run) -> AsyncIterator[tuple]:
    """The editor on ``path`` (no audio), running and settled: ``(app, pilot)``."""
    app = make_app(path, audio_device=None)
    async with app.run_test(size=SIZE, **run) as pilot:
        await settle(pilot)
        yield app, pilot


def rig_show(folder: Path, name: str, *, title: str = "", channels: str = "") -> Path:
    """A show ``name`` on :data:`RIG` (``m.rig`` beside it) with one track on string ``[/x]``."""
    (folder / "m.rig").write_text(textwrap.dedent(RIG).lstrip(), encoding="utf-8")
    p = folder / name
    p.write_text('format = "animatronic-show/1"\n' + (f'title = "{title}"\n' if title else "")
                 + 'rig = "m.rig"\nrate = 100\nduration = 1.0\n\n' + channels
                 + '[[tracks]]\nname = "s"\nstring = "[/x]"\nkeys = [[0.0, 0.0], [0.5, 1.0]]\n', encoding="utf-8")
    return p


@pytest.fixture
def markup_show(tmp_path: Path) -> Path:
    p = tmp_path / "[red]odd.show"
    p.write_text(textwrap.dedent(SHOW).lstrip(), encoding="utf-8")
    (tmp_path / "gestures").mkdir()
    (tmp_path / "gestures" / "odd.gesture").write_text(textwrap.dedent(GESTURE).lstrip(), encoding="utf-8")
    return p


@aio
async def test_titles_names_and_warnings_are_drawn_as_written(markup_show: Path) -> None:
    async with editor(markup_show) as (app, pilot):
        text = screen_text(app)
        assert "[bold]T[/] [/]" in text  # the header
        assert "Track: [/]" in text  # the inspector
        await pilot.press("down")
        await pilot.pause()
        assert "Track: [bold red]x" in screen_text(app)
        await pilot.press("w")  # the warnings list: a key of '[/]' past the end
        await pilot.pause(0.3)
        assert "[/]" in "\n".join(ln for ln in screen_text(app).splitlines() if "past" in ln or "end" in ln)


@aio
async def test_toasts_with_names_are_drawn_as_written(markup_show: Path) -> None:
    async with editor(markup_show, notifications=True) as (app, pilot):
        await pilot.press("full_stop", "ctrl+c")  # copied … from '[/]'
        await pilot.pause(0.2)
        await pilot.press("X")  # removed track '[/]'
        await pilot.pause(0.2)
        text = screen_text(app)
        assert "from '[/]'" in text and "removed track '[/]'" in text
        assert app.is_running


@aio
async def test_dialogs_show_file_and_gesture_names_as_written(markup_show: Path) -> None:
    async with editor(markup_show) as (app, pilot):
        await pilot.press("g")
        await pilot.pause()
        assert isinstance(app.screen, GestureScreen)
        assert "(yours) [bold]odd[/] [/]" in screen_text(app)
        await pilot.press("escape", "a")
        await pilot.pause()
        assert isinstance(app.screen, AddTrackScreen)
        labels = [str(b.label) for b in app.screen.query(Button)]
        assert labels == ["Add [enter]", "Cancel [esc]"]  # the hint was read as a style and vanished
        await pilot.press("escape", "question_mark")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        table = app.screen.query_one(DataTable)
        keys = [str(table.get_row_at(i)[0]) for i in range(table.row_count)]
        assert [k for k in keys if "[" in k or "]" in k] == ["^↑ ]", "^↓ ["], keys  # listed as written
        await pilot.press("escape", "m", "q")  # an edit, then quit: the guard names the file
        await pilot.pause()
        assert isinstance(app.screen, QuitScreen)
        assert "[red]odd.show has unsaved changes" in screen_text(app)
        await pilot.press("d")
        await pilot.pause()
    assert not app.is_running and app.return_code == 0


@aio
async def test_the_command_palette_lists_a_gesture_named_like_markup(markup_show: Path) -> None:
    async with editor(markup_show) as (app, pilot):
        await pilot.press("ctrl+p")
        await pilot.pause(0.3)
        await pilot.press(*"gesture")
        await pilot.pause(0.5)
        assert "Insert gesture: [/]" in screen_text(app)
        assert app.is_running


@aio
async def test_a_rig_named_like_markup_opens_and_offers_its_targets(tmp_path: Path) -> None:
    async with editor(rig_show(tmp_path, "r.show")) as (app, pilot):
        assert "string [/x]" in screen_text(app)  # the inspector's "drives string [/x] (mm)"
        await pilot.press("a")
        await pilot.pause()
        assert "control [/c] (0..1) [/]" in screen_text(app)  # the target chosen first
        await pilot.press("enter")
        await pilot.pause()
        assert [t.target for t in app.show.tracks] == ["[/x]", "[/c]"] or "[/c]" in [t.control for t in app.show.tracks]
        assert app.is_running


@aio
async def test_calibrate_shows_string_and_show_names_as_written(tmp_path: Path) -> None:
    from test_calibrate_flow import SIZE as CAL_SIZE
    from test_calibrate_flow import open_flow, until

    p = rig_show(tmp_path, "[red]robot.show", title="[/]",
                 channels='[channels."[/x]"]\nid = 5\nzero = 2048\nspool_radius_mm = 10.0\nmin = 1900\nmax = 2300\n\n')
    show, text, bus, app = open_flow(p, ["[/x]"], servos={5: 2048}, figure={})
    try:
        async with app.run_test(size=CAL_SIZE) as pilot:
            await until(pilot, lambda: app.phase == "taut")
            assert "[/x]" in screen_text(app)
            await pilot.press("escape")
            await until(pilot, lambda: app.phase == "summary")
            await pilot.pause(0.1)
            shown = screen_text(app)
            assert "[red]robot.show stays as it is" in shown and "[/x]" in shown
            await pilot.press("enter")
    finally:
        bus.close()
    assert [(o.string, o.status) for o in app.return_value.outcomes] == [("[/x]", "left")]
