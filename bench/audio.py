"""Benchmark of `animatronic new`: real-time factors, memory on a long file, the PNG.

    .venv/bin/python bench/audio.py                 # 60 s and 10 min of speech, pocketsphinx, PNG
    .venv/bin/python bench/audio.py --long 7200     # also a 2-hour file: time and peak RSS
    .venv/bin/python bench/audio.py --repeat 5

Speech is espeak-ng (stand-in narration). Each figure is the median of --repeat runs of
`animatronic new ... --no-cache` inside one process after a warm-up (numba's JIT and the
imports are paid once, as in the editor); a cold command-line run is timed once too.
The real-time factor is seconds of audio per second of work. Targets: >= 200x for the
default path, >= 5x with --phonemes pocketsphinx.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PARAGRAPHS = [
    "Day forty one. Or maybe forty two. I have stopped trusting the knots on my rope.",
    "The sea is flat this morning, flat as a plate, and the sky is the colour of milk.",
    "The tiger is asleep under the canvas. I can hear him breathing, slow and heavy, like a motor far away.",
    "People ask me how a boy can share a boat with a tiger. The answer is simple. You do not share it. You divide it.",
    "He has the bow, the shade, and the fish. I have the stern, the raft, and my fear.",
    "Yesterday a flying fish landed at my feet. Silver, trembling, beautiful. I threw it to him.",
    "Do you think he knows my name? Tonight the stars will come out, millions of them.",
    "I will tell him a story. He will not listen. But I will tell it anyway.",
]


def speech_file(path: Path, seconds: float) -> Path:
    """About ``seconds`` of espeak-ng speech (paragraphs repeated), 22.05 kHz mono WAV,
    written block by block."""
    from animatronic.audio.espeak import synthesize

    parts = [synthesize(p).samples for p in PARAGRAPHS]
    gap = np.zeros(int(0.4 * 22050), np.int16)
    done = 0
    with sf.SoundFile(str(path), "w", samplerate=22050, channels=1, subtype="PCM_16") as fh:
        i = 0
        while done < seconds * 22050:
            block = np.concatenate((parts[i % len(parts)], gap))
            block = block[: int(seconds * 22050) - done]
            fh.write(block)
            done += len(block)
            i += 1
    return path


def time_new(audio: Path, folder: Path, repeat: int, extra: list[str]) -> tuple[list[float], list[float]]:
    """Wall-clock and CPU seconds (this process, all its threads) of each run."""
    from animatronic.cli import main

    times, cpu = [], []
    for k in range(repeat):
        show = folder / f"bench{k}.show"
        t0, c0 = time.perf_counter(), time.process_time()
        rc = main(["new", str(show), "--audio", str(audio), "--no-cache", "--force", "-q", *extra])
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        assert rc == 0, rc
    return times, cpu


def report(label: str, seconds: float, runs: tuple[list[float], list[float]]) -> None:
    # The CPU-time figure is the one to compare on a shared machine: the wall clock there
    # counts the other users' work too.
    times, cpu = runs
    med, cmed = statistics.median(times), statistics.median(cpu)
    print(f"{label:<34} audio {seconds:7.1f} s   new {med:7.3f} s wall (median of {len(times)}; min {min(times):.3f}, max {max(times):.3f})   "
          f"{seconds / med:7.1f}x real time wall, {seconds / cmed:7.1f}x by CPU time ({cmed:.3f} s)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--long", type=float, default=0.0, metavar="S", help="also time a file this long (e.g. 7200) and its peak RSS")
    ap.add_argument("--png", default=str(ROOT / "out" / "life_of_pi.png"), help="where to write the life_of_pi picture")
    ap.add_argument("--no-pocketsphinx", action="store_true")
    args = ap.parse_args()

    os.environ.setdefault("ANIMATRONIC_CACHE", tempfile.mkdtemp(prefix="animatronic-bench-cache-"))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    with tempfile.TemporaryDirectory(prefix="animatronic-bench-") as tmp:
        d = Path(tmp)
        a60 = speech_file(d / "speech60.wav", 60.0)
        a600 = speech_file(d / "speech600.wav", 600.0)
        time_new(a60, d, 1, [])  # warm-up: imports, numba JIT
        report("new (features), 60 s", 60.0, time_new(a60, d, args.repeat, []))
        report("new (features), 10 min", 600.0, time_new(a600, d, args.repeat, []))
        if not args.no_pocketsphinx:
            try:
                import pocketsphinx  # noqa: F401
            except ImportError:
                print("pocketsphinx not installed: skipped (pip install 'animatronic[phonemes]')")
            else:
                report("new --phonemes pocketsphinx, 60 s", 60.0, time_new(a60, d, args.repeat, ["--phonemes", "pocketsphinx"]))
                report("new --phonemes pocketsphinx, 10 min", 600.0, time_new(a600, d, max(1, args.repeat // 2), ["--phonemes", "pocketsphinx"]))
        # A cold run from the shell: imports and JIT (from numba's disk cache) included.
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "animatronic", "new", str(d / "cold.show"), "--audio", str(a60), "--no-cache", "-q"], check=True)
        print(f"{'cold command line, 60 s':<34} {time.perf_counter() - t0:.2f} s wall (python start, imports, analysis, render, write)")

        # Cached re-run: what `regen`/`render`/`play` pay the second time.
        from animatronic.cli import main as cli

        cli(["new", str(d / "warm.show"), "--audio", str(a600), "-q", "--force"])
        t0 = time.perf_counter()
        cli(["new", str(d / "warm.show"), "--audio", str(a600), "-q", "--force"])
        print(f"{'new again (cache hit), 10 min':<34} {time.perf_counter() - t0:.3f} s")

        if args.long:
            big = speech_file(d / "long.wav", args.long)
            size = big.stat().st_size / 2**20
            code = (
                "import resource, sys, time; from animatronic.cli import main; t=time.perf_counter(); "
                f"rc=main(['new', {str(d / 'long.show')!r}, '--audio', {str(big)!r}, '--no-cache', '-q']); "
                "print(time.perf_counter()-t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024); sys.exit(rc)"
            )
            out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
            took, rss = float(out[-2]), float(out[-1])
            whole = args.long * 16000 * 4 / 2**20
            print(
                f"{'new, long file':<34} audio {args.long:7.0f} s   new {took:7.1f} s   {args.long / took:7.1f}x real time   "
                f"peak RSS {rss:.0f} MB (file {size:.0f} MB; the whole file as 16 kHz float32 would be {whole:.0f} MB)"
            )

    # The picture of the example show.
    png = Path(args.png)
    png.parent.mkdir(parents=True, exist_ok=True)
    from animatronic.cli import main as cli

    cli(["regen", str(ROOT / "shows" / "life_of_pi.show"), "--dry-run", "-q", "--plot", str(png)])
    print(f"wrote {png}")
    print(f"peak RSS of this benchmark process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
