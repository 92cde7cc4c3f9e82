"""The CLI end to end: info, check, render, and bad input (one line, exit 2, nothing written)."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from animatronic.cli import main

ROOT = Path(__file__).resolve().parent.parent


def run(*argv: str) -> int:
    return main(list(argv))


def test_render_ticks_csv(simple_show: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out.csv"
    assert run("render", str(simple_show), "-o", str(out), "--units", "ticks") == 0
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["time_s", *"abcdefghi"]
    assert len(rows) == 1 + 201
    assert rows[1][0] == "0.00" and rows[-1][0] == "2.00"
    # jaw 0.5 at t = 0.5 s → chin 1.5 mm; channel e: zero 1000, direction −1, r = 10 mm.
    r = rows[1 + 50]
    assert r[0] == "0.50"
    assert int(r[5]) == round(1000 - 1.5 / (2 * math.pi * 10) * 4096)
    assert int(r[1]) == 2048  # default channel for a
    err = capsys.readouterr().err
    assert "201 frames × 9 strings at 100 Hz" in err


def test_render_mm_rate_and_span(simple_show: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.csv"
    assert run("render", str(simple_show), "-o", str(out), "--rate", "50", "--start", "0.5", "--end", "1.0", "-q") == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (26, 10)
    np.testing.assert_allclose(data[:, 0], np.arange(25, 51) / 50)
    np.testing.assert_allclose(data[:, 5], 3.0 * data[:, 0], atol=1e-4)


def test_render_to_stdout(simple_show: Path, capfd) -> None:
    assert run("render", str(simple_show), "-o", "-", "--end", "0.02", "-q") == 0
    out = capfd.readouterr().out
    assert out.splitlines()[0] == "time_s,a,b,c,d,e,f,g,h,i" and len(out.splitlines()) == 4


def test_check_and_info(simple_show: Path, capsys) -> None:
    assert run("check", str(simple_show)) == 0
    out = capsys.readouterr().out
    assert "ok — 2.00 s, 1 track, rig 'head' (9 strings), 0 warnings" in out
    assert run("info", str(simple_show)) == 0
    out = capsys.readouterr().out
    assert "duration: 2.00 s, 201 frames at 100 Hz" in out
    assert "jaw" in out and "3.00" in out  # chin peak pull 3 mm


def test_check_reports_limit_warnings(write_show, capsys) -> None:
    p = write_show(
        """
        format = "animatronic-show/1"
        [[tracks]]
        name = "snap"
        control = "jaw"
        keys = [[0.0, 0.0, "step"], [1.0, 1.0, "step"], [2.0, 1.0]]
        """
    )
    assert run("check", str(p)) == 0
    err = capsys.readouterr().err
    assert "warning: string e: track 'snap' ask up to 300 mm/s" in err
    assert "1.00–1.01 s" in err


def test_audio_hash_mismatch_is_a_warning(tmp_path: Path, capsys) -> None:
    sf.write(tmp_path / "v.wav", np.zeros(8000), 8000)
    p = tmp_path / "x.show"
    p.write_text('format = "animatronic-show/1"\n[audio]\npath = "v.wav"\nsha256 = "' + "0" * 64 + '"\n')
    assert run("check", str(p)) == 0
    cap = capsys.readouterr()
    assert "has changed since the show was made" in cap.err
    assert "ok — 1.00 s" in cap.out


@pytest.mark.parametrize(
    "setup, args, message",
    [
        ("nottoml", [], "not valid TOML"),
        ("noformat", [], "missing format version"),
        ("noaudio", [], "s.show: audio.path: audio file not found: {tmp}/gone.wav"),
        ("ok", ["-o", "{tmp}/missing/out.csv"], "output folder"),
        ("ok", ["-o", "{show}"], "refusing to overwrite the input file"),
    ],
)
def test_bad_input_exit_2_nothing_written(tmp_path: Path, setup: str, args: list[str], message: str, capsys) -> None:
    show = tmp_path / "s.show"
    texts = {
        "nottoml": "this is not toml = = \n",
        "noformat": 'rig = "head"\n',
        "noaudio": 'format = "animatronic-show/1"\n[audio]\npath = "gone.wav"\n',
        "ok": 'format = "animatronic-show/1"\n[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0.0, 0.0], [1.0, 1.0]]\n',
    }
    show.write_text(texts[setup])
    before = show.read_bytes()
    argv = [a.format(tmp=tmp_path, show=show) for a in args] or ["-o", str(tmp_path / "o.csv")]
    assert run("render", str(show), *argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("animatronic: error: ") and message.format(tmp=tmp_path) in err
    assert len(err.strip().splitlines()) == 1
    assert show.read_bytes() == before
    assert not (tmp_path / "o.csv").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["s.show"]


def test_subprocess_no_traceback_and_help(tmp_path: Path) -> None:
    bad = tmp_path / "b.show"
    bad.write_text('format = "animatronic-show/1"\nrate = -5\n')
    r = subprocess.run([sys.executable, "-m", "animatronic", "check", str(bad)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.strip() == f"animatronic: error: {bad}:2: rate: -5 is below the minimum 1"
    r = subprocess.run([sys.executable, "-m", "animatronic", "render", "--help"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and "--units" in r.stdout and "ticks" in r.stdout
    r = subprocess.run([sys.executable, "-m", "animatronic", "render", "x.show", "--rate", "0", "-o", "x.csv"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "expected a number from 1 to 1000 Hz" in r.stderr


def test_keys_after_audio_end_warn(tmp_path: Path, capsys) -> None:
    sf.write(tmp_path / "v.wav", np.zeros(8000), 8000)
    p = tmp_path / "x.show"
    p.write_text('format = "animatronic-show/1"\n[audio]\npath = "v.wav"\n[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0.5, 0.2], [3.0, 0.0]]\n')
    out = tmp_path / "o.csv"
    assert run("render", str(p), "-o", str(out)) == 0
    assert "track 'j' has keys after the end of the show (3.00 s > 1.00 s)" in capsys.readouterr().err
    assert len(out.read_text().splitlines()) == 1 + 101


def test_rig_command(capsys) -> None:
    assert run("rig") == 0
    assert "head: Soft animatronic head" in capsys.readouterr().out
    assert run("rig", str(ROOT / "shows" / "bunny.rig")) == 0
    out = capsys.readouterr().out
    assert "0.05" in out and "0.86" in out and "right_ear" in out
    assert run("rig", "hed") == 2
    assert "did you mean 'head'" in capsys.readouterr().err
