"""Timeline editor benchmark: repaint time at 200×50, playhead updates during playback
(with and without the face preview), and keystroke latency while a 1-hour show's recovery
file is written.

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
  runs at the real audio rate), counted as distinct playhead positions painted; then the
  same with the face preview on (and the preview's pictures per second);
* *keystroke latency during a recovery write*: the recovery file of the show written from
  scratch (every track serialised, as after opening) on the keeper's thread while keys
  are sent every 20 ms; latency = key sent → its action run, compared with no write.

Targets: full repaint ≤ 10 ms, ≥ 30 playhead updates/s with the preview on (preview ≥ 15
pictures/s), the recovery write never blocks input. Figures are medians over repeats; the
CPU time of a repaint is printed too, because on a shared machine the wall time also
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
from animatronic.tui.preview import FacePreview  # noqa: E402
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
    tl.state.playhead = t
    tl._styles_cache.clear()  # as if those lines had been invalidated
    c = tl.cell_of(t)
    tl.render_lines(Region(0, 0, tl.size.width, 1))
    tl.render_lines(Region(tl.gutter_w + c, 0, 1, tl.size.height))
    return time.perf_counter() - t0


async def play(app: EditorApp, pilot, seconds: float, start: float) -> dict:
    """Play through the null device; distinct playhead positions painted per second."""
    tl = app.timeline
    painted: list[float] = []
    tl.on_paint = painted.append
    app.state.seek(start)
    await pilot.pause()
    painted.clear()
    preview = app.state.query_one(FacePreview)
    pictures0, ticks0 = preview.pictures, app.playhead_updates
    t0, c0 = time.monotonic(), time.thread_time()
    app.play_pause()
    await asyncio.sleep(seconds)
    app.play_pause()
    wall, cpu = time.monotonic() - t0, time.thread_time() - c0
    tl.on_paint = None
    updates = len(set(painted))
    return {"updates_per_s": updates / wall, "ticks_per_s": (app.playhead_updates - ticks0) / wall,
            "pictures_per_s": (preview.pictures - pictures0) / wall, "wall": wall,
            "audio_advance": app.transport.position() - start, "cpu_share": cpu / wall,
            "cpu_per_update": cpu / max(updates, 1)}


async def key_latency(app: EditorApp, pilot, *, during_write: bool, n: int = 40) -> tuple[list[float], float]:
    """Keys sent every 20 ms (scrub right); seconds from sending each to its action running.

    With ``during_write`` the recovery file is written from scratch meanwhile (every track
    serialised again, the worst case). Returns the latencies and the write's own time.
    """
    from textual import events

    screen = app.state
    ran: list[float] = []
    scrub = screen.action_scrub

    def timed(cells: int) -> None:
        ran.append(time.perf_counter())
        scrub(cells)

    screen.action_scrub = timed  # type: ignore[method-assign]
    keeper = app.recovery
    write_s = 0.0
    try:
        if during_write:
            assert keeper is not None
            keeper.flush()
            keeper.texts = type(keeper.texts)()  # nothing cached: serialise every track
            n0 = len(keeper.write_seconds)
            import dataclasses

            keeper.write(dataclasses.replace(app.show, tracks=list(app.show.tracks)))
        sent = []
        for _ in range(n):
            ev = events.Key("right", None)
            ev.set_sender(app)
            sent.append(time.perf_counter())
            app._driver.send_message(ev)
            await asyncio.sleep(0.02)
        await pilot.pause()
        if during_write:
            keeper.flush(60)
            write_s = keeper.write_seconds[n0] if len(keeper.write_seconds) > n0 else float("nan")
    finally:
        screen.action_scrub = scrub  # type: ignore[method-assign]
    return [r - s for s, r in zip(sent, ran)], write_s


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
        st = app.state
        dur = app.duration
        views = {"start": (20.0, 0.0), "middle": (20.0, dur / 2), "end": (20.0, dur - 5), "whole show": (None, 0.0),
                 "zoomed in": (400.0, dur / 3)}
        res = {}
        for name, (cps, t) in views.items():
            st.cps = st.fit_cps() if cps is None else cps
            tl.scroll_to(x=max(t * st.cps, 0), animate=False, immediate=True)
            await pilot.pause()
            CPU.clear()
            times = [full_repaint(tl) for _ in range(repeat)]
            res[name] = (statistics.median(times), min(times), statistics.median(CPU))
        out["full"] = res
        st.cps = 20.0
        tl.scroll_to(x=dur / 2 * 20, animate=False, immediate=True)
        await pilot.pause()
        base = dur / 2 + 1.0
        out["playhead"] = statistics.median(playhead_repaint(tl, base + 0.01 * i) for i in range(repeat))
        edit, edit_cpu = [], []
        for i in range(repeat):
            st.playhead = base + 0.037 * i + 0.0005
            c0, t0 = time.thread_time(), time.perf_counter()
            st.action_add_key()
            full_repaint(tl)
            edit.append(time.perf_counter() - t0)
            edit_cpu.append(time.thread_time() - c0)
        out["edit"] = (statistics.median(edit), statistics.median(edit_cpu))
        # Let the checker render the edited show (the preview poses from it).
        await pilot.pause(0.5)
        await app.workers.wait_for_complete()
        await pilot.pause()
        out["play"] = await play(app, pilot, play_seconds, dur / 2)
        st.preview_shown = True
        await pilot.pause()
        out["play_preview"] = await play(app, pilot, play_seconds, dur / 2)
        st.preview_shown = False
        out["transport"] = app.transport.description
        await pilot.pause()
        out["keys_idle"], _ = await key_latency(app, pilot, during_write=False)
        out["keys_write"], out["write_s"] = await key_latency(app, pilot, during_write=True)
        app.editor.mark_saved()
    return out


def _ms(xs: list[float]) -> str:
    xs = sorted(xs)
    return f"median {statistics.median(xs) * 1e3:.1f} / p90 {xs[int(0.9 * (len(xs) - 1))] * 1e3:.1f} / max {xs[-1] * 1e3:.1f} ms"


async def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--play-seconds", type=float, default=3.0)
    ap.add_argument("--shows", type=float, nargs="+", default=[60.0, 3600.0], metavar="S", help="show lengths (s)")
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        for seconds in args.shows:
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
            for key, what in (("play", "preview off"), ("play_preview", "preview on ")):
                pr = r[key]
                extra = f", {pr['pictures_per_s']:.1f} preview pictures/s {'ok' if pr['pictures_per_s'] >= 15 else 'BELOW 15/s'}" if key == "play_preview" else ""
                print(f"  playback {pr['wall']:.2f} s, {what} ({r['transport']}): audio clock advanced {pr['audio_advance']:.3f} s;")
                print(f"    {pr['updates_per_s']:.1f} playhead updates painted per second ({pr['ticks_per_s']:.1f} ticks/s)"
                      f"   {'ok' if pr['updates_per_s'] >= 30 else 'BELOW 30/s'}{extra}")
                print(f"    UI thread CPU {pr['cpu_per_update'] * 1e3:.1f} ms per update painted ({pr['cpu_share'] * 100:.0f} % of a core;"
                      f" ≥ 30/s needs ≤ {1000 / 30:.0f} ms)")
            print(f"  keystroke latency (a key every 20 ms): no write {_ms(r['keys_idle'])}")
            print(f"    while the recovery file is written from scratch ({r['write_s'] * 1e3:.0f} ms on its thread): {_ms(r['keys_write'])}")
        print(f"\nload after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    asyncio.run(main())
