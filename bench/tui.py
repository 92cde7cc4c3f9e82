"""Timeline editor benchmark: repaint time at 200×50 and playhead updates during playback.

    .venv/bin/python bench/tui.py [--repeat N] [--play-seconds S]

Two generated shows (in a temporary folder): 60 s and 1 hour, each with 8 keyframe tracks
(a key every 0.3 s: 1 600 and 96 000 keys) and a voice-like audio file. For each, the
editor runs headless at 200×50 and we time:

* a *full repaint* of the timeline: every cache of the widget and of Textual's line cache
  dropped, then all of its lines rendered (what a scroll or zoom costs), at several views
  (start, middle, end, whole show, zoomed in);
* a *playhead repaint*: the ruler and the playhead's two columns (what a tick costs);
* *edit + repaint*: add a keyframe, then the full repaint;
* *playhead updates per second* while playing through the null audio device (its clock
  runs at the real audio rate), counted as distinct playhead positions painted.

Target: full repaint ≤ 10 ms, ≥ 30 playhead updates/s. Figures are medians over repeats;
the CPU time of a repaint is printed too, because on a shared machine the wall time also
counts the time other processes held the cores.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from textual.geometry import Region  # noqa: E402

from animatronic.pipeline import show_duration  # noqa: E402
from animatronic.show import load_show  # noqa: E402
from animatronic.tui.app import EditorApp  # noqa: E402
from animatronic.tui.timeline import Timeline  # noqa: E402

CONTROLS = ["jaw", "nod", "tilt", "turn", "brow", "breath", "jaw", "nod"]


def make_show(folder: Path, seconds: float, *, sr: int = 8000) -> Path:
    rng = np.random.default_rng(1)
    n = int(seconds * sr)
    audio = folder / f"voice_{int(seconds)}.wav"
    with sf.SoundFile(audio, "w", samplerate=sr, channels=1, subtype="PCM_16") as f:
        block = sr * 60
        for i in range(0, n, block):
            m = min(block, n - i)
            t = (i + np.arange(m)) / sr
            syll = 0.5 + 0.5 * np.sin(2 * np.pi * 4.0 * t)
            phrase = (t % 5.0) < 3.5
            f.write((0.3 * syll * phrase * np.sin(2 * np.pi * 140 * t) + 0.01 * rng.standard_normal(m)).astype(np.float32))
    lines = ['format = "animatronic-show/1"', f'title = "bench {seconds:g} s"', 'rig = "head"', "rate = 100",
             "", "[audio]", f'path = "{audio.name}"', ""]
    eases = ["smooth", "linear", "smooth", "ease-in", "ease-out", "step"]
    for i, c in enumerate(CONTROLS):
        lo, hi = (0.0, 1.0) if c in ("jaw", "brow", "breath") else (-1.0, 1.0)
        times = np.round(np.arange(0.0, seconds, 0.3) + 0.01 * i, 3)
        vals = np.round(rng.uniform(lo, hi, len(times)), 4)
        lines += ["[[tracks]]", f'name = "{c} {i}"', f'control = "{c}"', "keys = ["]
        lines += [f'  [{t!r}, {v!r}, "{eases[j % len(eases)]}"],' for j, (t, v) in enumerate(zip(times.tolist(), vals.tolist()))]
        lines += ["]", ""]
    p = folder / f"bench_{int(seconds)}.show"
    p.write_text("\n".join(lines), encoding="utf-8")
    return p


def full_repaint(tl: Timeline) -> float:
    # Drop every rendered line (ours and Textual's); the per-track key arrays stay, as
    # they do on a scroll or zoom (an edit rebuilds those of the edited track only).
    tl._rows.clear()
    tl._fixed.clear()
    tl._styles_cache.clear()
    c0, t0 = time.thread_time(), time.perf_counter()
    lines = tl.render_lines(Region(0, 0, tl.size.width, tl.size.height))
    dt, dc = time.perf_counter() - t0, time.thread_time() - c0
    assert len(lines) == tl.size.height
    CPU.append(dc)
    return dt


#: CPU time of each full repaint (not inflated when other processes hold the cores).
CPU: list[float] = []


def playhead_repaint(tl: Timeline, t: float) -> float:
    """What one tick costs: the ruler line and the two playhead columns."""
    t0 = time.perf_counter()
    tl.set_playhead(t, follow=False)
    tl._styles_cache.clear()  # as if those lines had been invalidated
    c = tl.cell_of(t)
    tl.render_lines(Region(0, 0, tl.size.width, 1))
    from animatronic.tui.timeline import GUTTER

    tl.render_lines(Region(GUTTER + c, 0, 1, tl.size.height))
    return time.perf_counter() - t0


async def bench_show(path: Path, repeat: int, play_seconds: float) -> dict:
    show, rig = load_show(path)
    t_load = time.perf_counter()
    app = EditorApp(show, rig, duration=show_duration(show), audio_device="null", gesture_folder=path.parent / "g")
    out: dict = {}
    async with app.run_test(size=(200, 50)) as pilot:
        await app.workers.wait_for_complete()
        await pilot.pause()
        out["open_s"] = time.perf_counter() - t_load
        tl = app.timeline
        dur = app.duration
        views = {"start": (20.0, 0.0), "middle": (20.0, dur / 2), "end": (20.0, dur - 5), "whole show": (None, 0.0),
                 "zoomed in": (400.0, dur / 3)}
        res = {}
        for name, (cps, t) in views.items():
            if cps is None:
                tl.fit()
            else:
                tl.cps = cps
                tl.update_size()
            tl.scroll_to(x=max(t * tl.cps, 0), animate=False, immediate=True)
            await pilot.pause()
            CPU.clear()
            times = [full_repaint(tl) for _ in range(repeat)]
            res[name] = (statistics.median(times), min(times), statistics.median(CPU))
        out["full"] = res
        tl.cps = 20.0
        tl.update_size()
        tl.scroll_to(x=dur / 2 * 20, animate=False, immediate=True)
        await pilot.pause()
        base = dur / 2 + 1.0
        out["playhead"] = statistics.median(playhead_repaint(tl, base + 0.01 * i) for i in range(repeat))
        edit, edit_cpu = [], []
        for i in range(repeat):
            tl.set_playhead(base + 0.037 * i + 0.0005, follow=False)
            c0, t0 = time.thread_time(), time.perf_counter()
            app.action_add_key()
            full_repaint(tl)
            edit.append(time.perf_counter() - t0)
            edit_cpu.append(time.thread_time() - c0)
        out["edit"] = (statistics.median(edit), statistics.median(edit_cpu))

        # Playback through the null device: count distinct playhead positions painted.
        painted: list[float] = []
        tl.on_paint = painted.append
        app.timeline.set_playhead(dur / 2)
        await pilot.pause()
        painted.clear()
        t0 = time.monotonic()
        app.action_play_pause()
        await asyncio.sleep(play_seconds)
        app.action_play_pause()
        wall = time.monotonic() - t0
        tl.on_paint = None
        distinct = len(set(painted))
        out["updates_per_s"] = distinct / wall
        out["ticks_per_s"] = app.playhead_updates / wall
        out["audio_advance"] = app.transport.position() - dur / 2
        out["wall"] = wall
        out["transport"] = app.transport.description
        app.editor.mark_saved()
    return out


async def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--play-seconds", type=float, default=3.0)
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        for seconds in (60.0, 3600.0):
            t0 = time.perf_counter()
            path = make_show(folder, seconds)
            made = time.perf_counter() - t0
            r = await bench_show(path, args.repeat, args.play_seconds)
            keys = 8 * len(np.arange(0.0, seconds, 0.3))
            print(f"\n{seconds:g} s show, 8 tracks, {keys} keys (made in {made:.1f} s, editor open until waveform and mouth classes are in {r['open_s']:.2f} s)")
            print(f"  full repaint of the timeline at 200×50, {args.repeat} times: wall median / wall min / CPU median")
            for name, (med, mn, cpu) in r["full"].items():
                print(f"    {name:<11} {med * 1e3:6.2f} / {mn * 1e3:6.2f} / {cpu * 1e3:6.2f} ms   {'ok' if med <= 0.010 else 'over 10 ms (wall median)'}")
            print(f"  playhead repaint (ruler + 2 columns): {r['playhead'] * 1e3:.2f} ms")
            print(f"  add a keyframe + full repaint:        {r['edit'][0] * 1e3:.2f} ms (CPU {r['edit'][1] * 1e3:.2f} ms)")
            print(f"  playback {r['wall']:.2f} s ({r['transport']}): audio clock advanced {r['audio_advance']:.3f} s;")
            print(f"    {r['updates_per_s']:.1f} playhead updates painted per second ({r['ticks_per_s']:.1f} ticks/s)"
                  f"   {'ok' if r['updates_per_s'] >= 30 else 'BELOW 30/s'}")


if __name__ == "__main__":
    asyncio.run(main())
