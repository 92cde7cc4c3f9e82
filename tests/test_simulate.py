"""The synthetic head video: frames, regions, motion where the strings say, delay, audio."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
import soundfile as sf

from animatronic.analysis.analyse import analyse
from animatronic.analysis.regions import load_regions
from animatronic.analysis.video import find_ffmpeg, iter_frames, open_video
from animatronic.cli import main


def _show(write_show, tracks: str, duration: float = 2.0, extra: str = "", name: str = "s.show"):
    return write_show(f'format = "animatronic-show/1"\nrig = "head"\nduration = {duration}\n{extra}\n{tracks}', name)


def _track(control: str, keys: str) -> str:
    return f'[[tracks]]\nname = "{control}"\ncontrol = "{control}"\nkeys = {keys}\n'


WOBBLE = '[[0.0, 0.0, "smooth"], [0.5, 0.9, "smooth"], [1.0, 0.1, "smooth"], [1.5, 0.8, "smooth"], [2.0, 0.0, "smooth"]]'
SWING = '[[0.0, 0.0, "smooth"], [0.5, 0.7, "smooth"], [1.0, -0.6, "smooth"], [1.5, 0.5, "smooth"], [2.0, 0.0, "smooth"]]'


def _simulate(show, tmp_path, *extra: str, name: str = "v.mkv"):
    out = tmp_path / name
    assert main(["simulate", str(show), "-o", str(out), "--size", "320x240", "-q", *extra]) == 0
    return out


def _motion(video) -> dict[str, np.ndarray]:
    info = open_video(video)
    regions, _ = load_regions(video.with_name(video.stem + ".regions.toml")).fit_to(info.width, info.height)
    a = analyse(info, regions)
    return {n: (a.signals.vx[:, j].std(), a.signals.vy[:, j].std()) for j, n in enumerate(a.signals.names)}


def test_frames_size_and_regions_file(write_show, tmp_path):
    video = _simulate(_show(write_show, _track("jaw", WOBBLE)), tmp_path, "--fps", "25")
    info = open_video(video)
    assert (info.width, info.height, info.fps, info.frame_count) == (320, 240, 25.0, 51)
    regions = load_regions(tmp_path / "v.regions.toml")
    assert regions.names == ["F", "LE", "RE", "N", "M", "C"]
    assert {r.name: r.string for r in regions.regions} == {"F": "b", "LE": "c", "RE": "d", "N": None, "M": "e", "C": None}
    assert regions.size == (320, 240) and regions.background is not None
    regions.fit_to(320, 240)  # every box inside the frame


@pytest.mark.parametrize(
    ("control", "keys", "moves", "still", "axis"),
    [
        ("jaw", WOBBLE, "M", "F", 1),    # string e: the chin drops, the forehead stays
        ("brow", WOBBLE, "F", "M", 1),   # a+b: the forehead comes down, the mouth stays
        ("turn", SWING, "N", None, 0),   # f+i / g+h: the whole face slides sideways
    ],
)
def test_each_gesture_moves_its_part_of_the_face(write_show, tmp_path, control, keys, moves, still, axis):
    m = _motion(_simulate(_show(write_show, _track(control, keys)), tmp_path))
    assert m[moves][axis] > 2.0  # px/s: a few pixels in half a second at 320x240
    if still:
        assert m[moves][axis] > 4 * m[still][axis]
    assert m[moves][axis] > 4 * m[moves][1 - axis]


def test_tilt_moves_the_eyes_in_opposite_directions(write_show, tmp_path):
    video = _simulate(_show(write_show, _track("tilt", SWING)), tmp_path)
    info = open_video(video)
    regions, _ = load_regions(tmp_path / "v.regions.toml").fit_to(320, 240)
    a = analyse(info, regions)
    names = a.signals.names
    le, re = names.index("LE"), names.index("RE")
    assert a.tables["vy"][le, re] < -0.5  # one side goes down as the other comes up
    assert a.tables["vx"][le, re] > 0.9   # while the top of the head swings sideways


def test_delay_shifts_the_motion_by_whole_frames(write_show, tmp_path):
    show = _show(write_show, _track("jaw", WOBBLE) + _track("nod", SWING))
    base = [f for _, f in iter_frames(open_video(_simulate(show, tmp_path, name="a.mkv")))]
    late = [f for _, f in iter_frames(open_video(_simulate(show, tmp_path, "--delay-ms", "100", name="b.mkv")))]
    assert len(base) == len(late) == 61
    # 100 ms at 30 fps is 3 frames: frame k of the late video is frame k − 3 of the other.
    for k in (3, 20, 45, 60):
        assert np.abs(late[k].astype(int) - base[k - 3].astype(int)).mean() < 0.5
    assert np.abs(late[20].astype(int) - base[20].astype(int)).mean() > 1.0
    assert np.abs(late[2].astype(int) - base[0].astype(int)).mean() < 0.5  # the rest pose before


def test_shake_moves_the_whole_picture(write_show, tmp_path):
    video = _simulate(_show(write_show, _track("jaw", WOBBLE)), tmp_path, "--shake", "1.0")
    regions, _ = load_regions(tmp_path / "v.regions.toml").fit_to(320, 240)
    a = analyse(open_video(video), regions)
    assert a.signals.camera[:, 0].std() > 20  # ~1.4 px per frame between two jittered frames


def _tone(path, seconds: float = 2.0) -> None:
    sr = 16000
    t = np.arange(int(sr * seconds)) / sr
    sf.write(path, 0.3 * np.sin(2 * np.pi * 220 * t), sr)


@pytest.mark.skipif(find_ffmpeg() is None, reason="no ffmpeg program (imageio-ffmpeg not installed)")
def test_audio_is_muxed(write_show, tmp_path):
    _tone(tmp_path / "voice.wav")
    show = _show(write_show, _track("jaw", WOBBLE), extra='[audio]\npath = "voice.wav"\n')
    out = _simulate(show, tmp_path, "--audio", name="talk.mp4")
    probe = subprocess.run([find_ffmpeg(), "-hide_banner", "-i", str(out)], capture_output=True, text=True)
    assert "Audio: aac" in probe.stderr and "Video: mpeg4" in probe.stderr
    assert open_video(out).frame_count == 61
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary files left behind


def test_audio_without_ffmpeg_writes_a_silent_video(write_show, tmp_path, monkeypatch, capsys):
    import animatronic.analysis.video as video

    monkeypatch.setattr(video, "find_ffmpeg", lambda: None)
    _tone(tmp_path / "voice.wav")
    show = _show(write_show, _track("jaw", WOBBLE), extra='[audio]\npath = "voice.wav"\n')
    out = _simulate(show, tmp_path, "--audio", name="silent.mp4")
    assert "no ffmpeg program found" in capsys.readouterr().err
    assert open_video(out).frame_count == 61


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--audio"], "the show has no audio file"),
        (["-o", "x.webm"], "cannot write '.webm' videos"),
    ],
)
def test_bad_simulate_input(write_show, tmp_path, capsys, args, expect):
    show = _show(write_show, _track("jaw", WOBBLE))
    argv = ["simulate", str(show), "-o", str(tmp_path / "v.mp4"), *args]
    if "-o" in args:
        argv = ["simulate", str(show), *[str(tmp_path / a) if a.endswith(".webm") else a for a in args]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err
    assert not (tmp_path / "v.mp4").exists()


def test_simulate_refuses_a_rig_it_cannot_draw(write_show, tmp_path, capsys):
    import shutil

    from conftest import SHOWS

    shutil.copy(SHOWS / "bunny.rig", tmp_path / "bunny.rig")
    show = write_show('format = "animatronic-show/1"\nrig = "bunny.rig"\nduration = 1.0\n'
                      '[[tracks]]\nname = "a"\nstring = "a"\nkeys = [[0, 0, "linear"], [1, 2, "linear"]]\n')
    assert main(["simulate", str(show), "-o", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr().err
    assert "simulate draws the head rig" in err and "Traceback" not in err
    assert not (tmp_path / "v.mp4").exists()


@pytest.mark.parametrize("size", ["640", "63x480", "641x480"])
def test_bad_size_is_a_usage_error(write_show, tmp_path, size):
    show = _show(write_show, _track("jaw", WOBBLE))
    assert main(["simulate", str(show), "-o", str(tmp_path / "v.mp4"), "--size", size]) == 2


def test_a_huge_video_is_refused_before_any_work(write_show, tmp_path, capsys):
    """Pixels × frames has a limit (limits.MAX_VIDEO_PIXEL_FRAMES): an hour of 1080p was
    accepted and would have drawn for days."""
    import time

    show = _show(write_show, _track("jaw", WOBBLE), duration=3600.0)
    t0 = time.monotonic()
    assert main(["simulate", str(show), "-o", str(tmp_path / "v.mkv"), "--size", "1920x1080"]) == 2
    err = capsys.readouterr().err
    assert "108001 frames of 1920x1080 is 2.24e+11 pixels, more than the limit of 3.32e+10" in err
    assert "the show may last 9 min: lower --size or --fps" in err and err.count("\n") == 1
    assert time.monotonic() - t0 < 5  # nothing rendered
    assert list(tmp_path.glob("v*")) == [] and list(tmp_path.glob(".v*")) == []
    # The default size and rate for an hour is within it; 8K frames are not (3.4 GB of memory).
    show = _show(write_show, _track("jaw", WOBBLE), duration=3600.0, name="h.show")
    assert main(["simulate", str(show), "-o", str(tmp_path / "v.mkv"), "--fps", "30.01"]) == 2
    assert "at --size 640x480 --fps 30.01 the show may last 60 min" in capsys.readouterr().err
    assert main(["simulate", str(show), "-o", str(tmp_path / "v.mkv"), "--size", "7680x4320"]) == 2
    assert "outside 64x64 .. 3840x2160" in capsys.readouterr().err


@pytest.fixture
def small_disk(tmp_path):
    """A real 12 MB file system (tmpfs; needs root to mount)."""
    d = tmp_path / "disk"
    d.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=12m", "tmpfs", str(d)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (not root)")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)])


def test_a_video_that_cannot_fit_is_refused_before_any_work(write_show, small_disk, capsys):
    show = _show(write_show, _track("jaw", WOBBLE), duration=60.0)
    assert main(["simulate", str(show), "-o", str(small_disk / "v.mkv"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "v.mkv: this video needs about 442.6 MB;" in err and "has 12.6 MB free" in err
    assert list(small_disk.iterdir()) == []


def test_a_disk_that_fills_while_writing_leaves_no_video(small_disk):
    """OpenCV does not report a failed write: a full disk gave a truncated video, renamed
    into place as if whole. The writer watches the free space."""
    from animatronic.analysis.video import video_writer
    from animatronic.errors import UserError

    rng = np.random.default_rng(0)
    with pytest.raises(UserError, match=r"the disk is full \(.* left in .*\) after \d+ frames; the video was not written"):
        with video_writer(small_disk / "noise.mkv", fps=30, size=(640, 480)) as w:
            for _ in range(200):  # noise does not compress: ~0.9 MB a frame
                w.write(rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
    assert list(small_disk.iterdir()) == []


FRAME = 1000 / 30  # ms: the lag is measured to within a frame (a 2 s show is short)
JAW = '[[0.0, 0.0, "smooth"], [0.25, 0.9, "smooth"], [0.45, 0.1, "smooth"], [0.9, 0.7, "smooth"], [1.1, 0.0, "smooth"], [1.6, 1.0, "smooth"], [2.0, 0.0, "smooth"]]'
BROW = '[[0.0, 0.0, "smooth"], [0.3, 0.8, "smooth"], [0.6, 0.2, "smooth"], [1.3, 0.9, "smooth"], [2.0, 0.0, "smooth"]]'


def _lags(video, show, tmp_path) -> dict[str, float]:
    import json

    out = tmp_path / (video.stem + "_rep")
    assert main(["analyse", str(video), "--regions", str(video.with_name(video.stem + ".regions.toml")),
                 "--show", str(show), "-o", str(out), "--no-plots", "-q"]) == 0
    return json.loads((out / "report.json").read_text())["lag_ms"]


def test_a_delay_per_string(write_show, tmp_path):
    # jaw moves e (mouth M), brow moves a+b (forehead F): each trails by its own delay
    show = _show(write_show, _track("jaw", JAW) + _track("brow", BROW), duration=2.0)
    lags = _lags(_simulate(show, tmp_path, "--delay-ms", "e=150,b=80,a=80", name="d.mkv"), show, tmp_path)
    assert abs(lags["M"] - 150) < FRAME and abs(lags["F"] - 80) < FRAME
    # a default for the rest, then strings
    lags = _lags(_simulate(show, tmp_path, "--delay-ms", "50,e=150", name="d2.mkv"), show, tmp_path)
    assert abs(lags["M"] - 150) < FRAME and abs(lags["F"] - 50) < FRAME


def test_the_simulated_robot_gets_the_leads_play_sends(write_show, tmp_path):
    # bus lead 40 ms and e's own lead 60 ms against a 130 ms delay: the mouth trails by 30,
    # the forehead (no lead of its own) by 90
    show = _show(write_show, _track("jaw", JAW) + _track("brow", BROW),
                 extra="[bus]\nlead_ms = 40.0\n[channels.e]\nid = 5\nlead_ms = 60.0\n")
    lags = _lags(_simulate(show, tmp_path, "--delay-ms", "130", name="l.mkv"), show, tmp_path)
    assert abs(lags["M"] - 30) < FRAME and abs(lags["F"] - 90) < FRAME


@pytest.mark.parametrize(("value", "expect"), [
    ("x=5", "'x' is not a string of the head rig"),
    ("e=5,e=6", "string 'e' is given twice"),
    ("e=5,100", "a delay for all strings comes first"),
    ("e=nan", "e: expected"),
    ("e=1e12", "e: expected"),
])
def test_bad_delays_are_one_line(write_show, tmp_path, capsys, value, expect):
    show = _show(write_show, _track("jaw", WOBBLE))
    assert main(["simulate", str(show), "-o", str(tmp_path / "v.mkv"), "--delay-ms", value]) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "v.mkv").exists()


def test_folded_slices_carry_the_jaw_to_the_forehead(write_show, tmp_path):
    show = _show(write_show, _track("jaw", JAW))
    drawn = _motion(_simulate(show, tmp_path, name="drawn.mkv"))
    folded = _motion(_simulate(show, tmp_path, "--folded", name="folded.mkv"))
    # drawn: the chin moves and the forehead stays; folded: the pull spreads up the stack
    assert drawn["F"][1] < 0.05 * drawn["M"][1]
    assert folded["F"][1] > 0.1 * folded["M"][1]  # 0.18 here
    assert folded["M"][1] > 2.0  # the chin still moves (px/s)


def test_folded_ears_squash_their_side(write_show, tmp_path):
    show = _show(write_show, _track("tilt", SWING))
    drawn = _motion(_simulate(show, tmp_path, name="drawn.mkv"))
    folded = _motion(_simulate(show, tmp_path, "--folded", name="folded.mkv"))
    assert folded["LE"][1] == pytest.approx(2.4 * drawn["LE"][1], rel=0.15)
