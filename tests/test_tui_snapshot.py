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


def test_main_screen(snap_compare, tmp_path: Path) -> None:
    sr = 8000
    t = np.arange(3 * sr) / sr
    sf.write(tmp_path / "voice.wav", (0.5 * np.sin(2 * np.pi * 3.0 * t) * np.sin(2 * np.pi * 200 * t)).astype(np.float32), sr)
    p = tmp_path / "snap.show"
    p.write_text(textwrap.dedent(SHOW).lstrip(), encoding="utf-8")
    show, rig = load_show(p)
    app = EditorApp(show, rig, duration=show_duration(show), audio_device=None, gesture_folder=tmp_path / "g",
                    analyse_audio=False)

    async def run_before(pilot) -> None:
        await pilot.app.workers.wait_for_complete()
        await pilot.press("down", "full_stop", "full_stop")  # nod, its second key (1.0 s)
        await pilot.pause()

    assert snap_compare(app, terminal_size=(120, 30), run_before=run_before)
