"""FSEQ sizes and write times of a long show (the issue's "1-hour show, v2 zstd").

A head show of ``--minutes`` (default 60) with seeded random keyframes on every gesture at
100 Hz, rendered to ticks through the pipeline, then written as FSEQ v2 zstd / v2
uncompressed / v1, 16 and 8 bit; prints bytes, bytes per frame, the ratio to raw, the write
time and a read-back check, with the machine's load.

    .venv/bin/python bench/fseq.py
    .venv/bin/python bench/fseq.py --minutes 10
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from animatronic.fseqout import channel_ranges, decode_channels, encode_channels, fseq_bytes, parse_fseq  # noqa: E402
from animatronic.pipeline import render_show  # noqa: E402
from animatronic.render import channels_for, to_units  # noqa: E402
from animatronic.show import load_show  # noqa: E402


def make_show(folder: Path, seconds: float, seed: int = 1) -> Path:
    rng = np.random.default_rng(seed)
    text = f'format = "animatronic-show/1"\nrig = "head"\nrate = 100\nduration = {seconds}\n'
    for ctrl, per_s, lo, hi in (("jaw", 4, 0.0, 1.0), ("nod", 0.5, -0.6, 0.6), ("tilt", 0.3, -0.6, 0.6),
                                ("brow", 0.3, 0.0, 1.0), ("turn", 0.2, -0.5, 0.5)):
        n = max(2, int(seconds * per_s))
        t = np.unique(np.round(np.sort(rng.uniform(0, seconds, n)), 2))
        t[0], t[-1] = 0.0, seconds
        n = len(t)
        keys = ", ".join(f'[{a:.2f}, {b:.3f}, "smooth"]' for a, b in zip(t, rng.uniform(lo, hi, n)))
        text += f'\n[[tracks]]\nname = "{ctrl}"\ncontrol = "{ctrl}"\nkeys = [{keys}]\n'
    p = folder / "long.show"
    p.write_text(text)
    return p


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0)
    args = ap.parse_args()
    load = lambda: subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()  # noqa: E731
    print(f"fseq bench: {args.minutes:g}-minute head show (9 strings) at 100 Hz; {os.cpu_count()} cores; load: {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        show, rig = load_show(make_show(Path(tmp), args.minutes * 60))
        t0 = time.perf_counter()
        frames = render_show(show, rig).frames
        channels = channels_for(show, rig)
        ticks, _ = to_units(frames, channels, "ticks")
        print(f"render: {len(frames)} frames in {time.perf_counter() - t0:.2f} s")
        lo, hi = channel_ranges(channels, "ticks")
        print(f"{'layout':28s} {'bytes':>12s} {'B/frame':>8s} {'of raw':>7s} {'write s':>8s} {'read s':>7s}  read back")
        for version, comp, bits in ((2, "zstd", 16), (2, "none", 16), (1, "none", 16), (2, "zstd", 8)):
            data = encode_channels(ticks, lo, hi, bits)
            t0 = time.perf_counter()
            blob = fseq_bytes(data, step_ms=10, version=version, compression=comp, media="voice.wav")
            tw = time.perf_counter() - t0
            t0 = time.perf_counter()
            back = parse_fseq(blob)
            tr = time.perf_counter() - t0
            ok = np.array_equal(back.frames, data)
            if bits == 16:
                ok &= np.array_equal(np.rint(decode_channels(back.frames, lo, hi, 16)), ticks)
            name = f"v{version} {comp} {bits}-bit"
            print(f"{name:28s} {len(blob):12,d} {len(blob) / len(frames):8.2f} {len(blob) / data.nbytes:7.1%} {tw:8.2f} {tr:7.2f}  "
                  f"{'equal' if ok else 'DIFFERENT'}")
    print(f"load after: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
