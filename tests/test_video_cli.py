"""The video commands end to end: outputs, and bad input (one clear line, exit 2, nothing written)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from animatronic.analysis.video import video_writer
from animatronic.cli import main


@pytest.fixture(scope="module")
def preview(tmp_path_factory):
    """A 3 s simulation (320x240, 30 fps) of a seeded show, with its regions and show."""
    root = tmp_path_factory.mktemp("preview")
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0, 3.0, 16))
    t[0], t[-1] = 0.0, 3.0
    keys = ", ".join(f'[{a:.3f}, {b:.3f}, "smooth"]' for a, b in zip(t, rng.uniform(0, 1, 16)))
    show = root / "p.show"
    show.write_text(
        'format = "animatronic-show/1"\nrig = "head"\nduration = 3.0\n'
        f'[[tracks]]\nname = "jaw"\ncontrol = "jaw"\nkeys = [{keys}]\n'
        '[[tracks]]\nname = "nod"\ncontrol = "nod"\nkeys = [[0.0, 0.0, "smooth"], [1.5, 0.6, "smooth"], [3.0, -0.3, "smooth"]]\n'
    )
    video = root / "p.mp4"
    assert main(["simulate", str(show), "-o", str(video), "--size", "320x240", "-q"]) == 0
    return show, video, root / "p.regions.toml"


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err


def test_analyse_writes_every_output(preview, tmp_path, capsys):
    show, video, regions = preview
    out = tmp_path / "report"
    assert main(["analyse", str(video), "--regions", str(regions), "--show", str(show), "-o", str(out),
                 "--window", "0:1.5", "--component", "magnitude"]) == 0
    printed = capsys.readouterr().out
    assert "Correlation of magnitude (total: 91 frames)" in printed
    assert "(b) 0–1.5 s" in printed and "Lag of the motion behind the show" in printed
    names = ["F", "LE", "RE", "N", "M", "C"]
    with open(out / "correlation.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["", *names] and [r[0] for r in rows[1:]] == names
    table = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
    assert np.allclose(np.diag(table), 1.0) and np.allclose(table, table.T)
    rep = json.loads((out / "report.json").read_text())
    assert set(rep["correlation"]) == {"vy", "vx", "magnitude"}
    assert np.allclose(np.array(rep["correlation"]["magnitude"]), table, atol=1e-4)
    assert rep["frames"] == 91 and rep["fps"] == 30.0 and list(rep["regions"]) == names
    assert rep["regions"]["M"] == {"box": rep["regions"]["M"]["box"], "string": "e", "label": "mouth"}
    assert set(rep["lag_ms"]) == {"F", "LE", "RE", "M"}
    assert len(rep["windows"]) == 1 and rep["windows"][0]["frames"] == 46
    with open(out / "signals.csv", newline="") as fh:
        sig = list(csv.reader(fh))
    assert sig[0][:3] == ["time_s", "F_vx", "F_vy"] and "pull_e_mm" in sig[0] and len(sig) == 1 + 90
    for png in ("correlation.png", "signals.png"):
        img = cv2.imread(str(out / png))
        assert img is not None and img.shape[0] > 200 and img.shape[1] > 300


def test_analyse_start_end_restricts_the_span(preview, tmp_path):
    show, video, regions = preview
    out = tmp_path / "o"
    assert main(["analyse", str(video), "--regions", str(regions), "-o", str(out), "--start", "1", "--end", "2",
                 "-q", "--no-plots"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["frames"] == 31 and rep["start"] == 1.0 and rep["end"] == 2.0
    assert "lag_ms" not in rep


def test_regions_command_draws_grid_and_boxes(preview, tmp_path, capsys):
    _, video, regions = preview
    png = tmp_path / "frame.png"
    assert main(["regions", str(video), "--frame", "10", "--regions", str(regions), "-o", str(png)]) == 0
    img = cv2.imread(str(png))
    assert img.shape == (240, 320, 3)
    plain = tmp_path / "plain.png"
    assert main(["regions", str(video), "--frame", "10", "-o", str(plain)]) == 0
    # The boxes are drawn: the two pictures differ where the regions are.
    diff = np.abs(img.astype(int) - cv2.imread(str(plain)).astype(int)).sum(axis=2)
    assert (diff > 60).sum() > 200
    assert "with 6 regions" in capsys.readouterr().err


def test_regions_scaled_to_another_frame_size(preview, tmp_path, capsys):
    show, video, regions = preview
    big = tmp_path / "big.mp4"
    assert main(["simulate", str(show), "-o", str(big), "--size", "640x480", "-q"]) == 0
    out = tmp_path / "o"
    # The 320x240 regions file on the 640x480 video: boxes are scaled, with a note.
    assert main(["analyse", str(big), "--regions", str(regions), "-o", str(out), "--no-plots"]) == 0
    assert "scaled to the video's 640x480" in capsys.readouterr().out
    rep = json.loads((out / "report.json").read_text())
    small = json.loads(json.dumps(__import__("tomllib").loads(regions.read_text())))
    assert rep["regions"]["M"]["box"][2] == 2 * small["regions"]["M"]["box"][2]


# -- bad input ------------------------------------------------------------------------------


def _regions_file(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "r.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("", "no [regions.NAME] tables"),
        ("[regions]\n", "no regions"),
        ("[regions.M]\nbox = [10, 10, 0, 5]\n", "regions.M.box[2]: 0 is not above the minimum 0"),
        ("[regions.M]\nbox = [10, 10, 5]\n", "expected [x, y, width, height]"),
        ("[regions.M]\nbox = [300, 200, 40, 60]\n", "regions.M.box: box [300, 200, 40, 60] reaches outside the 320x240 frame"),
        ("[regions.M]\nboxx = [1, 1, 4, 4]\n", "did you mean 'box'?"),
        ("[regions.M]\nbox = [1, 1, 4, 4]\ncomponent = \"vz\"\n", "unknown component 'vz'"),
        ("[background]\nbox = [0, 0, 400, 10]\n[regions.M]\nbox = [1, 1, 4, 4]\n", "background.box"),
        ("[regions.M\n", "not valid TOML"),
    ],
)
def test_bad_regions_file(preview, tmp_path, capsys, text, expect):
    _, video, _ = preview
    out = tmp_path / "o"
    assert main(["analyse", str(video), "--regions", str(_regions_file(tmp_path, text)), "-o", str(out)]) == 2
    err = _err(capsys)
    assert expect in err and "r.toml" in err
    assert not out.exists()


def test_missing_unreadable_and_empty_videos(preview, tmp_path, capsys):
    _, _, regions = preview
    cases = {}
    cases["missing.mp4"] = "video file not found"
    (tmp_path / "text.mp4").write_text("not a video at all")
    cases["text.mp4"] = "cannot open as a video"
    (tmp_path / "zero.mp4").write_bytes(b"")
    cases["zero.mp4"] = "empty (0 bytes)"
    with video_writer(tmp_path / "noframes.avi", fps=30, size=(320, 240)):
        pass  # a valid container with no frames
    cases["noframes.avi"] = "no frames"
    (tmp_path / "folder.mp4").mkdir()
    cases["folder.mp4"] = "is a folder"
    for name, expect in cases.items():
        out = tmp_path / f"out-{name}"
        assert main(["analyse", str(tmp_path / name), "--regions", str(regions), "-o", str(out)]) == 2, name
        err = _err(capsys)
        assert expect in err and name in err, err
        assert not out.exists()
        assert main(["regions", str(tmp_path / name), "-o", str(tmp_path / "f.png")]) == 2
        assert expect in _err(capsys)


def test_one_frame_video_cannot_give_flow(tmp_path, capsys):
    v = tmp_path / "one.avi"
    with video_writer(v, fps=30, size=(320, 240)) as w:
        w.write(np.zeros((240, 320, 3), np.uint8))
    r = _regions_file(tmp_path, "[regions.M]\nbox = [1, 1, 40, 40]\n")
    assert main(["analyse", str(v), "--regions", str(r), "-o", str(tmp_path / "o")]) == 2
    assert "need at least two frames" in _err(capsys)


def test_show_shorter_than_the_video(preview, tmp_path, write_show, capsys):
    _, video, regions = preview
    short = write_show('format = "animatronic-show/1"\nrig = "head"\nduration = 2.0\n'
                       '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0, 0, "linear"], [2, 1, "linear"]]\n')
    out = tmp_path / "o"
    assert main(["analyse", str(video), "--regions", str(regions), "--show", str(short), "-o", str(out)]) == 2
    err = _err(capsys)
    assert "the show lasts 2.00 s but the video runs to 3.00 s" in err and "t.show" in err
    assert not out.exists()
    # The covered part can be analysed.
    assert main(["analyse", str(video), "--regions", str(regions), "--show", str(short), "-o", str(out),
                 "--end", "2", "-q", "--no-plots"]) == 0


def test_string_not_in_the_rig(preview, tmp_path, capsys):
    show, video, _ = preview
    r = _regions_file(tmp_path, '[regions.M]\nbox = [100, 100, 40, 40]\nstring = "z"\n')
    assert main(["analyse", str(video), "--regions", str(r), "--show", str(show), "-o", str(tmp_path / "o")]) == 2
    assert "regions.M.string: string 'z' is not in the show's rig" in _err(capsys)


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--start", "5"], "--start 5 s is at or after the end of the video"),
        (["--start", "2", "--end", "1"], "--end 1 s must be after --start 2 s"),
        (["--window", "2.9:3.0", "--end", "1"], "outside the analysed span"),
    ],
)
def test_bad_spans(preview, tmp_path, capsys, args, expect):
    _, video, regions = preview
    assert main(["analyse", str(video), "--regions", str(regions), "-o", str(tmp_path / "o"), *args]) == 2
    assert expect in _err(capsys)


def test_output_folder_problems(preview, tmp_path, capsys):
    _, video, regions = preview
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["analyse", str(video), "--regions", str(regions), "-o", str(f)]) == 2
    assert "not a folder" in _err(capsys)
    assert main(["analyse", str(video), "--regions", str(regions), "-o", str(tmp_path / "no" / "such")]) == 2
    assert "does not exist" in _err(capsys)


def test_regions_frame_past_the_end(preview, tmp_path, capsys):
    _, video, _ = preview
    assert main(["regions", str(video), "--frame", "500", "-o", str(tmp_path / "f.png")]) == 2
    assert "there is no frame 500" in _err(capsys)
    assert not (tmp_path / "f.png").exists()


def test_scale_gives_nearly_the_same_answer(preview, tmp_path):
    show, video, regions = preview
    reps = {}
    for scale in ("1", "0.5"):
        out = tmp_path / f"s{scale}"
        assert main(["analyse", str(video), "--regions", str(regions), "--show", str(show), "-o", str(out),
                     "--scale", scale, "-q", "--no-plots"]) == 0
        reps[scale] = json.loads((out / "report.json").read_text())
    # Velocities stay in the video's pixels, so the mouth's signal and its lag agree.
    assert abs(reps["0.5"]["lag_ms"]["M"] - reps["1"]["lag_ms"]["M"]) < 10
    full, half = (np.array(reps[s]["correlation"]["vy"]) for s in ("1", "0.5"))
    m = reps["1"]["names"].index("M")
    # At half scale this clip's boxes are ~15 px, under the noise floor of the README's limits
    # (both scales are 0.14-0.26 from the simulator's truth here): a loose consistency check.
    assert np.abs(full[m] - half[m]).max() < 0.25
    assert "flow computed on frames scaled by 0.5" in reps["0.5"]["notes"]


@pytest.mark.parametrize("suffix", [".mkv", ".mp4", ".avi"])
def test_read_frame_seeks_to_the_exact_frame(preview, tmp_path, suffix):
    from animatronic.analysis.video import iter_frames, open_video, read_frame

    show, _, _ = preview
    video = tmp_path / f"v{suffix}"
    assert main(["simulate", str(show), "-o", str(video), "--size", "320x240", "-q"]) == 0
    info = open_video(video)
    frames = [f for _, f in iter_frames(info, grey=False)]
    for k in (0, 1, 29, 47, 90):
        assert np.array_equal(read_frame(info, k), frames[k]), k
