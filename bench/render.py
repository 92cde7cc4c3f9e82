"""Benchmark: render a 1-hour show (9 tracks, one key per second) at 100 Hz to CSV.

Prints the real-time factor (show seconds per wall-clock second), CSV write included,
as the median of several runs; also the time to load and save the show file.
Target (issue 2): ≥ 10 000× real time on a 2-core machine (1 hour in under 0.36 s).

    .venv/bin/python bench/render.py [--hours H] [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from animatronic.csvout import time_decimals, write_csv
from animatronic.fileio import atomic_write
from animatronic.pipeline import render_show
from animatronic.render import channels_for, to_units
from animatronic.rig import load_rig
from animatronic.show import Channel, Key, Show, Track, load_show, save_show


def build_show(seconds: int, seed: int = 0) -> Show:
    rig = load_rig("head")
    rng = np.random.default_rng(seed)
    show = Show(title="bench", duration=float(seconds))
    for i, sid in enumerate(rig.strings):
        show.channels[sid] = Channel(sid, id=i + 1, zero=2048, spool_radius_mm=10.0, min=1024, max=3072)
    targets = [("control", c) for c in rig.controls] + [("string", s) for s in ("c", "f", "g")]
    eases = ["smooth", "linear", "ease-in", "ease-out", "step"]
    for kind, name in targets[:9]:
        if kind == "control":
            c = rig.controls[name]
            lo, hi = c.lo, c.hi
        else:
            lo, hi = 0.0, rig.strings[name].travel_mm * 0.5
        vals = rng.uniform(lo, hi, seconds + 1) * 0.5
        keys = [Key(float(t), float(v), eases[t % 5]) for t, v in enumerate(vals)]
        tr = Track(f"{kind}-{name}", **{kind: name}, keys=keys)
        show.tracks.append(tr)
    return show


def render_to_csv(show: Show, rig, out: Path, units: str) -> int:
    result = render_show(show, rig)
    values, _ = to_units(result.frames, channels_for(show, rig), units)
    f = result.frames
    dec = {"mm": 4, "ticks": 0}[units]
    with atomic_write(out, "wb") as fh:
        write_csv(fh, ["time_s", *f.strings], [f.t, *values.T], [time_decimals(f.rate)] + [dec] * len(f.strings))
    return len(f)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    seconds = int(args.hours * 3600)
    rig = load_rig("head")
    show = build_show(seconds)
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    print(f"show: {seconds} s, {len(show.tracks)} tracks × {seconds + 1} keys, 100 Hz")
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out.csv"
        render_to_csv(build_show(10), rig, out, "ticks")  # warm-up (numba kernel, imports)
        for units in ("ticks", "mm"):
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                n = render_to_csv(show, rig, out, units)
                times.append(time.perf_counter() - t0)
            med = statistics.median(times)
            print(
                f"render → CSV ({units:5s}): {n} frames, {out.stat().st_size / 1e6:.1f} MB, "
                f"median {med * 1000:.0f} ms (min {min(times) * 1000:.0f}, max {max(times) * 1000:.0f}) "
                f"→ {seconds / med:,.0f}× real time"
            )
        p = Path(d) / "bench.show"
        t_save = _median(lambda: save_show(show, Path(d) / f"fresh-{time.perf_counter_ns()}.show"), args.repeat)
        save_show(show, p)
        t_load = _median(lambda: load_show(p), args.repeat)
        print(f"show file: {p.stat().st_size / 1e6:.1f} MB, save (new file) {t_save * 1000:.0f} ms, load {t_load * 1000:.0f} ms")
        # The editor's case: a commented file on disk, one key changed, saved over it.
        p.write_text("# a comment the save must keep\n" + p.read_text(encoding="utf-8"), encoding="utf-8")
        edited, _ = load_show(p)

        def one_edit() -> None:
            k = edited.tracks[4].keys[100]
            edited.tracks[4].keys[100] = Key(k.t, round(k.v + 0.001, 4) + 0.0, k.ease)
            save_show(edited)

        t_edit = _median(one_edit, args.repeat)
        assert p.read_text(encoding="utf-8").startswith("# a comment")
        from animatronic.show.file import TrackTextCache

        cache = TrackTextCache()
        cache.dumps(edited)

        def recovery() -> None:
            tr = edited.tracks[4]
            edited.tracks[4] = Track(tr.name, control=tr.control, string=tr.string, keys=list(tr.keys), gain=tr.gain + 0.01)
            cache.dumps(edited)

        t_rec = _median(recovery, args.repeat)
        print(f"save over the commented file after one key edit {t_edit * 1000:.0f} ms; "
              f"recovery text after one edit (per-track cache) {t_rec * 1000:.0f} ms")


def _median(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


if __name__ == "__main__":
    main()
