"""Helpers shared by the play tests: a small keyframe show, its rendered ticks, and the
player on the virtual bus's pure SimServer with a fake clock."""

from __future__ import annotations

import csv
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from animatronic.cli import main

IDS = list(range(1, 10))
#: Rest pose of the show below in ticks (string e: zero 1000, the others 2048).
REST = np.array([2048, 2048, 2048, 2048, 1000, 2048, 2048, 2048, 2048])


def write_show(folder: Path, seconds: float = 1.2, *, name: str = "t.show", audio: bool = True, extra: str = "") -> Path:
    """A keyframe show on every control with a synthetic tone (no speech analysis needed)."""
    if audio:
        sr = 16_000
        t = np.arange(int(seconds * sr)) / sr
        sf.write(folder / "tone.wav", (0.2 * np.sin(2 * np.pi * 330 * t)).astype(np.float32), sr)
    audio_table = '[audio]\npath = "tone.wav"\n' if audio else f"duration = {seconds}\n"
    s = seconds
    text = f"""
    format = "animatronic-show/1"
    rig = "head"
    rate = 100
    {audio_table}
    [channels.e]
    id = 5
    zero = 1000
    direction = -1
    min = 500
    max = 3500

    [[tracks]]
    name = "jaw"
    control = "jaw"
    keys = [[0.0, 0.0, "linear"], [{s * 0.3:.3f}, 1.0, "linear"], [{s * 0.6:.3f}, 0.2, "smooth"], [{s:.3f}, 0.7, "smooth"]]

    [[tracks]]
    name = "nod"
    control = "nod"
    keys = [[0.0, 0.0, "smooth"], [{s * 0.5:.3f}, 0.6, "smooth"], [{s:.3f}, -0.4, "smooth"]]

    [[tracks]]
    name = "turn"
    control = "turn"
    keys = [[0.0, 0.1, "smooth"], [{s:.3f}, -0.3, "smooth"]]
    {extra}
    """
    p = folder / name
    p.write_text(textwrap.dedent(text).lstrip())
    return p


def render_ticks(show: Path, tmp: Path) -> np.ndarray:
    out = tmp / "ticks.csv"
    assert main(["render", str(show), "-o", str(out), "--units", "ticks", "-q"]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_s", *"abcdefghi"]
    return np.array([[int(x) for x in r[1:]] for r in rows[1:]])


def find_block(arrived: np.ndarray, block: np.ndarray) -> int:
    """Index where ``block`` appears as consecutive rows of ``arrived`` (-1: nowhere)."""
    n = len(block)
    for i in range(len(arrived) - n + 1):
        if np.array_equal(arrived[i : i + n], block):
            return i
    return -1


@dataclass
class Rig:
    """A configured bus on a fake clock: everything a player-core test needs."""

    timer: object
    server: object
    bus: object
    frames: object
    missing: list

    def player(self, transport=None, **kw):
        from animatronic.playback.audio import Transport
        from animatronic.playback.player import Player

        kw.setdefault("realtime", False)
        tr = transport if transport is not None else Transport(None, device=None, timer=self.timer)
        return Player(tr, self.bus, self.frames, timer=self.timer, **kw)

    def arrived(self, since: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Arrival times (fake s) and goal positions of every frame the servos received."""
        return self.server.goal_frames(IDS, since)


def sim_rig(show_path: Path, *, positions: dict[int, int] | None = None, ids=IDS, watchdog_ms: float = 1000) -> Rig:
    """The show's frames, and the real DynamixelBus + SDK on a SimServer in this process,
    all on one FakeTimer."""
    from animatronic.pipeline import render_show
    from animatronic.playback.clock import FakeTimer
    from animatronic.playback.player import bus_frames
    from animatronic.servo.dynamixel import DynamixelBus
    from animatronic.servo.sim import SimServer, SimServo
    from animatronic.servo.simport import SimPort
    from animatronic.show import load_show

    pos = positions or {i: int(REST[i - 1]) for i in IDS}
    timer = FakeTimer()
    server = SimServer([SimServo(i, position=pos.get(i, 2048)) for i in ids])
    show, rig = load_show(show_path)
    bus = DynamixelBus("sim")
    bus.attach(SimPort(server, timer), now=timer.now)
    fr = bus_frames(show, rig, render_show(show, rig).frames, bus.units)
    missing = bus.configure(fr.servos, speeds=fr.speeds, watchdog_ms=watchdog_ms)
    return Rig(timer, server, bus, fr, missing)
