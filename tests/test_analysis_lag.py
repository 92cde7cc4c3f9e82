"""Lag of the motion behind the show: simulate with a known delay, measure it back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from animatronic.analysis.correlate import estimate_lag, frame_velocity
from animatronic.cli import main

FPS = 30.0


def _simulate_and_analyse(motion_show, tmp_path, delay_ms: float, fps: float = FPS) -> dict:
    show = motion_show(duration=6.0, seed=4)
    video = tmp_path / f"d{delay_ms:g}.mkv"
    assert main(["simulate", str(show), "-o", str(video), "--size", "320x240", "--fps", f"{fps:g}",
                 "--delay-ms", f"{delay_ms:g}", "-q"]) == 0
    out = tmp_path / f"out{delay_ms:g}"
    assert main(["analyse", str(video), "--regions", str(video.with_name(video.stem + ".regions.toml")),
                 "--show", str(show), "-o", str(out), "-q", "--no-plots"]) == 0
    return json.loads((out / "report.json").read_text())


@pytest.mark.parametrize("delay_ms", [0.0, 100.0, 250.0])
def test_simulated_delay_is_recovered_within_one_frame(motion_show, tmp_path, delay_ms):
    rep = _simulate_and_analyse(motion_show, tmp_path, delay_ms)
    frame_ms = 1000.0 / FPS
    # The mouth (string e) is the figure that matters for lip sync.
    assert rep["lag"]["M"]["string"] == "e"
    assert abs(rep["lag_ms"]["M"] - delay_ms) < frame_ms, rep["lag"]
    assert rep["lag"]["M"]["r"] > 0.8
    # Sub-frame interpolation: for a whole number of frames, a tenth of a frame. Half a
    # frame (250 ms = 7.5 frames) is the hard case: the mouth's quick velocity peaks are not
    # band-limited at 30 fps, and even the exact commanded signals give 7.8 frames there.
    tol = 0.1 if (delay_ms / frame_ms) % 1 < 1e-9 else 0.4
    assert abs(rep["lag_ms"]["M"] - delay_ms) < tol * frame_ms
    # The forehead's string b drives it strongly too.
    assert abs(rep["lag_ms"]["F"] - delay_ms) < frame_ms


def test_lag_at_another_frame_rate(motion_show, tmp_path):
    rep = _simulate_and_analyse(motion_show, tmp_path, 100.0, fps=25.0)
    assert rep["fps"] == 25.0
    assert abs(rep["lag_ms"]["M"] - 100.0) < 40.0 / 4


def _smooth_random(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    return sum(np.sin(2 * np.pi * rng.uniform(0.2, 3.0) * t + rng.uniform(0, 6.3)) for _ in range(6))


@pytest.mark.parametrize("lag_frames", [-2.5, 0.0, 1.3, 3.0, 7.7])
def test_estimate_lag_is_sub_frame(lag_frames):
    n = 400
    t = np.arange(n)
    pos = _smooth_random(n + 40, seed=2)
    command = np.interp(t + 20, np.arange(n + 40), pos)
    motion = np.interp(t + 20 - lag_frames, np.arange(n + 40), pos)  # motion(t) = command(t − lag)
    est = estimate_lag(frame_velocity(command, FPS), frame_velocity(motion, FPS), fps=FPS)
    assert est is not None and not est.at_limit
    assert est.lag_ms == pytest.approx(1000 * lag_frames / FPS, abs=1000 * 0.15 / FPS)
    assert est.r > 0.95


def test_estimate_lag_finds_motion_against_the_pull():
    pos = _smooth_random(300, seed=5)
    est = estimate_lag(np.diff(pos), -np.roll(np.diff(pos), 2), fps=FPS)
    assert est.r < -0.9
    assert est.lag_ms == pytest.approx(2000 / FPS, abs=5)


def test_estimate_lag_flags_the_search_limit_and_constant_signals():
    pos = _smooth_random(300, seed=6)
    v = np.diff(pos)
    est = estimate_lag(v, np.roll(v, 20), fps=FPS, max_lag_ms=300)  # 20 frames > 9 searched
    assert est.at_limit
    assert estimate_lag(v, np.zeros_like(v), fps=FPS) is None
    assert estimate_lag(np.zeros_like(v), v, fps=FPS) is None
