"""The pieces of the analysis: correlation, medians, regions files, report layout, 1080p."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from animatronic.analysis.correlate import correlation_matrix
from animatronic.analysis.flow import (
    CROP_MIN_LONG,
    CROP_PRESET,
    DEFAULT_PRESET,
    CropFlow,
    RegionReducer,
    _similarity_lstsq as flow_lstsq,
    auto_preset,
    blend_fields,
    crop_fraction,
    crop_windows,
    mean_and_median_xy,
    median_xy,
    robust_mean_xy,
)
from animatronic.analysis.regions import Box, load_regions, loads_regions
from animatronic.analysis.report import format_table
from animatronic.cli import main
from animatronic.simulate import head_regions
from conftest import SHOWS


def test_correlation_matrix_matches_numpy_and_marks_still_regions():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((200, 3))
    x[:, 1] = 0.7 * x[:, 0] + 0.3 * x[:, 1]
    assert np.allclose(correlation_matrix(x), np.corrcoef(x.T))
    x[:, 2] = 4.0  # a region that never moves
    c = correlation_matrix(x)
    assert np.isnan(c[2]).all() and np.isnan(c[:, 2]).all()
    assert np.isfinite(c[:2, :2]).all()
    text = format_table(["A", "B", "C"], c)
    assert text.splitlines()[3].split() == ["C", "—", "—", "—"]
    assert text.splitlines()[1].split()[:2] == ["A", "1"]


def test_median_xy_is_the_median():
    rng = np.random.default_rng(1)
    v = rng.standard_normal((1001, 2))
    assert np.allclose(median_xy(v), np.median(v, axis=0))
    w = rng.standard_normal((1000, 2))  # even count: the upper middle value
    assert np.allclose(median_xy(w), np.sort(w, axis=0)[500])
    for x in (v, w, rng.standard_normal((15, 2))):  # one partial sort gives both
        mean, median = mean_and_median_xy(x)
        assert np.allclose(mean, robust_mean_xy(x)) and np.array_equal(median, median_xy(x))
    trimmed = np.sort(v, axis=0)[50:951].mean(axis=0)
    assert np.allclose(robust_mean_xy(v), trimmed)


def _texture(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _shifted(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def test_crop_flow_shares_a_pair_between_two_threads_without_mixing_regions_up():
    # A camera shift, and on top of it a different motion in each region's patch.
    h, w = 240, 320
    prev = _texture(h, w, 3)
    camera = np.array([0.6, -0.4])
    boxes = [Box(110, 30, 30, 24), Box(170, 40, 36, 24), Box(230, 100, 30, 30), Box(120, 150, 40, 26),
             Box(200, 170, 28, 28)]
    own = np.array([[0.0, 1.2], [-0.8, 0.0], [0.5, 0.5], [0.0, -1.0], [1.1, 0.3]])
    cur = _shifted(prev, *camera)
    for b, d in zip(boxes, own):
        moved = _shifted(prev, *(camera + d))
        cur[b.y - 14:b.y + b.h + 14, b.x - 14:b.x + b.w + 14] = moved[b.y - 14:b.y + b.h + 14, b.x - 14:b.x + b.w + 14]
    background = Box(4, 4, 80, 232)
    threads = cv2.getNumThreads()
    results = []
    for n in (1, 2):
        flow = CropFlow(RegionReducer(boxes, (h, w), background=background), len(boxes), threads=n)
        with flow.run():
            assert cv2.getNumThreads() == 1  # DIS's own threads off while the crops run
            results.append(flow(boxes, prev, cur))
            medians = flow.reducer.medians.copy()
        theirs, ours = flow._share(crop_windows(boxes, (h, w)))
        assert sorted(theirs + ours) == list(range(len(boxes)))
        assert cv2.getNumThreads() == threads
    assert theirs and ours  # two threads: each took some crops
    (one, cam1), (two, cam2) = results
    assert np.array_equal(one, two) and np.array_equal(cam1, cam2)
    assert np.allclose(cam2, camera, atol=0.06), cam2
    # 0.10 px off at most here; the boxes' motions differ by 0.8 px or more, so a crop
    # whose result went to another box's row fails this.
    assert np.allclose(two, own, atol=0.15), two - own
    assert np.allclose(medians, own + camera, atol=0.15)
    assert not flow.widened.any()  # nothing moved 2.5 px


def test_crop_flow_widens_the_crop_of_a_region_once_it_moves_fast():
    h, w = 240, 320
    prev = _texture(h, w, 4)
    boxes = [Box(60, 60, 30, 20), Box(200, 150, 30, 20)]  # crops of 78x68 px
    flow = CropFlow(RegionReducer(boxes, (h, w), remove_camera=False), len(boxes), threads=1)
    with flow.run():
        for dy in (1.0, 3.0, 1.0):  # the first box moves 3 px once
            cur = prev.copy()
            moved = _shifted(prev, 0.0, dy)
            cur[30:110, 30:120] = moved[30:110, 30:120]
            regions, _ = flow(boxes, prev, cur)
            assert np.allclose(regions[0], [0.0, dy], atol=0.1) and np.allclose(regions[1], 0.0, atol=0.05)
    assert flow.widened.tolist() == [True, False]
    wide, _ = crop_windows(boxes, (h, w), min_long=CROP_MIN_LONG)
    assert (wide[1].stop - wide[1].start, wide[0].stop - wide[0].start) == (CROP_MIN_LONG, 68)
    assert flow._split is not None and flow._split[0][0] == CROP_MIN_LONG * 68  # what it flowed last


def test_auto_preset_leaves_crops_that_would_cover_more_than_the_frame():
    head = head_regions(320, 240)
    assert crop_fraction(head, 320, 240) < 0.5
    assert auto_preset(False, crop_fraction(head, 320, 240)) == CROP_PRESET
    assert auto_preset(True, crop_fraction(head, 320, 240)) != CROP_PRESET  # H.264 & co: whole frame
    big = loads_regions("size = [320, 240]\n" + "".join(
        f"[regions.R{i}]\nbox = [{20 + 70 * (i % 4)}, {20 + 100 * (i // 4)}, 60, 90]\n" for i in range(8)))
    covered = crop_fraction(big, 320, 240)
    assert covered > 1.0
    assert auto_preset(False, covered) == DEFAULT_PRESET


def test_blend_fields_is_the_mean_of_the_two_fields():
    """A frame whose fields differ everywhere (even lines 40, odd 200: a comb) blends to one
    flat picture, edge lines included; a vertical ramp (no comb) stays as it is."""
    comb = np.zeros((9, 5), np.uint8)
    comb[0::2], comb[1::2] = 40, 200
    out = blend_fields(comb)
    assert out.shape == comb.shape and out.dtype == np.uint8
    assert np.all(out == 120)
    ramp = np.repeat((np.arange(9) * 10)[:, None], 5, axis=1).astype(np.uint8)
    assert np.array_equal(blend_fields(ramp)[1:-1], ramp[1:-1])


def test_without_a_background_box_the_camera_is_measured_on_the_border():
    """No [background]: the samples lie in the band along the frame's border (1/12 of the
    smaller side, 40 px at 640x480) outside the boxes, not on the face between them; crop
    flow computes it on the band's four strips, and the samples index each strip's flow."""
    boxes = [Box(200, 150, 60, 40), Box(380, 150, 60, 40), Box(0, 0, 100, 30)]
    red = RegionReducer(boxes, (480, 640))
    assert red.background_kind == "border" and len(red.background_windows) == 4
    ys, xs = np.divmod(red._bg, 640)
    assert len(red._bg) > 1000
    assert np.all((ys < 40) | (ys >= 440) | (xs < 40) | (xs >= 600))
    assert not np.any((ys < 30) & (xs < 100))  # the box in the corner is not background
    # A flow field that is each pixel's own (x, y): every sample reads its own place back.
    yy, xx = np.mgrid[0:480, 0:640].astype(np.float32)
    field = np.dstack([xx, yy])
    _, got = red.background_samples([field[sy, sx] for sy, sx in red.background_windows])
    assert np.array_equal(got, np.stack([xs, ys], axis=1).astype(np.float32))
    # Boxes over most of the band: the whole frame outside them, as before.
    big = RegionReducer([Box(0, 0, 640, 200), Box(0, 200, 640, 280 - 30)], (480, 640))
    assert big.background_kind == "outside" and len(big.background_windows) == 1


def test_reducer_removes_the_camera_motion():
    flow = np.zeros((120, 160, 2), np.float32)
    flow[:] = (1.5, -0.5)           # the camera moves everything...
    flow[20:50, 30:70] += (0.0, 2.0)  # ...and one region moves on top
    red = RegionReducer([Box(35, 25, 30, 20), Box(100, 70, 30, 30)], (120, 160))
    regions, cam = red(flow)
    assert np.allclose(cam, (1.5, -0.5))
    assert np.allclose(regions, [[0.0, 2.0], [0.0, 0.0]])
    kept, _ = RegionReducer([Box(35, 25, 30, 20)], (120, 160), remove_camera=False)(flow)
    assert np.allclose(kept, [[1.5, 1.5]])


def test_the_boxes_are_reduced_all_at_once_as_one_by_one():
    """RegionReducer.box_stats (one take, one sort for every box) gives each box's trimmed
    mean and median as mean_and_median_xy gives them box by box, at the frame's edges and
    once the boxes have moved (the padding of the shorter boxes never counts)."""
    rng = np.random.default_rng(1)
    field = rng.normal(size=(480, 640, 2)).astype(np.float32)
    boxes = [Box(290, 93, 59, 37), Box(352, 180, 48, 37), Box(0, 0, 5, 3), Box(600, 450, 40, 30), Box(1, 1, 1, 1)]
    red = RegionReducer(boxes, (480, 640), remove_camera=False)
    for moved in (boxes, [Box(b.x + 3, b.y + 2, b.w, b.h) for b in boxes]):
        red.set_boxes(moved)
        means, medians = red.box_stats(field)
        for j, b in enumerate(moved):
            mean, median = mean_and_median_xy(field[b.y:b.y + b.h, b.x:b.x + b.w][::2, ::2].reshape(-1, 2))
            assert np.allclose(means[j], mean, rtol=0, atol=1e-6), (b, means[j], mean)
            assert np.array_equal(medians[j], median), (b, medians[j], median)


def test_a_still_camera_skips_ransac_and_a_zoom_does_not(monkeypatch):
    """The camera's similarity: a least-squares fit on the background samples that follow
    the median shift decides; a still camera gets the median shift without RANSAC (what
    RANSAC's fit gave it: a zoom under 0.1 px at the corners is noise), a zooming one gets
    RANSAC and the zoom at each box's centre."""
    import animatronic.analysis.flow as flow

    h, w = 240, 320
    boxes = [Box(60, 60, 40, 30), Box(220, 150, 40, 30)]
    red = RegionReducer(boxes, (h, w), background=Box(0, 0, w, h))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    rng = np.random.default_rng(2)
    calls = []
    real = cv2.estimateAffinePartial2D
    monkeypatch.setattr(flow.cv2, "estimateAffinePartial2D", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    still = np.dstack([np.full((h, w), 0.7), np.full((h, w), -0.3)]).astype(np.float32)
    still += rng.normal(0, 0.05, still.shape).astype(np.float32)
    _, cam = red(still)
    assert not calls
    bg = np.take(still.reshape(-1), red._bg_flat).reshape(-1, 2)
    assert np.array_equal(cam, median_xy(bg).astype(float))
    assert red.inliers[-1] > 0.99
    # Zoom 1 % about the centre plus a shift: 1.6 px at the corners.
    cx, cy = (w - 1) / 2, (h - 1) / 2
    zoom = np.dstack([0.01 * (xx - cx) + 0.4, 0.01 * (yy - cy) - 0.2]).astype(np.float32)
    _, cam = red(zoom)
    assert calls
    centres = np.array([[b.x + (b.w - 1) / 2, b.y + (b.h - 1) / 2] for b in boxes])
    assert np.allclose(red.camera_at, 0.01 * (centres - [cx, cy]) + [0.4, -0.2], atol=0.01)
    assert np.allclose(cam, [0.4, -0.2], atol=0.01)


def test_similarity_least_squares_recovers_zoom_and_roll():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 640, (500, 2)).astype(np.float32)
    a = np.array([[0.01, -0.003], [0.003, 0.01]])
    motion = (pts @ a.T + [1.5, -0.7]).astype(np.float32)
    assert np.allclose(flow_lstsq(pts, motion), a, atol=1e-6)
    assert np.array_equal(flow_lstsq(pts[:1], motion[:1]), np.zeros((2, 2)))


def test_regions_scale_to_the_video_and_keep_order():
    r = loads_regions('size = [320, 240]\n[regions.Z]\nbox = [10, 20, 30, 40]\nstring = "e"\n'
                      '[regions.A]\nbox = [0, 0, 320, 240]\n[background]\nbox = [300, 0, 20, 20]\n')
    assert r.names == ["Z", "A"]
    big, note = r.fit_to(640, 480)
    assert big.regions[0].box == Box(20, 40, 60, 80) and big.regions[1].box == Box(0, 0, 640, 480)
    assert big.background == Box(600, 0, 40, 40)
    assert "320x240 scaled to the video's 640x480" in note
    same, note = r.fit_to(320, 240)
    assert same is r and note is None


def test_shipped_regions_files():
    head = load_regions(SHOWS / "head.regions.toml")
    assert head.names == ["F", "LE", "RE", "N", "M", "C"]  # the paper's table 3
    sim = head_regions(640, 480)
    assert [r.box for r in head.regions] == [r.box for r in sim.regions]
    assert head.background == sim.background
    bunny = load_regions(SHOWS / "bunny.regions.toml")
    assert bunny.names == ["HD", "BK", "LG", "TL", "FL"]  # the paper's table 2
    bunny.fit_to(640, 480)


def test_1080p_video(tmp_path, write_show):
    show = write_show('format = "animatronic-show/1"\nrig = "head"\nduration = 0.4\n'
                      '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0, 0, "smooth"], [0.4, 1, "smooth"]]\n')
    video = tmp_path / "hd.mp4"
    assert main(["simulate", str(show), "-o", str(video), "--size", "1920x1080", "-q"]) == 0
    out = tmp_path / "o"
    assert main(["analyse", str(video), "--regions", str(SHOWS / "head.regions.toml"), "--show", str(show),
                 "-o", str(out), "-q", "--no-plots"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["size"] == [1920, 1080] and rep["frames"] == 13
    # The 640x480 example boxes were scaled onto the 1080p frame; the mouth opened (down +).
    assert rep["regions"]["M"]["box"][2] == round((290 + 59) * 3) - round(290 * 3)
    assert "scaled" in rep["notes"][0]


PEAK = """
import resource, sys
from animatronic.cli import main
assert main(sys.argv[1:]) == 0
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)
"""


@pytest.mark.slow
def test_1080p_is_streamed_in_bounded_memory(tmp_path, write_show):
    """Peak memory of a 1080p analysis does not grow with the length of the video."""
    peaks = {}
    for seconds in (1.0, 8.0):
        show = write_show(f'format = "animatronic-show/1"\nrig = "head"\nduration = {seconds}\n'
                          '[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0, 0, "smooth"], [1, 1, "smooth"]]\n',
                          f"s{seconds:g}.show")
        video = tmp_path / f"hd{seconds:g}.mp4"
        assert main(["simulate", str(show), "-o", str(video), "--size", "1920x1080", "-q"]) == 0
        proc = subprocess.run([sys.executable, "-c", PEAK, "analyse", str(video), "--regions",
                               str(video.with_name(video.stem + ".regions.toml")), "-o", str(tmp_path / "o"), "-q",
                               "--no-plots"], capture_output=True, text=True, check=True)
        peaks[seconds] = int(proc.stdout.split()[-1])
    # 241 frames of 1080p colour would be 1.5 GB; the streamed analysis stays put.
    assert peaks[8.0] - peaks[1.0] < 60, peaks
