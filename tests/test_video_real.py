"""Videos as phones and webcams record them: each real-world trait on a video made for it.

A lossless simulated head (100 ms behind its show) is re-encoded with ffmpeg into one
variant per trait: dropped frames with a variable frame rate, 29.97 and 25 fps, a stream
that starts at a non-zero timestamp, a portrait video stored on its side with a rotation
tag, LED flicker and an auto-exposure ramp, a zooming and panning camera. The analysis must
keep the mouth's lag within one frame and the tables within 0.05 of the clean video's.
Clips are short and small (320x240, 6 s) to keep the fast suite fast.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from animatronic.analysis.video import open_video, read_frame
from animatronic.cli import main

pytestmark = pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="needs the Debian ffmpeg package (setup.sh)")

DELAY_MS = 100.0


def _show_text(duration: float, seed: int) -> str:
    rng = np.random.default_rng(seed)

    def keys(n: int, lo: float, hi: float) -> str:
        t = np.sort(rng.uniform(0, duration, n))
        t[0], t[-1] = 0.0, duration
        return "[" + ", ".join(f'[{a:.3f}, {b:.3f}, "smooth"]' for a, b in zip(t, rng.uniform(lo, hi, n))) + "]"

    n = max(int(duration), 1)
    text = f'format = "animatronic-show/1"\nrig = "head"\nrate = 100\nduration = {duration}\n'
    for ctrl, k, lo, hi in (("jaw", 5 * n, 0.0, 1.0), ("nod", n, -0.6, 0.6), ("tilt", n, -0.6, 0.6),
                            ("brow", n, 0.0, 1.0), ("turn", n, -0.5, 0.5)):
        text += f'\n[[tracks]]\nname = "{ctrl}"\ncontrol = "{ctrl}"\nkeys = {keys(max(k, 2), lo, hi)}\n'
    return text


def ffmpeg(*args: str) -> None:
    subprocess.run(["ffmpeg", "-nostdin", "-hide_banner", "-loglevel", "error", "-y", *args], check=True)


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    """The show, the lossless head video (30 fps unless asked), its regions."""
    folder = tmp_path_factory.mktemp("real")
    show = folder / "head.show"
    show.write_text(_show_text(6.0, seed=4))
    made: dict[tuple[str, str], Path] = {}

    def video(fps: str = "30", size: str = "320x240") -> Path:
        if (fps, size) not in made:
            out = folder / f"head_{fps}_{size}.mkv"
            assert main(["simulate", str(show), "-o", str(out), "--size", size, "--fps", fps,
                         "--delay-ms", f"{DELAY_MS:g}", "-q"]) == 0
            made[(fps, size)] = out
        return made[(fps, size)]

    return show, video, folder


def regions_of(video: Path) -> Path:
    return video.with_name(video.stem + ".regions.toml")


def analyse(video: Path, regions: Path, show: Path | None, out: Path, *extra: str) -> dict:
    args = ["analyse", str(video), "--regions", str(regions), "-o", str(out), "-q", "--no-plots", *extra]
    if show is not None:
        args += ["--show", str(show)]
    assert main(args) == 0
    return json.loads((out / "report.json").read_text())


def table_change(a: dict, b: dict, comp: str = "vy") -> float:
    x, y = np.array(a["correlation"][comp], float), np.array(b["correlation"][comp], float)
    return float(np.nanmax(np.abs(x - y)))


@pytest.fixture(scope="module")
def clean(head):
    show, video, folder = head
    v = video()
    return analyse(v, regions_of(v), show, folder / "clean")


def test_dropped_frames_keep_the_lag_within_a_frame(head, clean, tmp_path):
    """≈ 10 % of frames dropped at random, the survivors keeping their timestamps (VFR).

    The first frame is kept: times count from the first frame of the stream, the show time
    of which is ``--show-offset``.
    """
    show, video, _ = head
    src = video()
    vfr = tmp_path / "vfr.mkv"
    ffmpeg("-i", str(src), "-vf", "select='eq(n,0)+gt(random(0),0.1)'", "-fps_mode", "vfr", "-c:v", "ffv1", str(vfr))
    from animatronic.analysis.video import iter_frames

    assert sum(1 for _ in iter_frames(open_video(vfr))) < 0.95 * 181  # frames really were dropped
    rep = analyse(vfr, regions_of(src), show, tmp_path / "o")
    assert abs(rep["lag_ms"]["M"] - DELAY_MS) < 1000 / 30 / 2, rep["lag"]
    assert rep["lag"]["M"]["r"] > 0.8
    assert any("variable frame rate" in n for n in rep["notes"])
    assert table_change(rep, clean) <= 0.05
    assert rep["end"] == pytest.approx(6.0, abs=0.05)  # by the timestamps, not frames / fps


@pytest.mark.parametrize("fps", ["29.97", "25"])
def test_ntsc_and_pal_rates_with_a_late_start(head, tmp_path, fps):
    """29.97 and 25 fps, remuxed so that the stream starts at 3.5 s (a cut from a longer take)."""
    show, video, _ = head
    src = video(fps)
    late = tmp_path / "late.mp4"
    ffmpeg("-i", str(src), "-c:v", "libx264", "-crf", "12", "-preset", "veryfast", "-output_ts_offset", "3.5",
           str(late))
    probe = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=start_time", "-of", "csv=p=0",
                            str(late)], capture_output=True, text=True, check=True).stdout
    assert float(probe) == pytest.approx(3.5, abs=0.01)
    rep = analyse(late, regions_of(src), show, tmp_path / "o")
    assert rep["start"] == 0.0
    assert rep["fps"] == pytest.approx(float(fps), rel=1e-3)
    assert abs(rep["lag_ms"]["M"] - DELAY_MS) < 1000 / float(fps) / 2, rep["lag"]


def test_portrait_video_with_a_rotation_tag(head, tmp_path):
    """A phone held upright stores the picture on its side and tags it 'rotate 90'."""
    show, video, _ = head
    src = video("30", "240x320")  # the upright picture, and regions drawn on it
    side = tmp_path / "side.mp4"
    ffmpeg("-i", str(src), "-vf", "transpose=1", "-c:v", "libx264", "-crf", "12", "-preset", "veryfast", str(side))
    tagged = tmp_path / "tagged.mp4"
    ffmpeg("-i", str(side), "-c", "copy", "-metadata:s:v:0", "rotate=90", str(tagged))
    assert open_video(side).size == (320, 240)
    info = open_video(tagged)
    assert info.size == (240, 320)  # read upright
    upright = read_frame(open_video(src), 30).astype(float)
    assert np.abs(read_frame(info, 30).astype(float) - upright).mean() < 4.0
    rep = analyse(tagged, regions_of(src), show, tmp_path / "o")
    assert abs(rep["lag_ms"]["M"] - DELAY_MS) < 1000 / 30 / 2, rep["lag"]


def _rewrite(src: Path, out: Path, fn) -> Path:
    """Re-write ``src`` frame by frame through ``fn(k, t, bgr)`` (lossless FFV1)."""
    from animatronic.analysis.video import iter_frames, video_writer

    info = open_video(src)
    with video_writer(out, fps=info.fps, size=info.size) as w:
        for k, img in iter_frames(info, grey=False):
            w.write(fn(k, k / info.fps, img))
    return out


def _lib(video: Path, regions: Path, **kw):
    from animatronic.analysis.analyse import analyse as run
    from animatronic.analysis.regions import load_regions

    info = open_video(video)
    reg, _ = load_regions(regions).fit_to(info.width, info.height)
    return run(info, reg, **kw)


def _change(a, clean: dict) -> float:
    return float(np.nanmax(np.abs(a.tables["vy"] - np.array(clean["correlation"]["vy"], float))))


def test_flicker_and_auto_exposure_leave_the_tables(head, clean, tmp_path):
    """50 Hz LED flicker (±10 % at 100 Hz, seen at 30 fps) on top of an auto-exposure ramp."""
    _, video, _ = head
    src = video()

    def light(k: int, t: float, img: np.ndarray) -> np.ndarray:
        gain = (1.0 + 0.1 * np.sin(2 * np.pi * 100 * t + 0.3)) * (1.0 - 0.3 * np.sin(np.pi * min(t / 4.0, 1.0)))
        return np.clip(img.astype(np.float32) * gain + 10 * (gain - 1), 0, 255).astype(np.uint8)

    lit = _rewrite(src, tmp_path / "lit.mkv", light)
    a = _lib(lit, regions_of(src))
    assert _change(a, clean) <= 0.05
    assert any("brightness changed" in n for n in a.notes), a.notes
    # Light that changes is not noise: the noise is read on the brightness-matched pair
    # (read on the raw pair, this flicker said "σ ≈ 5").
    assert not any(n.startswith("noisy picture") or n.startswith("motion blur") for n in a.notes), a.notes
    raw = _lib(lit, regions_of(src), normalise=False)
    # The flow alone reads flicker as motion, beyond the target (0.074 here with the crops
    # preset's refinement, 0.1 and more with whole-frame 'fine').
    assert _change(raw, clean) > 0.05


def test_a_noisy_picture_is_reported_and_the_noisy_preset_measures_it_closer(head, clean, tmp_path):
    """Sensor noise σ 8 (a new draw every frame) is said with its size, and the note names
    --preset noisy, whose table comes closer to the truth (here 0.28 → 0.21; on the bench's
    640x480 head 0.095 → 0.037). The clean head gets no such note."""
    show, video, _ = head
    src = video()

    def noisy(k: int, t: float, img: np.ndarray) -> np.ndarray:
        g = np.random.default_rng(k).normal(0.0, 8.0, img.shape[:2])[:, :, None]
        return np.clip(img.astype(np.float32) + g, 0, 255).astype(np.uint8)

    grainy = _rewrite(src, tmp_path / "noisy.mkv", noisy)
    a = _lib(grainy, regions_of(src))
    said = [n for n in a.notes if n.startswith("noisy picture")]
    assert len(said) == 1, a.notes
    sigma = float(said[0].split("σ ≈ ")[1].split()[0])
    assert 6.0 <= sigma <= 9.0, said
    assert "--preset noisy" in said[0]
    assert not any(n.startswith("motion blur") for n in a.notes), a.notes
    assert not any(n.startswith("noisy picture") for n in clean.get("notes", [])), clean.get("notes")

    info = open_video(src)
    truth = _truth_vy(show, regions_of(src), info.size, info.frame_count)
    b = _lib(grainy, regions_of(src), preset="noisy")
    assert b.preset == "noisy"
    assert not any("--preset noisy" in n for n in b.notes), b.notes  # it is what it was asked for
    err_auto = float(np.nanmax(np.abs(a.tables["vy"] - truth)))
    err_noisy = float(np.nanmax(np.abs(b.tables["vy"] - truth)))
    assert not np.isnan(b.tables["vy"]).any()
    assert err_noisy <= err_auto - 0.03, (err_auto, err_noisy)


@pytest.mark.slow  # draws the head at 640x480, 60 fps (35 s)
def test_motion_blur_is_reported(head, clean, tmp_path):
    """A long exposure (each frame the mean of three 60 fps instants, as the variants bench's
    blur) softens the mouth along its motion the faster it moves: the report says so (here
    r = −0.68; the same head sharp −0.14). The clean head, its noisy and flickering copies
    (above) get no such note."""
    _, video, _ = head
    src = video("60", "640x480")  # (at 320x240 the mouth moves 0.4 px a frame: too little to smear)
    blurred = tmp_path / "blur.mkv"
    ffmpeg("-i", str(src), "-vf", "tmix=frames=3,select='mod(n\\,2)',setpts=N/30/TB", "-r", "30", "-c:v", "ffv1",
           str(blurred))
    a = _lib(blurred, regions_of(src))
    said = [n for n in a.notes if n.startswith("motion blur")]
    assert len(said) == 1 and "region M's" in said[0], a.notes
    r = float(said[0].split("(r = ")[1].split(",")[0])
    assert r <= -0.4
    assert not any(n.startswith("motion blur") for n in clean.get("notes", [])), clean.get("notes")
    sharp = _lib(video("30", "640x480"), regions_of(src))
    assert not any(n.startswith("motion blur") for n in sharp.notes), sharp.notes


def _truth_vy(show: Path, regions: Path, size: tuple[int, int], n: int, fps: float = 30.0, gain: float = 1.0) -> np.ndarray:
    """The true vy table from the simulator's displacement fields (mean over each box)."""
    from animatronic.analysis.correlate import correlation_matrix

    return correlation_matrix(_true_dy(show, regions, size, n, fps, gain))


def _true_dy(show: Path, regions: Path, size: tuple[int, int], n: int, fps: float = 30.0, gain: float = 1.0) -> np.ndarray:
    """Each region's true vertical motion between frames (px), shape (n − 1, regions)."""
    from animatronic.analysis.regions import load_regions
    from animatronic.pipeline import render_show
    from animatronic.show import load_show
    from animatronic.simulate import HeadView, pose_at

    s, rig = load_show(show)
    frames = render_show(s, rig).frames
    view = HeadView(*size, gain=gain)
    reg = load_regions(regions)
    dy = np.zeros((n, len(reg.regions)))
    for k, row in enumerate(pose_at(frames, np.arange(n) / fps - DELAY_MS / 1000)):
        _, d = view.displacement(dict(zip(frames.strings, row)))
        full = np.zeros((size[1], size[0]), np.float32)
        full[view._y0:view._y0 + d.shape[0], view._x0:view._x0 + d.shape[1]] = d
        for j, r in enumerate(reg.regions):
            dy[k, j] = full[r.box.y:r.box.y + r.box.h, r.box.x:r.box.x + r.box.w].mean()
    return np.diff(dy, axis=0)


def test_zooming_panning_camera_is_taken_out(head, clean, tmp_path):
    """A slow 6 % zoom about a drifting centre and a pan: a similarity on the background."""
    show, video, _ = head
    src = video()
    truth = _truth_vy(show, regions_of(src), (320, 240), 181)

    def camera(k: int, t: float, img: np.ndarray) -> np.ndarray:
        h, w = img.shape[:2]
        s = 1.0 + 0.06 * 0.5 * (1 - np.cos(2 * np.pi * t / 6.0))
        m = cv2.getRotationMatrix2D((w / 2 + 6 * np.sin(t), h / 2), 0.0, s)
        m[0, 2] += 8 * np.sin(2 * np.pi * t / 5.0)
        m[1, 2] += 4 * np.sin(2 * np.pi * t / 3.0)
        return cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)

    moved = _rewrite(src, tmp_path / "zoom.mkv", camera)
    # The still camera's table: the module's analysis of the clean video (its report).
    err = {"clean": float(np.nanmax(np.abs(np.array(clean["correlation"]["vy"], float) - truth)))}
    for name, kw in (("similarity", {}), ("translation", {"camera": "translation"}), ("kept", {"remove_camera": False})):
        a = _lib(moved, regions_of(src), **kw)
        err[name] = float(np.nanmax(np.abs(a.tables["vy"] - truth)))
    print(err)
    assert err["similarity"] <= err["clean"] + 0.05, err
    assert err["similarity"] < err["translation"] and err["kept"] > 0.3, err


def test_a_fast_mouth_in_a_small_box_is_not_read_short(head, tmp_path, monkeypatch):
    """A 9:16 portrait head with the motion doubled: the mouth's box is 41x20 px and moves up
    to 4 px a frame; its crop (89 px long) is widened to 91 px once it moves fast, which
    gives DIS a coarser pyramid level (:data:`~animatronic.analysis.flow.FAST_CROP_PX`)."""
    from animatronic.analysis import flow

    show, _, _ = head
    video = tmp_path / "portrait.mkv"
    assert main(["simulate", str(show), "-o", str(video), "--size", "270x480", "--gain", "2",
                 "--delay-ms", f"{DELAY_MS:g}", "-q"]) == 0
    true = _true_dy(show, regions_of(video), (270, 480), 181, gain=2.0)[:, 4]
    assert np.abs(true).max() > 3.0  # the mouth moves fast

    truth = _truth_vy(show, regions_of(video), (270, 480), 181, gain=2.0)

    def mouth(a) -> tuple[float, float, float]:
        """The mouth's gain and residual (px) against the truth, and the table's error."""
        measured = a.signals.vy[:, 4] / a.signals.fps
        n = min(len(measured), len(true))
        return (float(np.polyfit(true[:n], measured[:n], 1)[0]), float(np.std(measured[:n] - true[:n])),
                float(np.nanmax(np.abs(a.tables["vy"] - truth))))

    a = _lib(video, regions_of(video))
    assert a.preset == "crops"
    gain, resid, err = mouth(a)
    monkeypatch.setattr(flow, "FAST_CROP_PX", np.inf)  # never widened: as before
    short_gain, short_resid, short_err = mouth(_lib(video, regions_of(video)))
    # Measured: gain 0.88, residual 0.30 px, table 0.072; never widened 0.62, 0.75 px, 0.105.
    assert gain >= 0.83 and short_gain < 0.75, (gain, short_gain)
    assert resid < 0.5 * short_resid, (resid, short_resid)
    assert err < short_err - 0.02, (err, short_err)


def test_a_flat_background_is_reported(head, tmp_path):
    _, video, _ = head
    src = video()
    from animatronic.analysis.regions import load_regions

    bg = load_regions(regions_of(src)).background
    assert bg is not None

    def flat(k: int, t: float, img: np.ndarray) -> np.ndarray:
        img = img.copy()
        img[bg.y:bg.y + bg.h, bg.x:bg.x + bg.w] = 128
        return img

    rep = analyse(_rewrite(src, tmp_path / "flat.mkv", flat), regions_of(src), None, tmp_path / "o")
    assert any("too uniform" in n for n in rep["notes"]), rep.get("notes")


def _feature_at(c: np.ndarray, field, first) -> np.ndarray:
    """Where the point seen at ``c`` in the first frame is seen in a frame with ``field``.

    The simulator's frame shows the rest picture at p − D(p); the rest point q = c − D₀(c)
    is seen where p = q + D(p) (solved by fixed-point iteration; D is smooth).
    """
    def at(d, p):
        return np.array([cv2.getRectSubPix(d[i], (1, 1), (float(p[0]), float(p[1])))[0, 0] for i in (0, 1)])

    q = c - at(first, c)
    p = q.copy()
    for _ in range(20):
        p = q + at(field, p)
    return p


def test_tracked_regions_follow_their_feature(head, tmp_path):
    """Motion exaggerated 3× (turns and nods of up to ~25 px, more than the boxes' 18 px):
    tracked boxes stay on their feature."""
    from animatronic.pipeline import render_show
    from animatronic.show import load_show
    from animatronic.simulate import HeadView, pose_at

    show, _, folder = head
    big = tmp_path / "big.mkv"
    assert main(["simulate", str(show), "-o", str(big), "--size", "320x240", "--gain", "3",
                 "--delay-ms", f"{DELAY_MS:g}", "-q"]) == 0
    a = _lib(big, regions_of(big), track=True)
    off = a.signals.box_offsets
    assert off is not None and off.shape == (a.signals.frames, 6, 2)
    # Where the simulator moved the feature under each box's centre since frame 0.
    s, rig = load_show(show)
    frames = render_show(s, rig).frames
    view = HeadView(320, 240, gain=3)
    poses = pose_at(frames, np.arange(a.signals.frames) / 30 - DELAY_MS / 1000)
    fields = [view.displacement(dict(zip(frames.strings, p))) for p in poses]
    for j, r in enumerate(a.regions.regions):
        c = np.array([r.box.x + (r.box.w - 1) / 2 - view._x0, r.box.y + (r.box.h - 1) / 2 - view._y0])
        true = np.array([_feature_at(c, d, fields[0]) for d in fields]) - c
        err, fixed = np.hypot(*(off[:, j] - true).T), np.hypot(*true.T)
        assert fixed.max() > 10, r.name  # the feature really moved, by half a box or more
        # The forehead and chin deform as they move (brow, open mouth): a box follows the
        # median of its patch, within ~2 px of the point at its centre (5.6 at worst here).
        assert np.median(err) < 0.3 * np.median(fixed) and err.max() < 0.5 * fixed.max(), \
            (r.name, np.median(err), err.max(), np.median(fixed), fixed.max())
    assert max(a.signals.travel.values()) > 4
    assert any("regions tracked" in n for n in a.notes)
    rep = analyse(big, regions_of(big), None, tmp_path / "o", "--track-regions", "--track-every", "10")
    assert set(rep["region_travel_px"]) == {"F", "LE", "RE", "N", "M", "C"}


def test_a_60_fps_video_that_repeats_every_frame_is_measured_at_its_own_rate(head, clean, tmp_path):
    """A 30 fps camera in a 60 fps file (phones in low light): every frame shown twice.

    Without dropping the repeats the motion sits on every other pair, half a 60 fps frame
    late on average (lag ≈ 108 ms before); dropped, the lag is the clean video's.
    """
    show, video, _ = head
    src = video()
    dup = tmp_path / "dup60.mkv"
    ffmpeg("-i", str(src), "-vf", "fps=60", "-frames:v", "361", "-c:v", "ffv1", str(dup))
    assert open_video(dup).fps == pytest.approx(60.0)
    rep = analyse(dup, regions_of(src), show, tmp_path / "o")
    assert any("repeat the one before" in n and "(30 fps)" in n for n in rep["notes"]), rep["notes"]
    assert abs(rep["lag_ms"]["M"] - DELAY_MS) < 1000 / 60 / 2, rep["lag"]
    assert table_change(rep, clean) <= 0.05
    # A real 60 fps video (no repeats) keeps all its frames.
    real = analyse(video("60"), regions_of(video("60")), show, tmp_path / "real")
    assert not any("repeat the one before" in n for n in real.get("notes", []))
    assert real["frames"] == 361


def _bare_table(video: Path, regions: Path) -> np.ndarray:
    """The vy table of a bare loop on the frames as they are: OpenCV's DIS ULTRAFAST on the
    whole frame, the median per box (bench/video.py's reference)."""
    from animatronic.analysis.correlate import correlation_matrix
    from animatronic.analysis.regions import load_regions

    info = open_video(video)
    boxes = [r.box for r in load_regions(regions).fit_to(info.width, info.height)[0].regions]
    dis = cv2.DISOpticalFlow.create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)
    cap = cv2.VideoCapture(str(video))
    rows, prev = [], None
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        cur = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        if prev is not None:
            f = dis.calc(prev, cur, None)
            rows.append([float(np.median(f[b.y:b.y + b.h, b.x:b.x + b.w, 1])) for b in boxes])
        prev = cur
    cap.release()
    return correlation_matrix(np.array(rows))


def _woven(src: Path, out: Path, more: str = "") -> Path:
    """``src`` (60 fps) as 30i, top field first, lossless; the container says so."""
    if shutil.which("ffprobe") is None:
        pytest.skip("needs ffprobe (Debian package ffmpeg) to read the field order")
    ffmpeg("-i", str(src), "-vf", "tinterlace=mode=interleave_top,setfield=tff" + more, "-c:v", "ffv1",
           "-field_order", "tt", str(out))
    return out


def test_an_interlaced_video_is_measured_on_its_two_fields_blended(head, clean, tmp_path):
    """30i from a 60 fps head: each frame weaves two instants 1/60 s apart, which moved the
    lag by a quarter of a frame (94.5 ms for 100). The container says "top first"; the
    analysis blends each frame's two fields and times the picture at their mean instant.
    The first field alone (line-doubled) had half the vertical detail: its table was
    further from the clean video's than a bare loop on the woven frames."""
    show, video, _ = head
    src = video("60")
    inter = _woven(src, tmp_path / "30i.mkv")
    rep = analyse(inter, regions_of(src), show, tmp_path / "o")
    assert any("interlaced video (top field first" in n for n in rep["notes"]), rep["notes"]
    woven = analyse(inter, regions_of(src), show, tmp_path / "w", "--no-deinterlace")
    assert not any("interlaced" in n for n in woven.get("notes", []))
    ref = np.array(clean["correlation"]["vy"], float)
    bare = float(np.nanmax(np.abs(_bare_table(inter, regions_of(src)) - ref)))
    assert abs(rep["lag_ms"]["M"] - DELAY_MS) < 1000 / 30 / 4, rep["lag"]
    # Woven, the lag moves by about a quarter of a frame: the test can fail.
    assert abs(woven["lag_ms"]["M"] - DELAY_MS) > abs(rep["lag_ms"]["M"] - DELAY_MS)
    # Blended: 0.020 from the clean video's table, woven 0.026, the bare loop 0.26; the
    # first field alone, line-doubled, was 0.14.
    assert table_change(rep, clean) <= min(bare, table_change(woven, clean), 0.05)


def test_a_field_order_known_late_reads_the_video_again(head, tmp_path, monkeypatch):
    """ffprobe runs beside the frame loop (its start-up is a tenth of a 10 s clip's analysis):
    when it says "interlaced" after frames were read as progressive, the loop starts again
    blending the fields, and measures what it measures when the order is known at once."""
    import threading

    import animatronic.analysis.flow as flow
    from animatronic.analysis.regions import load_regions

    _, video, _ = head
    src = video("60")
    inter = _woven(src, tmp_path / "30i.mkv", ",trim=end=3")
    info = open_video(inter)
    reg, _ = load_regions(regions_of(src)).fit_to(info.width, info.height)
    real, stream = flow.field_order, flow.iter_timed_frames
    read: list[int] = []
    loops: list[int] = []
    six = threading.Event()

    def on_frame(i: int) -> None:
        read.append(i)
        if i >= 5:
            six.set()

    def late(path):
        six.wait(30)  # answers once six frames were read unblended
        return real(path)

    def counted(*args, **kw):
        loops.append(1)
        return stream(*args, **kw)

    monkeypatch.setattr(flow, "field_order", late)
    monkeypatch.setattr(flow, "iter_timed_frames", counted)
    again = flow.measure_motion(info, reg, preset="ultrafast", on_frame=on_frame)
    assert len(loops) == 2  # read twice from the start...
    assert read == list(range(info.frame_count)), read[:12]  # ...and each frame reported once
    monkeypatch.setattr(flow, "field_order", lambda path: "top")
    known = flow.measure_motion(info, reg, preset="ultrafast")
    assert [n for n in again.notes if "interlaced" in n] == [n for n in known.notes if "interlaced" in n] != []
    for name in ("vx", "vy", "times"):
        np.testing.assert_array_equal(getattr(again, name), getattr(known, name), err_msg=name)
