"""Optical-flow analysis on synthetic videos whose motion is known exactly.

Textured patches move over a textured, still backdrop with designed correlations between
their velocities; the analysis must recover the correlation tables (within ±0.05 of the
true ones, computed from the exact per-frame displacements), with or without camera shake.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from animatronic.analysis.analyse import analyse
from animatronic.analysis.correlate import correlation_matrix
from animatronic.analysis.regions import Box, Region, Regions
from animatronic.analysis.video import open_video, video_writer
from animatronic.cli import main

SIZE = (320, 240)
FPS = 30.0
BOXES = [Box(30, 30, 44, 44), Box(200, 30, 44, 44), Box(30, 150, 44, 44), Box(200, 150, 44, 44)]
NAMES = ["A", "B", "C", "D"]
# Rows mix 4 independent smooth signals: nominal correlations A–B 0.8, A–C −0.5, D none.
MIX_Y = np.array([[1.0, 0, 0, 0], [0.8, 0.6, 0, 0], [-0.5, 0, 0.866, 0], [0, 0, 0.3, 0.954]])
MIX_X = np.array([[0, 1.0, 0, 0], [0, 0.3, 0.954, 0], [0.7, 0.714, 0, 0], [0, -0.6, 0, 0.8]])
MARGIN = 14  # moving texture around each box, wider than the largest displacement


def _texture(rng: np.random.Generator, h: int, w: int, sigma: float = 1.5) -> np.ndarray:
    n = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), sigma)
    n = 128 + 45 * n / n.std()
    return np.clip(n, 0, 255).astype(np.uint8)


def _latent(rng: np.random.Generator, n: int, k: int, amp: float) -> np.ndarray:
    """k smooth, independent signals (sums of random sinusoids), shape (n, k), pixels."""
    t = np.arange(n) / FPS
    out = np.zeros((n, k))
    for j in range(k):
        for _ in range(4):
            f = rng.uniform(0.3, 2.0)
            out[:, j] += np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) / (f + 0.5)
        out[:, j] *= amp / np.abs(out[:, j]).max()
    return out


def make_video(path: Path, *, n: int = 150, seed: int = 0, shake_px: float = 0.0) -> np.ndarray:
    """Write the test video; return the exact displacement of every patch, shape (n, 4, 2)."""
    rng = np.random.default_rng(seed)
    zy, zx = _latent(rng, n, 4, 5.0), _latent(rng, n, 4, 5.0)
    pos = np.stack([zx @ MIX_X.T, zy @ MIX_Y.T], axis=-1)  # (n, region, xy)
    back = cv2.cvtColor(_texture(rng, SIZE[1], SIZE[0], 2.0), cv2.COLOR_GRAY2BGR)
    tiles = [cv2.cvtColor(_texture(rng, b.h + 2 * MARGIN, b.w + 2 * MARGIN), cv2.COLOR_GRAY2BGR) for b in BOXES]
    shake = rng.normal(0.0, shake_px, (n, 2)) if shake_px else np.zeros((n, 2))
    with video_writer(path, fps=FPS, size=SIZE) as w:
        for k in range(n):
            img = back.copy()
            for b, tile, (dx, dy) in zip(BOXES, tiles, pos[k]):
                th, tw = tile.shape[:2]
                moved = cv2.warpAffine(tile, np.float32([[1, 0, dx], [0, 1, dy]]), (tw, th),
                                       flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
                img[b.y - MARGIN:b.y + b.h + MARGIN, b.x - MARGIN:b.x + b.w + MARGIN] = moved
            if shake_px:
                img = cv2.warpAffine(img, np.float32([[1, 0, shake[k, 0]], [0, 1, shake[k, 1]]]), SIZE,
                                     flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
            w.write(img)
    return pos


def _regions(background: Box | None = None) -> Regions:
    return Regions(tuple(Region(n, b) for n, b in zip(NAMES, BOXES)), background=background, size=SIZE)


@pytest.fixture(scope="module")
def still_camera(tmp_path_factory) -> tuple[Path, np.ndarray]:
    p = tmp_path_factory.mktemp("syn") / "patches.mkv"
    return p, make_video(p)


@pytest.fixture(scope="module")
def shaky_camera(tmp_path_factory) -> tuple[Path, np.ndarray]:
    p = tmp_path_factory.mktemp("syn") / "shaky.mkv"
    return p, make_video(p, shake_px=1.5)


def _truth(pos: np.ndarray) -> dict[str, np.ndarray]:
    v = np.diff(pos, axis=0)
    return {"vx": correlation_matrix(v[:, :, 0]), "vy": correlation_matrix(v[:, :, 1])}


def test_truth_spans_strong_weak_and_negative_correlations(still_camera):
    # The designed tables are worth recovering: strong, near zero and negative entries.
    truth = _truth(still_camera[1])["vy"]
    off = truth[~np.eye(4, dtype=bool)]
    assert off.max() > 0.7 and off.min() < -0.3 and np.abs(off).min() < 0.35


@pytest.mark.parametrize("method", ["dis", "farneback"])
def test_designed_correlations_recovered_within_005(still_camera, method):
    path, pos = still_camera
    a = analyse(open_video(path), _regions(), method=method)
    truth = _truth(pos)
    for comp in ("vx", "vy"):
        err = np.abs(a.tables[comp] - truth[comp]).max()
        assert err <= 0.05, f"{method} {comp}: max error {err:.3f}\n{a.tables[comp].round(2)}\n{truth[comp].round(2)}"
    # Velocities themselves: DIS recovers the displacement per frame to a fraction of a pixel.
    v = np.diff(pos, axis=0)
    rms = np.sqrt(np.mean((a.signals.vy / FPS - v[:, :, 1]) ** 2))
    assert rms < 0.1 * np.abs(v[:, :, 1]).max()


def test_camera_shake_barely_changes_the_table(still_camera, shaky_camera):
    calm = analyse(open_video(still_camera[0]), _regions())
    shaky = analyse(open_video(shaky_camera[0]), _regions())
    truth = _truth(shaky_camera[1])
    for comp in ("vx", "vy"):
        assert np.abs(shaky.tables[comp] - truth[comp]).max() <= 0.05
        assert np.abs(shaky.tables[comp] - calm.tables[comp]).max() <= 0.05
    # The camera's motion was measured (1.5 px jitter → tens of px/s) and removed...
    assert np.std(shaky.signals.camera[:, 0]) > 20
    # ...and without removing it the shake would have made every patch look alike.
    kept = analyse(open_video(shaky_camera[0]), _regions(), remove_camera=False)
    assert np.abs(kept.tables["vy"] - truth["vy"]).max() > 0.2


def test_background_box_gives_the_same_table(shaky_camera):
    path, pos = shaky_camera
    a = analyse(open_video(path), _regions(background=Box(110, 60, 70, 120)))
    assert np.abs(a.tables["vy"] - _truth(pos)["vy"]).max() <= 0.05


def test_compressed_mp4_still_recovers_the_table(tmp_path):
    p = tmp_path / "patches.mp4"
    pos = make_video(p, seed=3)
    a = analyse(open_video(p), _regions())
    assert np.abs(a.tables["vy"] - _truth(pos)["vy"]).max() <= 0.05


def test_windows_get_their_own_tables(still_camera, tmp_path):
    path, pos = still_camera
    regions = tmp_path / "r.toml"
    regions.write_text("size = [320, 240]\n" + "".join(
        f"[regions.{n}]\nbox = {b.as_list()}\n" for n, b in zip(NAMES, BOXES)))
    out = tmp_path / "out"
    assert main(["analyse", str(path), "--regions", str(regions), "-o", str(out), "--window", "0:2.5",
                 "--window", "2.5:5", "-q", "--no-plots"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["frames"] == 150 and rep["fps"] == 30.0 and rep["names"] == NAMES
    assert [w["start"] for w in rep["windows"]] == [0.0, 2.5]
    v = np.diff(pos, axis=0)[:, :, 1]
    t = (np.arange(1, 150) - 0.5) / FPS
    for w in rep["windows"]:
        mask = (t >= w["start"]) & (t <= w["end"])
        want = correlation_matrix(v[mask])
        assert np.abs(np.array(w["correlation"]["vy"]) - want).max() <= 0.06
    whole = np.array(rep["correlation"]["vy"])
    assert np.abs(whole - correlation_matrix(v)).max() <= 0.05


@pytest.mark.parametrize("track", [False, True])
def test_whole_frame_flow_reduced_in_a_worker_is_the_same_as_in_line(shaky_camera, monkeypatch, track):
    """The worker that reduces pair k's whole-frame flow while pair k + 1's is computed gives,
    to the last bit, what the loop gives reducing each pair in line: in order, with the boxes
    carried by the camera (or tracked, re-anchored every 5 frames) before the next pair."""
    import animatronic.analysis.flow as flow

    path, _ = shaky_camera
    info = open_video(path)

    def run() -> flow.MotionSignals:
        return flow.measure_motion(info, _regions(), preset="ultrafast", follow="track" if track else None,
                                   track_every=5)

    pooled = run()
    monkeypatch.setattr(flow.os, "cpu_count", lambda: 1)  # no worker: every pair in line
    inline = run()
    assert pooled.box_offsets is not None and np.abs(pooled.box_offsets).max() >= 1.0  # the boxes did move
    for name in ("vx", "vy", "camera", "box_offsets"):
        np.testing.assert_array_equal(getattr(pooled, name), getattr(inline, name), err_msg=name)
