"""How fast ``analyse`` runs, against a bare OpenCV DIS loop on the same frames, in one run.

Makes synthetic head videos with ``animatronic simulate`` (a seeded keyframe show), then
times, alternating and repeated:

  bare      decode → grey → DIS flow on the whole frame, nothing else: with the "fine"
            settings (the reference), and with OpenCV's ULTRAFAST (the stricter one)
  analyse   the library call: streamed decode on a reader thread, DIS, per-region medians,
            camera removal, correlation tables, lag against the show
  cli       the whole command, ``animatronic analyse VIDEO --regions R --show S -o DIR``
            (with the plots), as a user runs it: Python start-up and imports included

and prints medians, analyse/bare frames-per-second ratios (target ≥ 0.8), the CPU time
per frame of bare over analyse (what a loaded machine leaves of the speed), the paper's
1577 frames at 640x480 end to end (target < 15 s on 2 cores), the peak memory of a 1080p
analysis (streaming: it must not grow with the video's length), and the machine's load.

    .venv/bin/python bench/video.py [--repeat 3] [--frames 1577] [--keep DIR]

``--variants`` prints instead the real-world table of issue 16 (bench/video_variants.py):
the simulated Life of Pi head re-encoded as phones and webcams record it (H.264, HEVC,
VP9, dropped frames, 60 fps, interlaced, motion blur, LED flicker, auto-exposure, noise,
zoom and pan, portrait without a background box); for each, the vy table's largest error
against the simulator's truth for analyse and for a bare DIS ULTRAFAST loop, the mouth's
lag (100 ms put in) and analyse's throughput against the bare loop on the same frames:

    .venv/bin/python bench/video.py --variants [--seconds 20] [--only h.264] [--keep DIR] [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from animatronic.analysis.analyse import analyse  # noqa: E402
from animatronic.analysis.flow import DEFAULT_PRESET  # noqa: E402
from animatronic.analysis.regions import load_regions  # noqa: E402
from animatronic.analysis.video import open_video  # noqa: E402
from animatronic.pipeline import render_show  # noqa: E402
from animatronic.show import load_show  # noqa: E402
from video_variants import bare_loop  # noqa: E402  (bench/ is the script's folder)

FPS = 30.0


def write_show(path: Path, duration: float, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)

    def keys(n: int, lo: float, hi: float) -> str:
        t = np.sort(rng.uniform(0, duration, n))
        t[0], t[-1] = 0.0, duration
        return "[" + ", ".join(f'[{a:.3f}, {b:.3f}, "smooth"]' for a, b in zip(t, rng.uniform(lo, hi, n))) + "]"

    n = int(duration)
    text = f'format = "animatronic-show/1"\nrig = "head"\nduration = {duration:.4f}\n'
    for ctrl, k, lo, hi in (("jaw", 5 * n, 0, 1), ("nod", n, -0.6, 0.6), ("tilt", n, -0.6, 0.6),
                            ("brow", n, 0, 1), ("turn", n, -0.5, 0.5)):
        text += f'[[tracks]]\nname = "{ctrl}"\ncontrol = "{ctrl}"\nkeys = {keys(max(k, 2), lo, hi)}\n'
    path.write_text(text)


def cli(*args: str, **kw) -> subprocess.CompletedProcess:
    exe = ROOT / ".venv" / "bin" / "animatronic"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "animatronic"]
    return subprocess.run([*cmd, *args], check=True, capture_output=True, text=True, **kw)


def make_video(folder: Path, size: tuple[int, int], frames: int) -> tuple[Path, Path, Path]:
    name = f"head_{size[0]}x{size[1]}_{frames}"
    show, video = folder / f"{name}.show", folder / f"{name}.mp4"
    regions = folder / f"{name}.regions.toml"
    if not video.exists():
        write_show(show, (frames - 1) / FPS)
        cli("simulate", str(show), "-o", str(video), "--size", f"{size[0]}x{size[1]}", "--fps", f"{FPS:g}",
            "--delay-ms", "100", "-q")
    return show, video, regions


def library(video: Path, regions: Path, show: Path) -> tuple[float, int, float, str]:
    """Seconds, frames, the mouth's lag (ms) and the DIS preset of one ``analyse`` call."""
    s, rig = load_show(show)
    frames = render_show(s, rig)
    t0 = time.perf_counter()
    info = open_video(video)
    reg, _ = load_regions(regions).fit_to(info.width, info.height)
    a = analyse(info, reg, frames=frames.frames, show_duration=frames.duration)
    lag = next(x.estimate.lag_ms for x in a.lags if x.region == "M")
    return time.perf_counter() - t0, a.signals.frames, lag, a.preset


def whole_command(video: Path, regions: Path, show: Path, out: Path) -> float:
    t0 = time.perf_counter()
    cli("analyse", str(video), "--regions", str(regions), "--show", str(show), "-o", str(out), "-q")
    return time.perf_counter() - t0


PEAK_RSS = """
import resource, sys
from animatronic.cli import main
code = main(sys.argv[1:])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)
sys.exit(code)
"""


def peak_rss_mb(video: Path, regions: Path, out: Path) -> int:
    proc = subprocess.run([sys.executable, "-c", PEAK_RSS, "analyse", str(video), "--regions", str(regions),
                           "-o", str(out), "-q", "--no-plots"], check=True, capture_output=True, text=True)
    return int(proc.stdout.strip().splitlines()[-1])


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, help="timed runs (median): default 3, with --variants 1")
    ap.add_argument("--frames", type=int, default=1577, help="frames of the 640x480 video (the paper's 1577)")
    ap.add_argument("--frames-720", type=int, default=600)
    ap.add_argument("--frames-1080", type=int, default=300)
    ap.add_argument("--keep", metavar="DIR", help="keep (and reuse) the videos in this folder")
    ap.add_argument("--variants", action="store_true", help="the real-world variants table instead")
    ap.add_argument("--seconds", type=float, default=20.0, help="--variants: seconds of the Life of Pi show")
    ap.add_argument("--only", action="append", help="--variants: only variants whose name contains this")
    ap.add_argument("--track", action="store_true", help="--variants: also a column with --track-regions")
    ap.add_argument("--preset", action="append", help="--variants: a column per DIS preset (default: analyse's own)")
    args = ap.parse_args()

    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-video-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"load before: {load()}")
    if args.variants:
        from video_variants import run_variants

        s, rig = load_show(ROOT / "shows" / "life_of_pi.show")
        rendered = render_show(s, rig)
        configs: dict[str, dict] = {p: {"preset": p} for p in args.preset} if args.preset else {"analyse": {}}
        if args.track:
            configs["track"] = {"track": True}
        print(f"cores: {os.cpu_count()}, OpenCV {cv2.__version__}; Life of Pi head, first {args.seconds:g} s, "
              f"640x480, 100 ms lag; videos in {folder}")
        run_variants(rendered.frames, rendered.duration, folder, seconds=args.seconds, size=(640, 480),
                     only=args.only, configs=configs, repeat=args.repeat or 1)
        print(f"\nload after: {load()}")
        return 0
    print(f"cores: {os.cpu_count()}, OpenCV {cv2.__version__} threads {cv2.getNumThreads()}, DIS preset {DEFAULT_PRESET!r}")
    t0 = time.perf_counter()
    cases = [((640, 480), args.frames), ((1280, 720), args.frames_720)]
    videos = {size: make_video(folder, size, n) for size, n in cases}
    print(f"made the videos in {time.perf_counter() - t0:.1f} s ({folder})\n")

    print("ratio: median over runs of analyse fps / bare fps of the same run (runs alternate, so both see")
    print(f"the same load); bare: whole-frame DIS {DEFAULT_PRESET!r} (the reference), uf: whole-frame ULTRAFAST")
    print("(OpenCV's fastest, the stricter reference); cpu: bare's CPU seconds / analyse's, all threads (what a")
    print("loaded machine leaves of the speed); cli s: the whole command with plots, as a user runs it")
    print(f"{'video':<18}{'frames':>7}{'bare fps':>10}{'uf fps':>8}{'analyse fps':>13}{'ratio':>7}{'vs uf':>7}"
          f"{'cpu':>6}{'cli s':>8}{'lag M ms':>10}  preset")
    for size, n in cases:
        show, video, regions = videos[size]
        bare, uf, lib, cpu, whole, lags = [], [], [], [], [], []
        preset = ""
        for _ in range(args.repeat or 3):
            c0 = time.process_time()
            _, tb, nb = bare_loop(video, DEFAULT_PRESET, backend=cv2.CAP_ANY)
            c1 = time.process_time()
            _, tu, nu = bare_loop(video, "ultrafast", backend=cv2.CAP_ANY)
            c2 = time.process_time()
            ta, na, lag, preset = library(video, regions, show)
            c3 = time.process_time()
            bare.append(nb / tb)
            uf.append(nu / tu)
            lib.append(na / ta)
            cpu.append(((c1 - c0) / nb) / ((c3 - c2) / na))
            lags.append(lag)
            whole.append(whole_command(video, regions, show, folder / "out"))
        ratio = statistics.median(a / b for a, b in zip(lib, bare))
        ratio_uf = statistics.median(a / b for a, b in zip(lib, uf))
        print(f"{size[0]}x{size[1]:<10}{n:>7}{statistics.median(bare):>10.1f}{statistics.median(uf):>8.1f}"
              f"{statistics.median(lib):>13.1f}{ratio:>7.2f}{ratio_uf:>7.2f}{statistics.median(cpu):>6.2f}"
              f"{statistics.median(whole):>8.2f}{statistics.median(lags):>10.1f}  {preset}")
        print(f"{'':18}runs: bare {', '.join(f'{x:.0f}' for x in bare)}; uf {', '.join(f'{x:.0f}' for x in uf)}; "
              f"analyse {', '.join(f'{x:.0f}' for x in lib)}; cli {', '.join(f'{x:.2f}' for x in whole)} s")

    # Streaming: peak memory must not grow with the video's length.
    rss = {}
    for n in (args.frames_1080 // 5, args.frames_1080):
        show, video, regions = make_video(folder, (1920, 1080), n)
        rss[n] = peak_rss_mb(video, regions, folder / "o1080")
    held = args.frames_1080 * 1920 * 1080 * 3 // 2**20
    print("\n1920x1080 analyse peak RSS: " + ", ".join(f"{n} frames {mb} MB" for n, mb in rss.items())
          + f" (holding {args.frames_1080} frames would take {held} MB)")
    print(f"\nload after: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
