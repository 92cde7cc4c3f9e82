"""Real-world variants of the simulated head: table error vs the truth, mouth lag, throughput.

Used by ``bench/video.py --variants`` (see there). The simulated Life of Pi head (100 ms
behind its show) is drawn once, lossless at 60 fps; ffmpeg (and, for light and camera
motion, a few lines of OpenCV) re-encode it as phones and webcams record it. The truth is
the simulator's own displacement fields: the mean displacement in each region's box,
differenced frame to frame, gives the true velocity and the true correlation table.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from animatronic.analysis.analyse import analyse
from animatronic.analysis.correlate import correlation_matrix
from animatronic.analysis.flow import CROP_PRESET, PRESETS, make_dis
from animatronic.analysis.regions import Box, Regions
from animatronic.analysis.video import open_video, video_writer
from animatronic.render import Frames
from animatronic.simulate import HEAD_STRINGS, HeadView, pose_at, simulate_video

DELAY_MS = 100.0
X264 = ["-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p"]


def ffmpeg(*args: str) -> None:
    exe = shutil.which("ffmpeg")
    if exe is None:
        raise SystemExit("bench/video.py --variants needs the ffmpeg program (Debian package ffmpeg; setup.sh)")
    subprocess.run([exe, "-nostdin", "-hide_banner", "-loglevel", "error", "-y", *args], check=True)


def truth_table(frames: Frames, regions: Regions, size: tuple[int, int], n: int, fps: float) -> np.ndarray:
    """The true vy correlation table at ``fps`` over ``n`` frames, from the displacement fields."""
    view = HeadView(*size)
    poses = pose_at(frames, np.arange(n) / fps - DELAY_MS / 1000.0)
    y0, x0 = view._y0, view._x0
    mean_dy = np.zeros((n, len(regions.regions)))
    for k, row in enumerate(poses):
        _, dy = view.displacement(dict(zip(frames.strings, row)))
        full = np.zeros((size[1], size[0]), np.float32)
        full[y0:y0 + dy.shape[0], x0:x0 + dy.shape[1]] = dy
        for j, r in enumerate(regions.regions):
            b = r.box
            mean_dy[k, j] = full[b.y:b.y + b.h, b.x:b.x + b.w].mean()
    return correlation_matrix(np.diff(mean_dy, axis=0))


def table_error(table: np.ndarray, truth: np.ndarray) -> tuple[float, int]:
    """The largest |Δ| of ``table`` against ``truth``, and how many entries the truth has
    that the table lacks (NaN: a region measured as never moving). Those are counted, not
    skipped: a largest |Δ| over the rest alone would flatter a table that lost a region."""
    d = np.abs(np.asarray(table, float) - truth)
    missing = int((np.isnan(table) & np.isfinite(truth)).sum())
    return (float(np.nanmax(d)) if np.isfinite(d).any() else float("nan")), missing


def _err(e: tuple[float, int], width: int) -> str:
    return f"{f'{e[0]:.3f}' + (f' ({e[1]} nan)' if e[1] else ''):>{width}}"


def bare_loop(video: Path, preset: str = "ultrafast", *, backend: int = cv2.CAP_FFMPEG,
              boxes: list[Box] | None = None) -> tuple[np.ndarray | None, float, int]:
    """The bare loop: decode, grey, DIS on the whole frame, and (with ``boxes``) the median
    vy per box, nothing else: the least any optical-flow analysis must do, the reference for
    throughput and (with OpenCV's ULTRAFAST) for accuracy.

    Returns the vy table (None without boxes), seconds, frames.
    """
    dis = make_dis(preset)
    t0 = time.perf_counter()
    cap = cv2.VideoCapture(str(video), backend)
    ok, frame = cap.read()
    prev = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    rows = []
    n = 1
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        cur = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        flow = dis.calc(prev, cur, None)
        if boxes is not None:
            rows.append([float(np.median(flow[b.y:b.y + b.h, b.x:b.x + b.w, 1])) for b in boxes])
        prev = cur
        n += 1
    cap.release()
    table = correlation_matrix(np.array(rows)) if boxes is not None else None
    return table, time.perf_counter() - t0, n


def _python_variant(src: Path, out: Path, fn: Callable[[int, float, np.ndarray], np.ndarray]) -> None:
    """Re-write ``src`` frame by frame through ``fn(k, t, bgr)`` into lossless FFV1."""
    info = open_video(src)
    cap = cv2.VideoCapture(str(src), cv2.CAP_FFMPEG)
    with video_writer(out, fps=info.fps, size=info.size) as w:
        k = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            w.write(fn(k, k / info.fps, frame))
            k += 1
    cap.release()


def flicker(k: int, t: float, img: np.ndarray) -> np.ndarray:
    # 50 Hz LED flicker (100 Hz light ripple) seen by a 30 fps camera with a short exposure.
    g = 1.0 + 0.1 * np.sin(2 * np.pi * 100.0 * t + 0.3)
    return np.clip(img.astype(np.float32) * g, 0, 255).astype(np.uint8)


def exposure(k: int, t: float, img: np.ndarray) -> np.ndarray:
    # Auto-exposure hunting: gain 1 → 0.7 → 1.15 over a few seconds, with a small offset.
    g = 1.0 - 0.3 * np.sin(np.pi * min(t / 4.0, 1.0)) + 0.15 * max(0.0, np.sin(2 * np.pi * (t - 4.0) / 10.0))
    return np.clip(img.astype(np.float32) * g + 8 * (g - 1), 0, 255).astype(np.uint8)


def noise(k: int, t: float, img: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng(1000 + k)
    return np.clip(img.astype(np.float32) + rng.normal(0, 8, img.shape[:2])[:, :, None], 0, 255).astype(np.uint8)


def zoom_pan(k: int, t: float, img: np.ndarray) -> np.ndarray:
    # A slow 5 % zoom in and out about a drifting centre, and a pan of up to 12 px.
    h, w = img.shape[:2]
    s = 1.0 + 0.05 * 0.5 * (1 - np.cos(2 * np.pi * t / 8.0))
    cx, cy = w / 2 + 8 * np.sin(2 * np.pi * t / 11.0), h / 2
    m = cv2.getRotationMatrix2D((cx, cy), 0.0, s)
    m[0, 2] += 12 * np.sin(2 * np.pi * t / 7.0)
    m[1, 2] += 6 * np.sin(2 * np.pi * t / 5.0)
    return cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


@dataclass
class Variant:
    name: str
    make: Callable[[Path, Path, Path], Path]  # (base60, base30, folder) -> video
    portrait: bool = False
    lag_tol_ms: float = 1000 / 30


def _enc(name: str, args: list[str], suffix: str = ".mp4", src30: bool = True) -> Callable[[Path, Path, Path], Path]:
    def make(b60: Path, b30: Path, folder: Path) -> Path:
        out = folder / (name + suffix)
        if not out.exists():
            ffmpeg("-i", str(b30 if src30 else b60), *args, str(out))
        return out
    return make


def _twins(name: str, stem: str, args: list[str], *, src30: bool = True, lag_tol_ms: float = 1000 / 30,
           h264: tuple[str, ...] = (), ffv1: tuple[str, ...] = ()) -> tuple[Variant, Variant]:
    """A variant encoded as a phone does (H.264 crf 18) and its lossless (FFV1) twin."""
    return (Variant(name, _enc(stem, [*args, *X264, *h264, "-crf", "18"], src30=src30), lag_tol_ms=lag_tol_ms),
            Variant(f"{name.split(' (')[0]}, FFV1", _enc(stem + "_ffv1", [*args, "-c:v", "ffv1", *ffv1], ".mkv", src30=src30),
                    lag_tol_ms=lag_tol_ms))


def _py(name: str, fn: Callable[[int, float, np.ndarray], np.ndarray]) -> Callable[[Path, Path, Path], Path]:
    def make(b60: Path, b30: Path, folder: Path) -> Path:
        out = folder / (name + ".mkv")
        if not out.exists():
            _python_variant(b30, out, fn)
        return out
    return make


VARIANTS = [
    Variant("lossless FFV1", lambda b60, b30, f: b30),
    Variant("H.264 crf 18", _enc("h264_18", [*X264, "-crf", "18"])),
    Variant("H.264 crf 23", _enc("h264_23", [*X264, "-crf", "23"])),
    Variant("H.264 crf 35", _enc("h264_35", [*X264, "-crf", "35"])),
    Variant("HEVC crf 28", _enc("hevc_28", ["-c:v", "libx265", "-preset", "veryfast", "-crf", "28",
                                            "-x265-params", "log-level=error", "-pix_fmt", "yuv420p"])),
    Variant("VP9 crf 40", _enc("vp9_40", ["-c:v", "libvpx-vp9", "-crf", "40", "-b:v", "0", "-deadline", "good",
                                          "-cpu-used", "5", "-row-mt", "1"], ".webm")),
    # The next four are encoded as phones do (H.264 crf 18), and each again lossless (FFV1):
    # the lossless twin measures what the variant itself does to the table, apart from what
    # the encoder does (the crf 18 row).
    *_twins("VFR (10 % dropped)", "vfr", ["-vf", "select='eq(n,0)+gt(random(0),0.1)'", "-fps_mode", "vfr"]),
    *_twins("60 fps (fps filter)", "fps60", ["-vf", "fps=60"], lag_tol_ms=1000 / 60),
    *_twins("interlaced 30i", "interlaced", ["-vf", "tinterlace=mode=interleave_top,setfield=tff"], src30=False,
            h264=("-flags", "+ildct+ilme"), ffv1=("-field_order", "tt")),
    *_twins("motion blur (3 fr)", "blur", ["-vf", "tmix=frames=3,select='mod(n\\,2)',setpts=N/30/TB", "-r", "30"],
            src30=False),
    Variant("LED flicker ±10 %", _py("flicker", flicker)),
    Variant("auto-exposure ramp", _py("exposure", exposure)),
    Variant("noise σ 8", _py("noise", noise)),
    Variant("zoom 5 % + pan", _py("zoom", zoom_pan)),
    Variant("portrait 9:16, no bg", lambda b60, b30, f: f / "portrait.mkv", portrait=True),
]


def _stamp(frames: Frames, seconds: float, size: tuple[int, int]) -> str:
    """What the kept videos were made from: the simulator's source, the show's rendered pulls
    over the seconds drawn (its jaw is derived from the audio: a changed jaw generator
    changes the truth, not a kept video), length and size."""
    import hashlib

    import animatronic.simulate as sim

    h = hashlib.sha256(Path(sim.__file__).read_bytes())
    drawn = frames.t <= seconds + 1.0
    h.update(np.round(frames.pulls[drawn], 4).tobytes())
    h.update(f"{seconds:g} {size}".encode())
    return h.hexdigest()[:16]


def make_bases(frames: Frames, folder: Path, seconds: float, size: tuple[int, int]) -> dict[str, Path]:
    """Lossless 60 fps and 30 fps landscape heads and a 30 fps 9:16 portrait one.

    A folder kept from an earlier run (``--keep``) is reused only if it was made by the same
    simulator and variants at the same length and size: else its videos are made again (a
    simulator changed since gave the tables of the old drawing against the new truth).
    """
    stamp = folder / "made-by.txt"
    if not stamp.exists() or stamp.read_text().strip() != _stamp(frames, seconds, size):
        for old in list(folder.glob("*.mkv")) + list(folder.glob("*.mp4")) + list(folder.glob("*.webm")):
            old.unlink()
    b60, b30, por = folder / "base60.mkv", folder / "base30.mkv", folder / "portrait.mkv"
    if not b60.exists():
        simulate_video(frames, b60, duration=seconds, fps=60.0, size=size, delay_ms=DELAY_MS)
    if not b30.exists():
        ffmpeg("-i", str(b60), "-vf", "select='not(mod(n\\,2))',setpts=N/30/TB", "-r", "30", "-c:v", "ffv1", str(b30))
    if not por.exists():
        psize = (int(round(size[1] * 9 / 16 / 2)) * 2, size[1])
        simulate_video(frames, por, duration=seconds, fps=30.0, size=psize, delay_ms=DELAY_MS)
    stamp.write_text(_stamp(frames, seconds, size) + "\n")
    return {"60": b60, "30": b30, "portrait": por}


def run_variants(frames: Frames, duration: float, folder: Path, *, seconds: float, size: tuple[int, int],
                 only: list[str] | None = None, configs: dict[str, dict] | None = None, repeat: int = 1) -> None:
    bases = make_bases(frames, folder, seconds, size)
    reg = HeadView(*size).regions()
    # The portrait head fills the frame: no background box (the frame outside the regions).
    preg = replace(HeadView(*open_video(bases["portrait"]).size).regions(), background=None)
    n30 = int(np.floor(seconds * 30 + 1e-9)) + 1
    truth = truth_table(frames, reg, size, n30, 30.0)
    ptruth = truth_table(frames, preg, open_video(bases["portrait"]).size, n30, 30.0)
    configs = configs or {"analyse": {}}
    head = f"{'variant':<22}" + "".join(f"{name + ' err':>14}" for name in configs) + f"{'bare err':>10}" \
        + "".join(f"{'lag ' + name:>13}" for name in configs) + "".join(f"{'ratio ' + n:>15}" for n in configs) \
        + "".join(f"{'cpu ' + n:>13}" for n in configs) + "".join(f"{'same ' + n:>14}" for n in configs) + "  preset"
    print("err: largest |Δ| of the vy table against the truth (\"(k nan)\": k entries the table lacks, a region")
    print("measured as never moving); bare: DIS ULTRAFAST + median per box, nothing else; FFV1: a variant's")
    print("lossless twin (what it does apart from the encoder);")
    print("lag: the mouth's (100 ms put in); ratio: analyse fps / bare ULTRAFAST loop fps, same frames, alternated;")
    print("cpu: bare ULTRAFAST loop's CPU seconds / analyse's, all threads (what a loaded machine leaves of the")
    print(f"speed); ratio and cpu: medians of {repeat} alternated run(s); same: analyse fps / a bare loop with")
    print("analyse's own DIS preset")
    print(head)
    for v in VARIANTS:
        if only and not any(o.lower() in v.name.lower() for o in only):
            continue
        video = v.make(bases["60"], bases["30"], folder)
        regions = preg if v.portrait else reg
        tt = ptruth if v.portrait else truth
        info = open_video(video)
        fitted, _ = regions.fit_to(info.width, info.height)
        bt, _, _ = bare_loop(video, boxes=[r.box for r in fitted.regions])
        errs, lags, ratios, cpus, same, notes = [], [], [], [], [], []
        presets = []
        for name, kw in configs.items():
            runs, cpu = [], []
            for _ in range(max(repeat, 1)):
                c0 = time.process_time()
                _, tb, nb = bare_loop(video)
                c1 = time.process_time()
                t0 = time.perf_counter()
                a = analyse(info, fitted, frames=frames, show_duration=duration, **kw)
                ta = time.perf_counter() - t0
                runs.append(tb / ta)
                cpu.append((c1 - c0) / (time.process_time() - c1))
            if a.preset in PRESETS and a.preset != CROP_PRESET:  # a whole-frame loop with analyse's preset
                _, ts, ns = bare_loop(video, a.preset)
                same.append(ts / ta)  # the same frames read: a ratio of times (repeats are dropped later)
            else:
                same.append(float("nan"))
            presets.append(a.preset)
            errs.append(table_error(a.tables["vy"], tt))
            m = next(x.estimate for x in a.lags if x.region == "M")
            lags.append(m.lag_ms if m else float("nan"))
            ratios.append(float(np.median(runs)))
            cpus.append(float(np.median(cpu)))
            notes += [n for n in a.notes if n not in notes]
        be = table_error(bt, tt)
        print(f"{v.name:<22}" + "".join(_err(e, 14) for e in errs) + _err(be, 10)
              + "".join(f"{x:>13.1f}" for x in lags) + "".join(f"{r:>15.2f}" for r in ratios)
              + "".join(f"{r:>13.2f}" for r in cpus)
              + "".join(f"{r:>14.2f}" if r == r else f"{'—':>14}" for r in same) + "  " + "/".join(dict.fromkeys(presets)), flush=True)
        for n in notes:
            print(f"{'':<22}note: {n[:150]}")
