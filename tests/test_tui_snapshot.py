"""Snapshot of the editor's main screen (pytest-textual-snapshot; Textual is pinned exactly).

Update after an intended change of the look with ``pytest --snapshot-update tests/test_tui_snapshot.py``.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import soundfile as sf

from animatronic.pipeline import show_duration
from animatronic.show import load_show
from animatronic.tui.app import EditorApp

SHOW = """
format = "animatronic-show/1"
title = "snapshot"
rig = "head"
rate = 100

[audio]
path = "voice.wav"

[[tracks]]
name = "jaw"
control = "jaw"
keys = [[0.0, 0.0, "smooth"], [0.6, 0.9, "smooth"], [1.2, 0.1, "linear"], [2.0, 0.7, "step"], [2.8, 0.0, "smooth"]]

[[tracks]]
name = "nod"
control = "nod"
keys = [[0.3, 0.0, "smooth"], [1.0, 0.6, "ease-in"], [1.8, -0.5, "ease-out"], [2.6, 0.0, "smooth"]]

[[tracks]]
name = "chin"
string = "e"
mute = true
keys = [[0.5, 1.5, "linear"], [2.5, 0.5, "linear"]]
"""


def _app(tmp_path: Path, extra: str = "") -> EditorApp:
    sr = 8000
    t = np.arange(3 * sr) / sr
    sf.write(tmp_path / "voice.wav", (0.5 * np.sin(2 * np.pi * 3.0 * t) * np.sin(2 * np.pi * 200 * t)).astype(np.float32), sr)
    p = tmp_path / "snap.show"
    p.write_text(textwrap.dedent(SHOW).lstrip() + textwrap.dedent(extra), encoding="utf-8")
    show, rig = load_show(p)
    return EditorApp(show, rig, duration=show_duration(show), audio_device=None, gesture_folder=tmp_path / "g",
                     analyse_audio=False)


async def _ready(pilot) -> None:
    await pilot.app.workers.wait_for_complete()
    await pilot.pause(0.5)  # the live checker starts a moment after the screen
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


def test_main_screen(snap_compare, tmp_path: Path) -> None:
    async def run_before(pilot) -> None:
        await _ready(pilot)
        await pilot.press("down", "full_stop", "full_stop")  # nod, its second key (1.0 s)
        await pilot.pause()

    assert snap_compare(_app(tmp_path), terminal_size=(120, 30), run_before=run_before)


def test_several_keys_selected(snap_compare, tmp_path: Path) -> None:
    """Three keys of jaw selected (the current one yellow, the others orange), i…o span shaded."""

    async def run_before(pilot) -> None:
        await _ready(pilot)
        await pilot.press("full_stop", "right_curly_bracket", "right_curly_bracket")
        await pilot.press(*["right"] * 4, "i", *["right"] * 10, "o")
        await pilot.pause()

    assert snap_compare(_app(tmp_path), terminal_size=(120, 30), run_before=run_before)


def test_face_preview(snap_compare, tmp_path: Path) -> None:
    """The preview pane on: the simulated head with the jaw open at 0.6 s."""

    async def run_before(pilot) -> None:
        await _ready(pilot)
        await pilot.press("full_stop", "p")
        await pilot.pause(0.2)

    assert snap_compare(_app(tmp_path), terminal_size=(120, 36), run_before=run_before)


TWO_JAWS = """
[[tracks]]
name = "more jaw"
control = "jaw"
keys = [[0.0, 0.0], [0.6, 0.5], [1.2, 0.0], [3.5, 0.2]]
"""


def test_warnings_list(snap_compare, tmp_path: Path) -> None:
    """Two jaw tracks over 1 and keys past the end: the warnings list open."""

    async def run_before(pilot) -> None:
        await _ready(pilot)
        await pilot.press("w")
        await pilot.pause()

    assert snap_compare(_app(tmp_path, TWO_JAWS), terminal_size=(120, 30), run_before=run_before)


def test_narrow_layout(snap_compare, tmp_path: Path) -> None:
    """80×24: the inspector gives way, the timeline keeps its width, a compact footer."""

    async def run_before(pilot) -> None:
        await _ready(pilot)
        await pilot.press("down", "down", "full_stop")
        await pilot.pause()

    assert snap_compare(_app(tmp_path), terminal_size=(80, 24), run_before=run_before)
