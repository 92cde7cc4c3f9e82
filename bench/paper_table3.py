"""The paper's table 3 beside the simulated head's: the Life of Pi show, six face regions.

Runs, as a user would, ``animatronic simulate shows/life_of_pi.show`` (640x480, 30 fps,
100 ms delay) twice — the head as drawn (each gesture moves its own part) and with
``--folded`` (the slices coupled: a pull spreads along the stack) — then ``animatronic
analyse ... --show``, and prints the vy correlation tables of both beside the paper's
(Yim et al. 2018, table 3: the real head, 1577 frames), with the mean and largest
difference over the 15 pairs, and the two pairs issue 16 names (forehead–mouth 0.73, the
eyes 0.88).

    .venv/bin/python bench/paper_table3.py [--size 640x480] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHOW = ROOT / "shows" / "life_of_pi.show"
NAMES = ["F", "LE", "RE", "N", "M", "C"]
#: Yim et al. 2018, table 3 (the real head, Life of Pi, 1577 frames).
PAPER = np.array([
    [1, 0.88, 0.71, 0.72, 0.73, 0.67],
    [0.88, 1, 0.88, 0.79, 0.76, 0.72],
    [0.71, 0.88, 1, 0.93, 0.88, 0.88],
    [0.72, 0.79, 0.93, 1, 0.98, 0.93],
    [0.73, 0.76, 0.88, 0.98, 1, 0.93],
    [0.67, 0.72, 0.88, 0.93, 0.93, 1],
])


def run(folder: Path, name: str, size: str, *extra: str) -> tuple[np.ndarray, float, dict]:
    exe = [sys.executable, "-m", "animatronic"]
    video = folder / f"{name}.mp4"
    t0 = time.perf_counter()
    subprocess.run([*exe, "simulate", str(SHOW), "-o", str(video), "--size", size, "--delay-ms", "100", "-q", *extra], check=True)
    subprocess.run([*exe, "analyse", str(video), "--regions", str(folder / f"{name}.regions.toml"), "--show", str(SHOW),
                    "-o", str(folder / name), "--no-plots", "-q"], check=True)
    rep = json.loads((folder / name / "report.json").read_text())
    assert rep["names"] == NAMES, rep["names"]
    return np.array(rep["correlation"]["vy"], float), time.perf_counter() - t0, rep["lag"]


def rows(table: np.ndarray) -> list[str]:
    out = ["      " + "".join(f"{n:>6}" for n in NAMES)]
    for i, n in enumerate(NAMES):
        out.append(f"{n:<6}" + "".join(f"{'1' if i == j else f'{table[i, j]:.2f}':>6}" for j in range(6)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--keep", type=Path, help="keep the videos and reports in this folder")
    args = ap.parse_args()
    print(f"load before: {os.getloadavg()[0]:.1f} (2 cores shared)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        drawn, t_drawn, _ = run(folder, "drawn", args.size)
        folded, t_folded, lag = run(folder, "folded", args.size, "--folded")
    print(f"Life of Pi, simulated at {args.size}, 30 fps; vy correlation over the whole show "
          f"(simulate + analyse: drawn {t_drawn:.0f} s, folded {t_folded:.0f} s)\n")
    titles = ["paper, table 3 (real head)", "simulated, as drawn", "simulated, --folded"]
    cols = [rows(PAPER), rows(drawn), rows(folded)]
    w = max(len(r) for c in cols for r in c) + 4
    print("".join(f"{t:<{w}}" for t in titles).rstrip())
    for parts in zip(*cols):
        print("".join(f"{p:<{w}}" for p in parts).rstrip())
    iu = np.triu_indices(6, 1)
    print()
    for title, t in (("as drawn", drawn), ("--folded", folded)):
        d = np.abs(t - PAPER)[iu]
        print(f"{title:<9} |difference| to the paper over the 15 pairs: mean {d.mean():.3f}, largest {d.max():.2f}; "
              f"forehead–mouth {t[0, 4]:.2f} (paper 0.73), eyes {t[1, 2]:.2f} (0.88), nose–mouth {t[3, 4]:.2f} (0.98)")
    m = lag.get("M", {})
    print(f"--folded mouth lag {m.get('lag_ms')} ms (100 put in), r {m.get('r')}")
    print(f"load after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
