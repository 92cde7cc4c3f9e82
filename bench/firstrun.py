"""Benchmark: the first command after install against later runs, and start-up.

numba compiles librosa's kernels and ours on first use and caches them on disk; setup.sh
compiles them at install (``python -m animatronic.warmup``). This script measures, each
in a fresh process:

- ``new`` with an empty numba cache and an empty feature cache (what the first command
  after a bare ``pip install`` costs);
- ``new`` with the numba cache filled by the warm-up (what the first command after
  ``setup.sh`` costs) and an empty feature cache;
- ``new`` again (numba cache and feature cache warm: later runs);
- start-up: ``new`` on 1 s of audio with warm caches, and ``--help``.

    .venv/bin/python bench/firstrun.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXE = [sys.executable, "-m", "animatronic"]


def run(args: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        audio = d / "voice.flac"
        shutil.copy(ROOT / "shows" / "life_of_pi.flac", audio)
        short = d / "short.wav"
        import numpy as np
        import soundfile as sf

        sr = 16000
        t = np.arange(sr) / sr
        sf.write(short, (0.3 * np.sin(2 * np.pi * 180 * t) * (np.sin(2 * np.pi * 3 * t) > 0)).astype(np.float32), sr)

        def env(numba: Path, feats: Path) -> dict[str, str]:
            return {**os.environ, "NUMBA_CACHE_DIR": str(numba), "ANIMATRONIC_CACHE": str(feats)}

        def fresh(name: str) -> Path:
            p = d / f"{name}-{time.perf_counter_ns()}"
            p.mkdir()
            return p

        cold, warm_setup, later, startup = [], [], [], []
        for _ in range(args.repeat):
            cold.append(run([*EXE, "new", str(d / "a.show"), "--audio", str(audio), "--force"], env(fresh("numba"), fresh("f"))))
            nb = fresh("numba")
            subprocess.run([sys.executable, "-m", "animatronic.warmup"], env=env(nb, fresh("f")), check=True)
            warm_setup.append(run([*EXE, "new", str(d / "b.show"), "--audio", str(audio), "--force"], env(nb, fresh("f"))))
            feats = fresh("f")
            run([*EXE, "new", str(d / "c.show"), "--audio", str(audio), "--force"], env(nb, feats))
            later.append(run([*EXE, "new", str(d / "c.show"), "--audio", str(audio), "--force"], env(nb, fresh("f"))))
            run([*EXE, "new", str(d / "s.show"), "--audio", str(short), "--force"], env(nb, feats))
            startup.append(run([*EXE, "new", str(d / "s.show"), "--audio", str(short), "--force"], env(nb, feats)))
        helps = [run([*EXE, "--help"], dict(os.environ)) for _ in range(args.repeat)]

    def line(name: str, xs: list[float]) -> str:
        return f"{name:58s} median {statistics.median(xs):6.2f} s  (runs: {', '.join(f'{x:.2f}' for x in xs)})"

    print(f"audio: shows/life_of_pi.flac (53 s); medians of {args.repeat}")
    print(line("new, empty numba cache (first run after a bare install)", cold))
    print(line("new, numba cache from the warm-up (first run after setup)", warm_setup))
    print(line("new, later run (numba warm, features not cached)", later))
    print(line("start-up: new on 1 s of audio, everything cached", startup))
    print(line("animatronic --help", helps))
    print(f"first run after setup / later run: {statistics.median(warm_setup) / statistics.median(later):.2f}")
    print(f"load after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
