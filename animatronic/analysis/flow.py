"""Dense optical flow, reduced to one motion vector per region per frame pair.

For every pair of consecutive frames, OpenCV computes a dense flow field (DIS by default,
Farneback on request): on lossless and MPEG-4 video only on a crop around each region box
(the ``crops`` preset: finer settings in less time than the whole frame), on H.264, HEVC,
VP9 and AV1 video on the whole frame. Each region's motion is a *robust mean* of the flow
inside its box (the mean of the middle 90 %: the mean is what the box's motion is, and the
trim drops the few vectors the flow gets badly wrong). The camera's motion is measured on
the background — the ``[background]`` box of the regions file, or else a band along the
frame's border outside all regions, sampled on a sparse grid — and is subtracted from every
region, so that a shaking camera does not make every region look alike.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from animatronic.analysis.regions import Box, Regions
from animatronic.analysis.video import VideoInfo, field_order, frame_times_or_nominal, iter_timed_frames
from animatronic.errors import UserError

__all__ = ["METHODS", "PRESETS", "DEFAULT_PRESET", "make_dis", "blend_fields", "median_xy", "robust_mean_xy", "mean_and_median_xy", "MotionSignals", "make_flow",
           "RegionReducer", "measure_motion", "CAMERA_MODELS", "match_brightness", "auto_preset", "LOSSY_PRESET",
           "CROP_PRESET", "NOISY_PRESET", "CROP_MARGIN", "CROP_MIN_LONG", "FAST_CROP_PX", "crop_windows", "crop_fraction", "CropFlow", "BoxMover", "FOLLOW"]

METHODS: tuple[str, ...] = ("dis", "farneback")
Method = Literal["dis", "farneback"]
#: DIS settings by name: OpenCV's three presets, and ours, "fine" (the default). OpenCV's
#: "fast" stops at a quarter of the resolution, which leaves ≈ 0.12 px of error per frame in
#: a 44 px box; "fine" goes down to half resolution with sparser patches and no variational
#: refinement: about the same time (≈ 5 ms per 640×480 pair here) and ≈ 0.045 px of error,
#: which keeps the correlation tables within ±0.03 even under camera shake (tests).
PRESETS: dict[str, tuple[int, dict[str, int]]] = {
    "fine": (cv2.DISOPTICAL_FLOW_PRESET_FAST, {
        "FinestScale": 1, "PatchSize": 8, "PatchStride": 6, "GradientDescentIterations": 12,
        "VariationalRefinementIterations": 0,
    }),
    "ultrafast": (cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, {}),
    "fast": (cv2.DISOPTICAL_FLOW_PRESET_FAST, {}),
    "medium": (cv2.DISOPTICAL_FLOW_PRESET_MEDIUM, {}),
    # "fine" with two variational refinement passes per scale, run on region crops only
    # (:data:`CROP_PRESET`): the refinement halves the error of small motions (lossless head,
    # 10 s: table error 0.027 → 0.016; LED flicker 0.070 → 0.040) and costs about as much
    # on the six crops as OpenCV's ULTRAFAST on the whole frame.
    "crops": (cv2.DISOPTICAL_FLOW_PRESET_FAST, {
        "FinestScale": 1, "PatchSize": 8, "PatchStride": 6, "GradientDescentIterations": 12,
        "VariationalRefinementIterations": 2,
    }),
    # For noisy pictures (low light, high ISO): patches of 16 px at half resolution average
    # the noise out before they are matched, and five refinement passes smooth what is left.
    "noisy": (cv2.DISOPTICAL_FLOW_PRESET_FAST, {
        "FinestScale": 1, "PatchSize": 16, "PatchStride": 12, "GradientDescentIterations": 16,
        "VariationalRefinementIterations": 5,
    }),
}
DEFAULT_PRESET = "fine"
#: The preset that computes flow on crops around the regions (and the background), not
#: on the whole frame: ``--preset auto`` on lossless and MPEG-4 video.
CROP_PRESET = "crops"
#: Pixels of picture around each box in its crop (at the working scale): DIS needs context
#: beyond the box (16 px gave twice the error of 24 on the head), and a region moves
#: several pixels between frames.
CROP_MARGIN = 24
#: A region's crop, once the region has moved this many pixels (working scale) between two
#: frames, is at least :data:`CROP_MIN_LONG` along its longer side from then on. DIS picks
#: its coarsest pyramid level from the image, round(log2(longer side / (4 × patch size 8))):
#: a crop under 91 px gets no level below the "fine" settings' finest (half resolution),
#: and a motion of a few pixels a frame in it reads short. The 9:16 portrait head (boxes of
#: 26–41 px, crops of 74–89 px) read its mouth with r 0.958 and gain 0.88 against the
#: truth, its table 0.072 off; with the mouth's crop widened, 0.041. Widening every crop
#: instead spoilt the slow regions (0.083 → 0.125 on a 320x240 head: the refinement spreads
#: the neighbours' motion into them); widening only while a region moves fast (per pair)
#: helped little (0.068): the switch between crops costs what it gains. With region
#: tracking too: its crops were once at least 96 px a side for a jaw moving 12 px a frame
#: (3× exaggerated); the widening by speed keeps that jaw's box on it, and the 9:16 portrait's
#: tracked table went 0.071 → 0.043 without the minimum (lossless head 0.017 → 0.016).
FAST_CROP_PX = 2.5
CROP_MIN_LONG = 91
#: The preset for H.264, HEVC, VP9 and AV1 video: "fine" reads the encoder's artefacts in
#: small boxes as motion and came out further from the truth than a bare ULTRAFAST loop on
#: every such variant of the head; OpenCV's "fast" was closer on H.264 crf 18 and VP9 but
#: twice as far on HEVC; "ultrafast" is the bare loop's own flow (so never worse than it but
#: for what the camera model and brightness match add) at the bare loop's speed
#: (bench/video.py --variants). On MPEG-4 part 2 (mp4v) and lossless video "fine" stays
#: better (tests/test_analysis_synthetic.py).
LOSSY_PRESET = "ultrafast"


def auto_preset(modern_codec: bool, crop_fraction: float = 0.0) -> str:
    """The DIS preset ``--preset auto`` picks: :data:`LOSSY_PRESET` (whole frame) for
    H.264/HEVC/VP9/AV1, else :data:`CROP_PRESET` (region crops), unless the crops would
    cover more pixels than the frame (``crop_fraction``, :func:`crop_fraction`: many or big
    regions), where :data:`DEFAULT_PRESET` on the whole frame is the faster."""
    if modern_codec:
        return LOSSY_PRESET
    return CROP_PRESET if crop_fraction < 1.0 else DEFAULT_PRESET


def crop_fraction(regions: Regions, width: int, height: int, *, scale: float = 1.0) -> float:
    """The crops' total area (:func:`crop_windows`, as :func:`measure_motion` makes them)
    over the frame's: overlapping crops count twice, as their pixels are flowed twice."""
    h, w = max(int(round(height * scale)), 1), max(int(round(width * scale)), 1)
    boxes = [r.box.scaled(scale, scale) for r in regions.regions]
    wins = crop_windows(boxes, (h, w))
    return sum((sy.stop - sy.start) * (sx.stop - sx.start) for sy, sx, _, _ in wins) / (h * w)

#: Background pixels sampled per frame for the camera's motion: a sparse grid is enough
#: for a median (its standard error is ~2 % of the spread) and costs ~0.05 ms, not ~0.8 ms
#: for 20 000 samples.
_BACKGROUND_SAMPLES = 4_000

FlowFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def make_dis(preset: str = DEFAULT_PRESET) -> cv2.DISOpticalFlow:
    """An OpenCV DIS optical-flow object with the settings of :data:`PRESETS` ``[preset]``."""
    base, settings = PRESETS[preset]
    dis = cv2.DISOpticalFlow.create(base)
    for name, value in settings.items():
        getattr(dis, "set" + name)(value)
    return dis


def make_flow(method: str = "dis", *, preset: str = DEFAULT_PRESET) -> FlowFn:
    """A function ``flow(prev, next) -> (h, w, 2) float32`` of pixel displacements.

    Parameters
    ----------
    method : {"dis", "farneback"}
    preset : {"fine", "ultrafast", "fast", "medium", "crops"}
        DIS settings (ignored by Farneback).
    """
    if method == "dis":
        dis = make_dis(preset)
        # `flow` is an optional output (None: DIS allocates it); cv2's stub omits the None.
        return lambda a, b: dis.calc(a, b, None)  # type: ignore[call-overload]
    if method == "farneback":
        # OpenCV's documented example parameters: 3 pyramid levels, 15 px window.
        return lambda a, b: cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 15, 3, 5, 1.2, 0)
    raise ValueError(f"unknown optical-flow method {method!r}; expected one of {', '.join(METHODS)}")


def median_xy(v: np.ndarray) -> np.ndarray:
    """Median of each column of ``v`` (shape (n, 2)) by partial sort.

    For an even count it takes the upper of the two middle values, not their mean: 5× faster
    than :func:`numpy.median` here, and the same to a fraction of the flow's own error.
    """
    a = np.ascontiguousarray(v.T)
    k = a.shape[1] // 2
    return np.partition(a, k, axis=1)[:, k]


#: Fraction of a box's flow vectors dropped at each end by :func:`robust_mean_xy`.
TRIM = 0.05


def robust_mean_xy(v: np.ndarray) -> np.ndarray:
    """Mean of each column of ``v`` (shape (n, 2)) over its middle 90 % (a trimmed mean).

    The simulator's truth, and what a region's motion means, is the mean displacement in
    its box; the median of a box that holds two motions (a chin and the lip above it) is
    one of them, not their mean (lossless head, 10 s: table error 0.061 with medians,
    0.029 with this mean, same flow). The trim drops the vectors the flow gets badly
    wrong (noise σ 8: 0.176 with the plain mean, 0.147 trimmed).
    """
    a = np.ascontiguousarray(v.T)
    n = a.shape[1]
    k = int(n * TRIM)
    if k == 0:
        return a.mean(axis=1)
    part = np.partition(a, (k, n - k - 1), axis=1)
    return part[:, k:n - k].mean(axis=1)


def mean_and_median_xy(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`robust_mean_xy` and :func:`median_xy` of ``v`` from one partial sort."""
    a = np.ascontiguousarray(v.T)
    n = a.shape[1]
    k = int(n * TRIM)
    part = np.partition(a, sorted({k, n // 2, max(n - k - 1, 0)}), axis=1)
    return (part[:, k:n - k].mean(axis=1) if k else a.mean(axis=1)), part[:, n // 2]


def crop_windows(boxes: list[Box], shape: tuple[int, int], margin: int = CROP_MARGIN,
                 min_long: int = 0) -> list[tuple[slice, slice, slice, slice]]:
    """For each box: the crop around it (rows, columns of the frame) and the box within the
    crop (rows, columns of the crop); ``margin`` px round the box, and at least
    ``min_long`` along its longer side (:data:`CROP_MIN_LONG`)."""
    h, w = shape
    out = []
    for b in boxes:
        y0, x0 = max(b.y - margin, 0), max(b.x - margin, 0)
        y1, x1 = min(b.y + b.h + margin, h), min(b.x + b.w + margin, w)
        if x1 - x0 >= y1 - y0:
            x0, x1 = _grow(x0, x1, min_long, w)
        else:
            y0, y1 = _grow(y0, y1, min_long, h)
        out.append((slice(y0, y1), slice(x0, x1), slice(b.y - y0, b.y - y0 + b.h), slice(b.x - x0, b.x - x0 + b.w)))
    return out


def _grow(lo: int, hi: int, length: int, size: int) -> tuple[int, int]:
    """``[lo, hi)`` widened evenly to ``length`` within ``[0, size)`` (as far as it fits)."""
    need = length - (hi - lo)
    if need <= 0:
        return lo, hi
    lo, hi = lo - need // 2, hi + need - need // 2
    if lo < 0:
        lo, hi = 0, hi - lo
    if hi > size:
        lo, hi = max(lo - (hi - size), 0), size
    return lo, hi


CAMERA_MODELS: tuple[str, ...] = ("similarity", "translation")

#: Background points fitted per frame by the similarity model: RANSAC's cost grows with
#: them, and 500 spread over the background pin 4 parameters to ~0.02 px (1500: 0.01 px at
#: 3× the cost; the tables of the zooming head and of H.264 differ by < 0.003).
_SIMILARITY_SAMPLES = 500
#: A whole-frame flow's vectors in a box are read on every this many-th row and column:
#: DIS's flow is smooth over its 8 px patches, so a quarter of them give the same mean and
#: median (tables within 0.003) at a quarter of the partial sort's cost.
_BOX_STEP = 2
#: RANSAC inlier threshold (px): a background point "follows the camera" within this.
_RANSAC_PX = 0.5
#: Without a ``[background]`` box, the camera's motion is measured on a band along the
#: frame's border this fraction of its smaller side wide (outside the regions), not on all
#: of the frame outside them: the border is where the scene stands still (round a face the
#: frame holds more face, which turns and nods), it spans the frame (zoom and roll show
#: there), and its flow costs a third of the whole frame's. Head 640x480 without its
#: background box, zooming and panning: table error 0.039 → 0.025; shaking patches 0.029 →
#: 0.019; the 9:16 portrait 0.037 either way (a flow on the frame at half scale instead:
#: 0.067 and 0.077).
BORDER_BAND = 1 / 12
#: ... unless the regions cover more of the band than this: then the whole frame outside them.
_BAND_MIN_FREE = 0.25


class RegionReducer:
    """Turns a dense flow field into per-region motion vectors and the camera's motion.

    The camera's motion is measured on the background: by default as a similarity (shift,
    zoom, roll) fitted by RANSAC to the flow there, which a drifting, zooming phone needs;
    each region is corrected by the camera's motion at its own centre. ``camera="translation"``
    is the median flow over the background (the model before v0.3).

    Parameters
    ----------
    boxes : list of Box
        Region boxes in the flow field's pixels.
    shape : (int, int)
        ``(height, width)`` of the flow field.
    background : Box or None
        Where the camera's motion is measured; None: a band along the frame's border outside
        the boxes (:data:`BORDER_BAND`), or everywhere outside them when they cover most of
        the band.
    remove_camera : bool
        Subtract the camera's motion from every region.
    camera : {"similarity", "translation"}
    """

    def __init__(self, boxes: list[Box], shape: tuple[int, int], *, background: Box | None = None,
                 remove_camera: bool = True, camera: str = "similarity") -> None:
        if camera not in CAMERA_MODELS:
            raise ValueError(f"unknown camera model {camera!r}")
        h, w = shape
        self.shape = shape
        self.camera = camera
        self._box_keys: list[tuple[int, int]] | None = None
        self.set_boxes(boxes)
        self.remove_camera = remove_camera
        self._bg: np.ndarray | None = None
        #: Where crop flow computes the camera's motion (:meth:`background_samples`): the
        #: background box, the four strips of the border band, or the bounding window of
        #: the frame outside the regions.
        self.background_windows: list[tuple[slice, slice]] = []
        self._window_index: list[np.ndarray] = []  # each window's samples in its own flow
        self._all = np.arange(0, h * w, max(h * w // _BACKGROUND_SAMPLES, 1))  # for the noise, without a background
        self.inliers: list[float] = []  # fraction of background points that follow the fit, per frame
        #: Each box's median flow of the last call, camera included (what region tracking follows).
        self.medians = np.zeros((len(boxes), 2))
        #: What the camera's motion is measured on: "box", "border" or "outside" (the regions).
        self.background_kind = "box" if background is not None else "border"
        if remove_camera:
            mask = np.zeros((h, w), bool)
            if background is not None:
                sy, sx = slice(background.y, background.y + background.h), slice(background.x, background.x + background.w)
                mask[sy, sx] = True
                windows = [(sy, sx)]
            else:
                windows = self._border_windows(h, w)
                for sy, sx in windows:
                    mask[sy, sx] = True
                band = int(mask.sum())
                for sy, sx in self._slices:
                    mask[sy, sx] = False
                if mask.sum() < _BAND_MIN_FREE * band:
                    self.background_kind = "outside"
                    mask[:] = True
                    for sy, sx in self._slices:
                        mask[sy, sx] = False
                    ys, xs = np.nonzero(mask)
                    windows = [(slice(int(ys.min()), int(ys.max()) + 1), slice(int(xs.min()), int(xs.max()) + 1))] \
                        if len(ys) else []
            idx = np.flatnonzero(mask)
            if len(idx) > _BACKGROUND_SAMPLES:
                idx = idx[:: int(np.ceil(len(idx) / _BACKGROUND_SAMPLES))]
            # Too little background to judge the camera by: leave the motion as measured.
            if len(idx) >= 64:
                # Samples grouped by window (each strip of the band), in the order crop
                # flow concatenates the windows' flows.
                ys, xs = idx // w, idx % w
                which = np.full(len(idx), -1)
                for k, (sy, sx) in reversed(list(enumerate(windows))):
                    which[(ys >= sy.start) & (ys < sy.stop) & (xs >= sx.start) & (xs < sx.stop)] = k
                order = np.argsort(which, kind="stable")
                self._bg, which = idx[order], which[order]
                for k, (sy, sx) in enumerate(windows):
                    mine = self._bg[which == k]
                    if len(mine):
                        self.background_windows.append((sy, sx))
                        self._window_index.append((mine // w - sy.start) * (sx.stop - sx.start) + mine % w - sx.start)
        if self._bg is not None:
            self._sim_step = max(len(self._bg) // _SIMILARITY_SAMPLES, 1)
            sub = self._bg[:: self._sim_step]
            # Both components of every background sample in the flattened flow: one np.take
            # of these is 2× faster than fancy-indexing rows of the (h·w, 2) flow.
            self._bg_flat = (2 * self._bg[:, None] + np.arange(2)).ravel()
            self._sim_pts = np.stack([sub % w, sub // w], axis=1).astype(np.float32)

    @staticmethod
    def _border_windows(h: int, w: int) -> list[tuple[slice, slice]]:
        """The border band (:data:`BORDER_BAND`) as four strips: top and bottom the frame's
        width, left and right between them."""
        b = max(int(round(BORDER_BAND * min(h, w))), 8)
        if 2 * b >= min(h, w):
            return [(slice(0, h), slice(0, w))]
        return [(slice(0, b), slice(0, w)), (slice(h - b, h), slice(0, w)),
                (slice(b, h - b), slice(0, b)), (slice(b, h - b), slice(w - b, w))]

    def set_boxes(self, boxes: list[Box]) -> None:
        """Move the region boxes (region tracking); the background stays as it was set."""
        h, w = self.shape
        self._slices = [(slice(b.y, b.y + b.h), slice(b.x, b.x + b.w)) for b in boxes]
        self._centres = np.array([[b.x + (b.w - 1) / 2, b.y + (b.h - 1) / 2] for b in boxes], float).reshape(-1, 2)
        # Every box's samples (each _BOX_STEP-th row and column, clipped to the frame) as
        # flat indices into the flow, one row per box and component, padded to the longest
        # box: one np.take and one sort reduce all boxes at once (the H.264 head's 6 boxes:
        # 0.19 → 0.13 ms a frame). A box's grid depends on its clipped size only; moving it
        # adds an offset (tracked boxes move on most frames).
        keys, bases = [], []
        for sy, sx in self._slices:
            y0, y1 = max(sy.start, 0), min(sy.stop, h)
            x0, x1 = max(sx.start, 0), min(sx.stop, w)
            keys.append((max(y1 - y0, 0), max(x1 - x0, 0)))
            bases.append(y0 * w + x0)
        if keys != self._box_keys:  # the grids and masks depend on the clipped sizes only
            self._box_keys = keys
            grids = [(np.arange(0, bh, _BOX_STEP)[:, None] * w + np.arange(0, bw, _BOX_STEP)).ravel() for bh, bw in keys]
            n = np.array([len(g) for g in grids], int)
            pos = np.arange(max(n, default=0))
            self._box_count = n
            self._box_pad = (pos >= n[:, None])[:, None, :]
            k = (n * TRIM).astype(int)
            self._box_middle = ((pos >= k[:, None]) & (pos < (n - k)[:, None]))[:, None, :]
            self._box_kept = np.maximum(n - 2 * k, 1)[:, None]
            self._box_grid = np.zeros((len(keys), len(pos)), np.intp)  # padding: the box's first sample
            for j, g in enumerate(grids):
                self._box_grid[j, :len(g)] = g
        index = self._box_grid + np.array(bases, np.intp)[:, None]
        self._box_flat = 2 * index[:, None, :] + np.arange(2)[None, :, None]  # (n, 2, longest)

    def background_texture(self, image: np.ndarray) -> float:
        """Fraction of the background's sample points with some texture (|gradient| ≥ 2 grey/px).

        Optical flow cannot see motion in a flat wall: below ~20 % the camera's motion is
        guesswork.
        """
        if self._bg is None:
            return 0.0
        g = image.astype(np.float32)
        gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = np.hypot(gx, gy).reshape(-1)[self._bg]
        return float((mag >= 2.0).mean())

    def background_noise(self, prev: np.ndarray, cur: np.ndarray) -> float:
        """The picture's noise (σ, grey levels) from two frames: the median absolute
        difference at the background samples, as a normal's σ of one frame (÷ 0.6745 √2).
        A moving camera adds its motion: callers take a low percentile over frames."""
        idx = self._bg if self._bg is not None else self._all
        d = np.abs(prev.reshape(-1)[idx].astype(np.float32) - cur.reshape(-1)[idx].astype(np.float32))
        return float(np.median(d)) / (0.6745 * np.sqrt(2.0))

    def disable_camera(self) -> None:
        """Stop removing the camera's motion (a background that cannot hold it)."""
        self._bg = None

    @property
    def measures_camera(self) -> bool:
        """The camera's motion is measured (and removed)."""
        return self._bg is not None

    def background_samples(self, window_flows: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Flow at the similarity and median samples, from the flow fields computed over
        each of :attr:`background_windows` (crop flow)."""
        assert self._bg is not None
        f = np.concatenate([fl.reshape(-1, 2)[ix] for fl, ix in zip(window_flows, self._window_index)])
        return f[:: self._sim_step], f

    def __call__(self, flow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Median motion per region and the camera's.

        Parameters
        ----------
        flow : np.ndarray, shape=(h, w, 2)

        Returns
        -------
        regions : np.ndarray, shape=(n_regions, 2)
            ``(dx, dy)`` in pixels, camera motion removed.
        camera : np.ndarray, shape=(2,)
            The camera's motion at the centre of the frame.
        """
        out, self.medians = self.box_stats(flow)
        if self._bg is None:
            return self.remove(out, None, None)
        bg = np.take(flow.reshape(-1), self._bg_flat).reshape(-1, 2)
        return self.remove(out, bg[:: self._sim_step], bg)  # the similarity samples are every _sim_step-th

    def _corners(self, a: np.ndarray) -> float:
        """How far the linear part ``a`` of a camera motion (zoom, roll) moves the frame's
        corners, px (the largest component at one corner plus at the other diagonal's)."""
        h, w = self.shape
        return float(np.abs(a @ np.array([w / 2, h / 2])).max() + np.abs(a @ np.array([w / 2, -h / 2])).max())

    def box_stats(self, flow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each box's trimmed mean and median flow, camera included: what
        :func:`mean_and_median_xy` gives for each box's samples, all boxes at once.

        Parameters
        ----------
        flow : np.ndarray, shape=(h, w, 2)

        Returns
        -------
        means, medians : np.ndarray, shape=(n_regions, 2)
        """
        if not self._box_count.size:
            return np.empty((0, 2)), np.empty((0, 2))
        v = np.take(flow.reshape(-1), self._box_flat)  # (n, 2, longest)
        np.copyto(v, np.inf, where=self._box_pad)  # padding sorts last
        v.sort(axis=2)
        # The upper middle for an even count, as median_xy's partial sort gives.
        med = np.take_along_axis(v, (self._box_count // 2)[:, None, None], axis=2)[:, :, 0]
        mean = np.where(self._box_middle, v, 0.0).sum(axis=2) / self._box_kept
        return mean.astype(float), med.astype(float)

    def remove(self, out: np.ndarray, sim_flow: np.ndarray | None, bg_flow: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Take the camera's motion out of the region vectors ``out`` (in place).

        Parameters
        ----------
        out : np.ndarray, shape=(n_regions, 2)
            Each region's motion as measured.
        sim_flow, bg_flow : np.ndarray or None
            The flow at the similarity samples and at all background samples
            (:meth:`background_samples`); None when the camera is not measured.

        Returns
        -------
        regions, camera : see :meth:`__call__`
        """
        cam = self.fit(sim_flow, bg_flow)
        out -= self.camera_at
        return out, cam

    def fit(self, sim_flow: np.ndarray | None, bg_flow: np.ndarray | None) -> np.ndarray:
        """Fit the camera's motion to the background samples' flow: sets :attr:`camera_at`
        (its motion at each box's centre) and returns its shift (zeros when not measured)."""
        self.camera_at = np.zeros((len(self._slices), 2))  # the camera's motion at each box's centre
        if self._bg is None or sim_flow is None or bg_flow is None:
            return np.zeros(2)
        cam = median_xy(bg_flow).astype(float)
        if self.camera == "similarity":
            f = sim_flow
            # A still or shaking camera, the common case, first: the samples that follow
            # the median shift, fitted by least squares. Zoom and roll that move the frame's
            # corners by less than 0.1 px are the fit's noise and are left out, so that when
            # these move them by under half that, RANSAC would give the same median shift:
            # it is skipped (0.16 of the worker's 1 ms a frame on the H.264 head).
            d = f - cam.astype(np.float32)
            near = np.einsum("ij,ij->i", d, d) < _RANSAC_PX ** 2
            if near.mean() < 0.5 or self._corners(_similarity_lstsq(self._sim_pts[near], f[near])) >= 0.05:
                m, inl = cv2.estimateAffinePartial2D(self._sim_pts, self._sim_pts + f, method=cv2.RANSAC,
                                                     ransacReprojThreshold=_RANSAC_PX, maxIters=100,
                                                     confidence=0.99, refineIters=0)
                if m is None:
                    self.inliers.append(0.0)
                else:
                    near = inl.ravel().astype(bool)
                    self.inliers.append(float(near.mean()))
                    # The model is linear in its 4 parameters: least squares on RANSAC's
                    # inliers is where a Levenberg-Marquardt refinement ends, at a fifth of its cost.
                    a = _similarity_lstsq(self._sim_pts[near], f[near])
                    if self._corners(a) >= 0.1:
                        h, w = self.shape
                        cx, cy = (w - 1) / 2, (h - 1) / 2
                        rel = self._sim_pts - np.array([cx, cy], dtype=np.float32)
                        shift = median_xy(f - rel @ a.T.astype(np.float32)).astype(float)
                        self.camera_at = (self._centres - [cx, cy]) @ a.T + shift
                        return shift
            else:
                self.inliers.append(float(near.mean()))
        self.camera_at = np.broadcast_to(cam, (len(self._slices), 2)).copy()
        return cam


def _similarity_lstsq(pts: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """The linear part ``a`` (zoom and roll, ``[[s, -r], [r, s]]``) of the similarity motion
    ``flow ≈ a @ pts + t`` that fits the points best in least squares, shape=(2, 2); zeros
    for fewer than 2 points.

    Parameters
    ----------
    pts, flow : np.ndarray, shape=(n, 2)
        Positions and their motion.
    """
    n = len(pts)
    if n < 2:
        return np.zeros((2, 2))
    # One product gives every sum the fit needs: (x, y, u, v)ᵀ(x, y, u, v), centred after.
    q = np.concatenate([pts, flow], axis=1).astype(float)
    mean = q.sum(axis=0) / n
    c = q.T @ q / n - np.outer(mean, mean)
    norm = c[0, 0] + c[1, 1]
    if norm <= 0.0:
        return np.zeros((2, 2))
    s = (c[0, 2] + c[1, 3]) / norm
    r = (c[0, 3] - c[1, 2]) / norm
    return np.array([[s, -r], [r, s]])


def match_brightness(image: np.ndarray, ref_mean: float, mean: float) -> tuple[np.ndarray, float]:
    """``image`` scaled to the mean brightness of the reference frame (a gain).

    LED flicker and auto-exposure scale a whole frame's brightness from one frame to the
    next; optical flow reads that as motion. Scaling each frame to the mean of the one
    before it takes the change out (a gain, not a contrast match: a moving or zooming
    picture changes its own contrast, and that must stay). Returns the image (unchanged
    when the change is below half a grey level everywhere) and the gain applied.
    """
    gain = ref_mean / mean if mean > 1e-6 else 1.0
    if abs(gain - 1.0) * 255 < 0.5:
        return image, 1.0
    return cv2.convertScaleAbs(image, alpha=gain, beta=0.0), gain


FOLLOW: tuple[str, ...] = ("camera", "track", "none")


class BoxMover:
    """Moves the region boxes across the video.

    ``follow="camera"`` (the default when the camera's motion is removed) carries every box
    with the camera's motion at its centre, so that a pan or zoom does not slide the boxes
    off the face. ``follow="track"`` (``--track-regions``) moves each box by the median flow
    inside it, and every ``every`` frames re-anchors it where its patch of the first frame
    matches best nearby (normalised cross-correlation, insensitive to light), so that the
    sum of small flow errors cannot drift it away: for turns and nods large enough that a
    fixed box would slide off its feature.

    Parameters
    ----------
    boxes : list of Box
    shape : (int, int)
        ``(height, width)`` of the frames.
    follow : {"camera", "track", "none"}
    every : int
        Frames between re-anchorings (``track``).
    """

    def __init__(self, boxes: list[Box], shape: tuple[int, int], *, follow: str = "camera", every: int = 15) -> None:
        if follow not in FOLLOW:
            raise ValueError(f"unknown box following {follow!r}")
        self.follow = follow
        self.every = max(int(every), 1)
        self.shape = shape
        self.start = np.array([[b.x, b.y] for b in boxes], float).reshape(-1, 2)
        self.pos = self.start.copy()
        self.size = [(b.w, b.h) for b in boxes]
        h, w = shape
        self._limit = np.array([[max(w - bw, 0), max(h - bh, 0)] for bw, bh in self.size], float).reshape(-1, 2)
        self.travel = np.zeros(len(boxes))  # farthest distance from the start, px
        self.anchored = 0
        self._templates: list[tuple[np.ndarray, int]] = []
        self._frames = 0

    def first(self, image: np.ndarray) -> None:
        """Keep each box's patch of the first frame, with a margin, for re-anchoring."""
        if self.follow != "track":
            return
        for (x, y), (bw, bh) in zip(self.start.astype(int), self.size):
            pad = max(4, int(0.25 * max(bw, bh)))
            y0, x0 = max(y - pad, 0), max(x - pad, 0)
            self._templates.append((image[y0:y + bh + pad, x0:x + bw + pad].copy(), min(pad, x, y)))

    def boxes(self) -> list[Box]:
        xy = np.clip(np.round(self.pos), 0, self._limit).astype(int).tolist()
        return [Box(x, y, bw, bh) for (x, y), (bw, bh) in zip(xy, self.size)]

    def step(self, raw: np.ndarray, camera_at: np.ndarray, image: np.ndarray) -> list[Box] | None:
        """Advance by one frame pair; return the new boxes, or None when they stay put.

        Parameters
        ----------
        raw : np.ndarray, shape=(n, 2)
            Each box's median flow (camera included).
        camera_at : np.ndarray, shape=(n, 2)
            The camera's motion at each box's centre.
        image : np.ndarray
            The frame the boxes now sit on.
        """
        if self.follow == "none":
            return None
        self._frames += 1
        self.pos += raw if self.follow == "track" else camera_at
        if self.follow == "track" and self._frames % self.every == 0:
            for j, (tpl, _) in enumerate(self._templates):
                self._anchor(j, tpl, image)
        np.clip(self.pos, 0, self._limit, out=self.pos)
        self.travel = np.maximum(self.travel, np.hypot(*(self.pos - self.start).T))
        return self.boxes()

    def _anchor(self, j: int, tpl: np.ndarray, image: np.ndarray) -> None:
        th, tw = tpl.shape
        bw, bh = self.size[j]
        pad_x, pad_y = (tw - bw) // 2, (th - bh) // 2
        reach = max(bw, bh) // 2 + 4
        x, y = int(round(self.pos[j, 0])) - pad_x, int(round(self.pos[j, 1])) - pad_y
        h, w = image.shape[:2]
        x0, y0 = max(x - reach, 0), max(y - reach, 0)
        x1, y1 = min(x + tw + reach, w), min(y + th + reach, h)
        if x1 - x0 < tw or y1 - y0 < th:
            return
        score = cv2.matchTemplate(image[y0:y1, x0:x1], tpl, cv2.TM_CCOEFF_NORMED)
        _, best, _, (mx, my) = cv2.minMaxLoc(score)
        if best >= 0.6:  # a feature that deformed or left the picture keeps its flow position
            self.pos[j] = [x0 + mx + pad_x, y0 + my + pad_y]
            self.anchored += 1


@dataclass
class MotionSignals:
    """Region motion over a video, one row per pair of consecutive frames.

    Attributes
    ----------
    t : np.ndarray, shape=(m,)
        Time of each row in seconds: the midpoint of its two frames' times.
    vx, vy : np.ndarray, shape=(m, n_regions)
        Velocity in pixels per second (x right, y down), the camera's motion removed.
    camera : np.ndarray, shape=(m, 2)
        The camera's (background) velocity that was removed, pixels per second.
    names : list of str
        Region names, the columns.
    fps : float
        The header's frame rate.
    first_frame : int
        Index of the first frame read.
    times : np.ndarray, shape=(m + 1,), optional
        Time of every frame read, seconds after the video's first frame: the container's
        timestamps (``(first_frame + k) / fps`` when not given).
    regular : bool
        The frames are evenly spaced at ``1 / fps`` (to a quarter of a frame); a variable
        frame rate or dropped frames make it False, and the lag is then measured on a
        resampled, even grid.
    notes : list of str
        What the measurement noticed, for the report.
    """

    t: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    camera: np.ndarray
    names: list[str]
    fps: float
    first_frame: int = 0
    times: np.ndarray | None = None
    regular: bool = True
    notes: list[str] = field(default_factory=list)
    #: With region tracking: each box's farthest distance from where it was drawn, video px.
    travel: dict[str, float] = field(default_factory=dict)
    #: Where each box was at each frame read, relative to where it was drawn (video px),
    #: shape=(m + 1, n_regions, 2); None when the boxes stayed put.
    box_offsets: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.times is None:
            self.times = (self.first_frame + np.arange(len(self.t) + 1)) / self.fps

    @property
    def frame_times(self) -> np.ndarray:
        """Time of every frame read (seconds), shape=(m + 1,)."""
        assert self.times is not None
        return self.times

    def __len__(self) -> int:
        return len(self.t)

    @property
    def frames(self) -> int:
        """Frames read (one more than rows)."""
        return len(self.t) + 1

    def component(self, name: str) -> np.ndarray:
        """``"vx"``, ``"vy"`` or ``"magnitude"`` (speed), shape=(m, n_regions)."""
        if name == "vx":
            return self.vx
        if name == "vy":
            return self.vy
        if name == "magnitude":
            return np.hypot(self.vx, self.vy)
        raise ValueError(f"unknown component {name!r}")

    def window(self, start: float, end: float) -> np.ndarray:
        """Boolean mask of the rows with ``start <= t <= end``."""
        return (self.t >= start) & (self.t <= end)

    def even(self, fps: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Region velocities on an evenly spaced grid of frame times (for cross-correlation).

        Evenly spaced frames come back as they are. Otherwise each region's position (the
        sum of its displacements) is interpolated to times ``t0 + k / rate`` and
        differentiated again; ``rate`` is one over the median gap (a phone's nominal rate,
        which a dropped frame does not change).

        Returns
        -------
        grid : np.ndarray, shape=(n,)
            Frame times of the grid.
        velocity : np.ndarray, shape=(n − 1, n_regions, 2)
            ``(vx, vy)`` between consecutive grid times, pixels per second.
        rate : float
            Grid frames per second.
        """
        ft = self.frame_times
        v = np.stack([self.vx, self.vy], axis=-1)
        if self.regular:
            return ft, v, self.fps
        dt = np.diff(ft)
        rate = 1.0 / float(np.median(dt))
        pos = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v * dt[:, None, None], axis=0)])
        n = int(np.floor((ft[-1] - ft[0]) * rate + 1e-6)) + 1
        grid = ft[0] + np.arange(n) / rate
        flat = pos.reshape(len(ft), -1)
        gp = np.stack([np.interp(grid, ft, flat[:, j]) for j in range(flat.shape[1])], axis=1).reshape((n,) + v.shape[1:])
        return grid, np.diff(gp, axis=0) * rate, rate


#: Relative cost per pixel of a crop's flow (``crops``: variational refinement) against the
#: background's (``fine``), and the fixed cost of the camera fit (RANSAC, sampling) in
#: background pixels: measured single-threaded at 640x480 (≈ 64 and 22 ns per pixel, 0.9 ms),
#: to share a frame pair's work evenly between two threads.
_CROP_PX_COST = 3.0
_FIT_PX = 40_000


class CropFlow:
    """A frame pair's region and camera motion from flow on crops (the ``crops`` preset).

    The camera's motion is measured on the background's windows (the background box, or
    the four strips of the border band: :attr:`RegionReducer.background_windows`) with the
    "fine" settings at full scale (at half scale, or on four small patches, the camera's
    error spoilt every region's: patches test 0.024 → 0.054 and worse); each region's on a crop round its box
    (:func:`crop_windows`) with the ``crops`` settings. Every crop keeps its own DIS object (its buffers are sized once),
    and the work of a pair is shared between the calling thread and one worker (OpenCV
    releases the GIL): on crops of a few thousand pixels, DIS's own threads spend more time
    waiting for each other than computing (640x480 head on 2 quiet cores: 0.68 of a bare
    whole-frame loop's speed with them, see bench/video.py), so :meth:`run` runs OpenCV
    single-threaded and splits the crops between two threads instead.

    Each crop's DIS starts from zero: starting it from the camera's motion at its box (DIS
    takes an initial flow) cost table error on the head (0.018 → 0.020, 0.040 with 96 px
    crops) and on a zooming camera (0.13 against 0.08), and helped only 96 px crops under
    a 1.5 px shake.

    Parameters
    ----------
    reducer : RegionReducer
        Holds the background and fits the camera's motion.
    n_boxes : int
    threads : int
        1: everything in the calling thread; 2: a worker thread takes about half the work.
    """

    def __init__(self, reducer: RegionReducer, n_boxes: int, *, threads: int = 2) -> None:
        self.reducer = reducer
        self._bg_dis: list[cv2.DISOpticalFlow] = []
        self._dis = [make_dis(CROP_PRESET) for _ in range(n_boxes)]
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="crop-flow") if threads > 1 else None
        self._split: tuple[tuple[int, ...], list[int], list[int]] | None = None  # crop sizes → (worker's, ours)
        #: The regions whose crops are widened (:data:`FAST_CROP_PX`).
        self.widened = np.zeros(n_boxes, bool)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    @contextmanager
    def run(self) -> Iterator[CropFlow]:
        """Use the object with OpenCV single-threaded (restored on exit), then shut its worker down."""
        before = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            yield self
        finally:
            cv2.setNumThreads(before)
            self.close()

    def _share(self, windows: list[tuple[slice, slice, slice, slice]]) -> tuple[list[int], list[int]]:
        """The crops the worker takes (with the background) and the ones the caller takes:
        largest first to the lighter side, by :data:`_CROP_PX_COST`."""
        sizes = tuple((sy.stop - sy.start) * (sx.stop - sx.start) for sy, sx, _, _ in windows)
        if self._split is None or self._split[0] != sizes:
            load = [0.0, 0.0]
            if self.reducer.measures_camera:
                load[0] = sum((sy.stop - sy.start) * (sx.stop - sx.start) for sy, sx in self.reducer.background_windows)
                load[0] += _FIT_PX
            sides: tuple[list[int], list[int]] = ([], [])
            for j in sorted(range(len(sizes)), key=lambda j: -sizes[j]):
                k = 0 if load[0] < load[1] else 1
                sides[k].append(j)
                load[k] += _CROP_PX_COST * sizes[j]
            self._split = (sizes, sorted(sides[0]), sorted(sides[1]))
        return self._split[1], self._split[2]

    def _camera(self, prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
        reducer = self.reducer
        if not reducer.measures_camera:
            reducer.fit(None, None)
            return np.zeros(2)
        wins = reducer.background_windows
        while len(self._bg_dis) < len(wins):  # a DIS object per window: its buffers sized once
            self._bg_dis.append(make_dis(DEFAULT_PRESET))
        flows = [d.calc(np.ascontiguousarray(prev[sy, sx]), np.ascontiguousarray(cur[sy, sx]), None)  # type: ignore[call-overload]
                 for d, (sy, sx) in zip(self._bg_dis, wins)]
        return reducer.fit(*reducer.background_samples(flows))

    def _crops(self, which: list[int], windows: list[tuple[slice, slice, slice, slice]], prev: np.ndarray,
               cur: np.ndarray, out: np.ndarray) -> None:
        for j in which:
            sy, sx, by, bx = windows[j]
            f = self._dis[j].calc(np.ascontiguousarray(prev[sy, sx]), np.ascontiguousarray(cur[sy, sx]), None)  # type: ignore[call-overload]
            out[j] = mean_and_median_xy(f[by, bx].reshape(-1, 2))

    def _worker(self, which: list[int], windows: list[tuple[slice, slice, slice, slice]], prev: np.ndarray,
                cur: np.ndarray, out: np.ndarray) -> np.ndarray:
        cam = self._camera(prev, cur)
        self._crops(which, windows, prev, cur, out)
        return cam

    def __call__(self, boxes: list[Box], prev: np.ndarray, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Region motion (camera removed) and the camera's, as :meth:`RegionReducer.__call__`;
        sets the reducer's :attr:`~RegionReducer.medians` (what region tracking follows)."""
        windows = crop_windows(boxes, prev.shape[:2])
        if self.widened.any():
            wide = crop_windows(boxes, prev.shape[:2], min_long=CROP_MIN_LONG)
            windows = [w if f else n for n, w, f in zip(windows, wide, self.widened)]
        theirs, ours = self._share(windows)
        out = np.empty((len(boxes), 2, 2))  # per box: robust mean, median
        if self._pool is None:
            cam = self._worker(theirs + ours, windows, prev, cur, out)
        else:
            job = self._pool.submit(self._worker, theirs, windows, prev, cur, out)
            self._crops(ours, windows, prev, cur, out)
            cam = job.result()
        self.reducer.medians = out[:, 1].copy()
        self.widened |= np.abs(out[:, 1]).max(axis=1) >= FAST_CROP_PX
        return out[:, 0] - self.reducer.camera_at, cam


#: The DIS preset for noisy pictures (``--preset noisy``; not picked by ``auto``: it is slower).
NOISY_PRESET = "noisy"
#: Background noise (σ, grey levels between frames) above which the report says so.
NOISY_SIGMA = 3.0
#: The picture's noise is measured on every this many-th pair (a low percentile over the
#: video does not need every pair, and each costs ≈ 0.4 ms at 640x480).
_NOISE_EVERY = 4
#: Repeated frames are looked for from this rate up (phones' 60 fps modes).
_REPEAT_MIN_FPS = 45.0


def repeated_frames(diffs: np.ndarray) -> np.ndarray | None:
    """Which frames to keep when a video repeats frames (a 30 fps camera in a 60 fps file).

    Parameters
    ----------
    diffs : np.ndarray, shape=(m,)
        Mean absolute grey difference of each pair of consecutive frames.

    Returns
    -------
    np.ndarray of bool, shape=(m + 1,), or None
        None when the video shows no pattern of repeats: the pairs of one parity (every
        other pair) differ less than a third as much as the other parity's, in the median.
        Else False for each frame of the repeating parity whose pair with the one before
        differs less than the geometric mean of the two parities' medians (a re-encoded
        repeat is not quite identical; a still moment's repeats are dropped too, which
        changes nothing: the motion is summed over the frames dropped).
    """
    if len(diffs) < 20:
        return None
    a, b = float(np.median(diffs[0::2])), float(np.median(diffs[1::2]))
    lo, hi = min(a, b), max(a, b)
    if hi <= 0 or lo >= hi / 3:
        return None
    keep = np.ones(len(diffs) + 1, bool)
    low = np.zeros(len(diffs), bool)
    low[0 if a <= b else 1::2] = True  # only the repeating parity: a still moment keeps its frames
    keep[1:] = ~(low & (diffs < np.sqrt(max(lo, 1e-6) * hi)))
    return keep


def _merge_pairs(rows: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Per-pair displacements between the kept frames only (sums over the dropped ones)."""
    pos = np.concatenate([np.zeros((1,) + rows.shape[1:]), np.cumsum(rows, axis=0)])
    return np.diff(pos[keep], axis=0)


#: Weights of a frame's lines in :func:`blend_fields`: each line half, its two neighbours (of
#: the other field) a quarter each.
_BLEND = np.array([0.25, 0.5, 0.25])


def blend_fields(img: np.ndarray) -> np.ndarray:
    """An interlaced frame's two fields blended into one picture: a vertical [1, 2, 1] / 4
    filter, which is the mean of the two fields with each one's missing lines interpolated
    from its own lines. It shows the frame's mean instant, a quarter of a frame after the
    first field's (callers shift its time by that), without the combs a moving edge has in
    the woven frame and with the vertical detail of both fields: on the head 30i, H.264
    crf 18, table error 0.141 against 0.142 woven, 0.166–0.177 on the first field alone
    (line-doubled), 0.162 for the bare loop; lossless 30i 0.047 against 0.063 woven and
    0.136 on the first field (bench/video.py --variants)."""
    return cv2.sepFilter2D(img, -1, np.ones(1), _BLEND, borderType=cv2.BORDER_REFLECT_101)


def box_gradients(img: np.ndarray, boxes: list[Box]) -> np.ndarray:
    """Each box's mean squared grey gradient, across x and along y, shape=(n_boxes, 2)."""
    out = np.empty((len(boxes), 2))
    for j, b in enumerate(boxes):
        crop = img[max(b.y, 0):b.y + b.h, max(b.x, 0):b.x + b.w]
        if crop.size < 9:
            out[j] = np.nan
            continue
        gx, gy = cv2.spatialGradient(crop)
        out[j] = cv2.norm(gx, cv2.NORM_L2SQR) / crop.size, cv2.norm(gy, cv2.NORM_L2SQR) / crop.size
    return out


#: A region must move at least this much between frames (px, std) to show motion blur.
BLUR_MIN_PX = 0.5
#: Partial correlation of vertical sharpness with speed, below which blur is reported.
BLUR_R = -0.4


def motion_blur(grads: np.ndarray, vy: np.ndarray) -> tuple[int, float] | None:
    """Whether the fastest region's picture softens with its speed: motion blur.

    A long exposure smears an edge along its motion by the distance moved while the
    shutter is open, so the region's gradient along the motion (here y, the strings'
    direction) drops against the one across it when it moves fast. Its pose changes the
    ratio too (a stretched chin), so the ratio is compared with the speed with the
    position held (a cubic in the position taken out of both). On the head: r −0.56 /
    −0.61 with a 3-frame exposure (H.264 / lossless), −0.21 interlaced (its blended
    fields), −0.01 … +0.08 on the other variants.

    Parameters
    ----------
    grads : np.ndarray, shape=(m + 1, n_regions, 2)
        :func:`box_gradients` of every frame.
    vy : np.ndarray, shape=(m, n_regions)
        Each region's vertical motion between frames (px per frame).

    Returns
    -------
    (int, float) or None
        The region and its partial correlation when below :data:`BLUR_R`.
    """
    m = len(vy)
    if m < 30 or grads.shape[0] != m + 1:
        return None
    j = int(np.argmax(vy.std(axis=0)))
    if vy[:, j].std() < BLUR_MIN_PX:
        return None
    gx, gy = grads[:, j, 0], grads[:, j, 1]
    if not (np.isfinite(gx).all() and np.isfinite(gy).all()) or (gx <= 0).any() or (gy <= 0).any():
        return None
    pos = np.concatenate([[0.0], np.cumsum(vy[:, j])])
    speed = np.zeros(m + 1)
    speed[1:] += np.abs(vy[:, j])
    speed[:-1] += np.abs(vy[:, j])
    speed[1:-1] /= 2
    z = (pos - pos.mean()) / (pos.std() or 1.0)
    held = np.stack([np.ones(m + 1), z, z ** 2, z ** 3], axis=1)

    def residual(y: np.ndarray) -> np.ndarray:
        return y - held @ np.linalg.lstsq(held, y, rcond=None)[0]

    a, b = residual(np.log(gy / gx)), residual(speed)
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    r = float((a * b).sum() / den) if den > 0 else 0.0
    return (j, r) if r <= BLUR_R else None


def measure_motion(
    info: VideoInfo,
    regions: Regions,
    *,
    method: str = "dis",
    preset: str = DEFAULT_PRESET,
    first: int = 0,
    last: int | None = None,
    scale: float = 1.0,
    remove_camera: bool = True,
    camera: str = "similarity",
    normalise: bool = True,
    follow: str | None = None,
    track_every: int = 15,
    deinterlace: bool = True,
    on_frame: Callable[[int], None] | None = None,
) -> MotionSignals:
    """Stream a video and measure every region's motion.

    Parameters
    ----------
    info : VideoInfo
    regions : Regions
        Boxes already fitted to the video's frame size.
    method, preset : str
        See :func:`make_flow`; DIS with :data:`CROP_PRESET` computes the flow on crops
        around the boxes (:data:`CROP_MARGIN`) and on the background's windows, not on the
        whole frame (:class:`CropFlow`).
    first, last : int
        Frame span to read (inclusive; ``last=None``: to the end).
    scale : float
        Compute flow on frames resized by this factor (faster for big videos); velocities
        are still given in the video's own pixels.
    remove_camera : bool
        Subtract the background's motion.
    camera : {"similarity", "translation"}
        The camera's motion model (see :class:`RegionReducer`).
    normalise : bool
        Match each frame's brightness to the one before it (:func:`match_brightness`).
    follow : {"camera", "track", "none"}, optional
        How the boxes move (:class:`BoxMover`); default "camera" when the camera's motion is
        removed, else "none".
    track_every : int
        Frames between re-anchorings with ``follow="track"``.
    deinterlace : bool
        An interlaced video (its container says so: :func:`~animatronic.analysis.video.field_order`)
        is measured on its frames' two fields blended (:func:`blend_fields`), each frame's
        time a quarter of a frame after the container's (the mean of its fields'). Frames that
        repeat the one before in a video of 45 fps or more (:func:`repeated_frames`) are
        always dropped.
    on_frame : callable, optional
        Called with the index of every frame read (for a progress bar).

    Raises
    ------
    UserError
        Fewer than two frames in the span.
    """
    crops = method == "dis" and preset == CROP_PRESET
    h = max(int(round(info.height * scale)), 1)
    w = max(int(round(info.width * scale)), 1)
    boxes = [r.box.scaled(scale, scale) for r in regions.regions]
    bg = regions.background.scaled(scale, scale) if regions.background else None
    # The container's field order comes from ffprobe, a process that takes 0.1-0.15 s to
    # start (a tenth of a 10 s clip's analysis): it runs beside the frame loop, which reads
    # the frames as progressive until it answers, and starts again blending the fields in
    # the rare video it says is interlaced.
    order: str | None = None
    probe: Future[str | None] | None = None
    told = [-1]  # the last frame reported: a loop that starts again does not count its frames twice

    def progress(i: int) -> None:
        if on_frame is not None and i > told[0]:
            told[0] = i
            on_frame(i)
    if deinterlace:
        one = ThreadPoolExecutor(1, thread_name_prefix="probe")
        probe = one.submit(field_order, info.path)
        one.shutdown(wait=False)  # its thread ends with the probe
    while True:
        flow_fn = None if crops else make_flow(method, preset=preset)
        reducer = RegionReducer(boxes, (h, w), background=bg, remove_camera=remove_camera, camera=camera)
        mover = BoxMover(boxes, (h, w), follow=follow or ("camera" if remove_camera else "none"), every=track_every)
        crop_flow = CropFlow(reducer, len(boxes), threads=min(os.cpu_count() or 1, 2)) if crops else None
        # Whole-frame flow: a worker reduces pair k's flow (region means, the camera's fit,
        # the boxes' moves) while the next flow is computed (see the README's speed on
        # H.264, HEVC, VP9). Crop flow needs the boxes' moves before it computes: in line.
        pool = ThreadPoolExecutor(1, thread_name_prefix="flow-reduce") \
            if crop_flow is None and (os.cpu_count() or 1) > 1 else None
        try:
            with crop_flow.run() if crop_flow is not None else nullcontext(), pool if pool is not None else nullcontext():
                return _measure(info, regions, crop_flow, flow_fn, reducer, mover, boxes, bg, scale=scale,
                                first=first, last=last, remove_camera=remove_camera, normalise=normalise,
                                order=order, probe=probe, on_frame=progress,
                                preset=preset if method == "dis" else None, pool=pool)
        except _Interlaced as late:
            order, probe = late.order, None


class _Interlaced(Exception):
    """ffprobe said "interlaced" after the frame loop had begun reading the frames as they are."""

    def __init__(self, order: str) -> None:
        super().__init__(order)
        self.order = order


def _measure(info: VideoInfo, regions: Regions, crop_flow: CropFlow | None, flow_fn: FlowFn | None,
             reducer: RegionReducer, mover: BoxMover, boxes: list[Box], bg: Box | None, *, scale: float, first: int,
             last: int | None, remove_camera: bool, normalise: bool, order: str | None,
             probe: Future[str | None] | None, on_frame: Callable[[int], None] | None, preset: str | None = None,
             pool: ThreadPoolExecutor | None = None) -> MotionSignals:
    """The frame loop of :func:`measure_motion`; with ``pool``, each whole-frame flow is
    reduced in its worker while the loop computes the next one."""
    capacity = max((last if last is not None else info.frame_count) - first, 16)
    rows = np.empty((capacity, len(boxes), 2))
    cams = np.empty((capacity, 2))
    times: list[float] = []
    index: list[int] = []
    notes: list[str] = []
    offsets = [np.zeros((len(boxes), 2))]
    m = 0
    prev: np.ndarray | None = None
    pending: Future[None] | None = None  # the worker's reduction of the last pair

    def follow(img: np.ndarray) -> None:
        # A tracked box follows its feature: the median motion in it (the mean is the
        # box's motion, which a chin stretching below a lip is not).
        nonlocal boxes
        moved = mover.step(reducer.medians, reducer.camera_at, img)
        if moved is not None:
            if moved != boxes:  # (a box moves by whole pixels: most frames none does)
                boxes = moved
                reducer.set_boxes(moved)
            offsets.append(mover.pos - mover.start)

    def after_pair(k: int, img: np.ndarray, prev: np.ndarray, cur: np.ndarray) -> None:
        # What the report needs of each frame, on the boxes as they now sit on it.
        follow(img)
        grads.append(box_gradients(img, boxes))
        if k % _NOISE_EVERY == 0:
            # On the brightness-matched pair: flicker is light that changes, not noise
            # (read on the raw pair, ±10 % LED flicker said σ ≈ 5-6).
            noise.append(reducer.background_noise(prev, cur))

    def reduce_pair(k: int, flow: np.ndarray, img: np.ndarray, prev: np.ndarray, cur: np.ndarray) -> None:
        rows[k], cams[k] = reducer(flow)
        after_pair(k, img, prev, cur)

    ready: tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None  # a flow not yet reduced

    def hand_over() -> None:
        # Reduce the last flow: in the worker (in order: the boxes may have moved), or here.
        nonlocal pending, ready
        if ready is None:
            return
        if pending is not None:
            pending.result()
        if pool is not None:
            pending = pool.submit(reduce_pair, *ready)
        else:
            pending = None
            reduce_pair(*ready)
        ready = None
    prev_stats = 0.0
    light = [0, 0.0]  # pairs matched, largest change of gain
    fields = order in ("top", "bottom")

    def settle(wait: bool) -> None:
        # The field order, once ffprobe has said it: frames read unblended are read again.
        nonlocal probe, fields, order
        if probe is None or not (wait or probe.done()):
            return
        said, probe = probe.result(), None
        if said in ("top", "bottom"):
            if times:
                raise _Interlaced(said)
            order, fields = said, True
    dedup = info.fps >= _REPEAT_MIN_FPS
    diffs: list[float] = []  # mean |difference| of each pair (repeated frames)
    noise: list[float] = []  # the picture's noise on the background, per pair
    grads: list[np.ndarray] = []  # per frame: each box's mean squared gradient across and along y
    # Whole-frame flow at full size keeps both cores busy (OpenCV's threads, the worker):
    # FFmpeg's own decoding threads beside it slowed the loop (H.264 head, ULTRAFAST: 0.76 →
    # 0.81 of the bare loop's speed with one). Crops and small scales are decode-bound.
    threads = 1 if crop_flow is None and scale == 1.0 else None
    for i, ts, img in iter_timed_frames(info, first=first, last=last, scale=scale, decoder_threads=threads):
        settle(False)
        if fields:
            img = blend_fields(img)
        if dedup and prev is not None:
            diffs.append(cv2.norm(prev, img, cv2.NORM_L1) / img.size)
        stats = float(cv2.mean(img)[0])
        if prev is None:
            grads.append(box_gradients(img, boxes))
            mover.first(img)
            if remove_camera:
                texture = reducer.background_texture(img)
                if texture < 0.2:
                    where = {"box": "the [background] box", "border": "the frame's border outside the regions"}.get(
                        reducer.background_kind, "the frame outside the regions")
                    notes.append(
                        f"camera motion not removed: {where} is too uniform to measure it by (only "
                        f"{100 * texture:.0f} % of it has texture); give a [background] box on a textured, "
                        "still part of the scene")
                    reducer.disable_camera()
        else:
            if m == len(rows):  # headers can undercount: grow
                if pending is not None:  # (its job writes into the rows)
                    pending.result()
                    pending = None
                rows = np.concatenate([rows, np.empty_like(rows)])
                cams = np.concatenate([cams, np.empty_like(cams)])
            cur = img
            if normalise:
                cur, gain = match_brightness(img, prev_stats, stats)
                if gain != 1.0:
                    light[0] += 1
                    light[1] = max(light[1], abs(gain - 1.0))
            if crop_flow is not None:
                rows[m], cams[m] = crop_flow(boxes, prev, cur)
                after_pair(m, img, prev, cur)
            else:
                assert flow_fn is not None
                # The last pair goes to the worker only now, once this frame is read and
                # matched: every call the loop makes between two flows would wait for the
                # GIL while the worker holds it (H.264 head: 0.6 ms a frame of cv2.mean).
                hand_over()
                ready = (m, flow_fn(prev, cur), img, prev, cur)
            m += 1
        prev, prev_stats = img, stats
        times.append(ts)
        index.append(i)
        if on_frame is not None:
            on_frame(i)
    hand_over()
    if pending is not None:
        pending.result()
    settle(True)
    if fields:
        notes.insert(0, f"interlaced video ({order} field first, as its container says): each frame's two fields "
                     "(1/2 frame apart in time) blended and timed at their mean instant, 1/4 frame after the "
                     "frame's timestamp")
    sigma = float(np.percentile(noise, 10)) if noise else 0.0
    if sigma >= NOISY_SIGMA:
        notes.append(
            f"noisy picture: grey levels on the background vary by σ ≈ {sigma:.1f} from frame to frame (low light, "
            "a high ISO); the flow of regions that move less than a pixel between frames drowns in it, and their "
            "correlations can be off by 0.1 (the README's limits): more light, or a camera that denoises"
            + ("" if preset in (NOISY_PRESET, None) else
               f", or --preset {NOISY_PRESET} (flow that averages the noise out, at about 2.5x the time)"))
    blur = motion_blur(np.array(grads), rows[:m, :, 1])
    if blur is not None:
        name, r = regions.names[blur[0]], blur[1]
        notes.append(
            f"motion blur: region {name}'s picture softens along its motion the faster it moves (r = {r:.2f}, its "
            "position held), as a long exposure does; the flow then reads the motion averaged over the exposure, and "
            "the correlations can be off by 0.1 (the README's limits): more light, or a shorter shutter")
    if light[0] and light[1] > 0.01:
        notes.append(
            f"brightness changed between frames in {light[0]} of {m} pairs (by up to {100 * light[1]:.1f} %: "
            "flicker or auto-exposure); each frame was scaled to the mean of the one before it before the flow")
    if reducer.inliers:
        held = float(np.median(reducer.inliers))
        if held < 0.5:
            notes.append(
                f"only {100 * held:.0f} % of the background follows one camera motion (median over frames): "
                "it may hold moving parts (give a [background] box on a still part of the scene); "
                "the camera's motion was fitted to that part")
    if m < 1:
        raise UserError(
            "need at least two frames for optical flow" + (f" (from frame {first})" if first else ""), file=info.path
        )
    if mover.follow == "track":
        far = ", ".join(f"{n} {d / scale:.0f}" for n, d in zip(regions.names, mover.travel))
        notes.append(f"regions tracked (re-anchored every {mover.every} frames, {mover.anchored} times): "
                     f"farthest from the drawn box, px: {far}")
    elif mover.follow == "camera" and mover.travel.max() / scale >= 1.0:
        notes.append(f"boxes carried with the camera's motion, up to {mover.travel.max() / scale:.0f} px")
    fps = info.fps
    rows, cams = rows[:m], cams[:m]
    times_a, index_a = np.array(times), np.array(index)
    box_off = np.array(offsets) / scale if mover.follow != "none" else None
    keep = repeated_frames(np.array(diffs)) if dedup else None
    if keep is not None and keep.sum() >= 3:
        # Drop each repeat and add its two pairs' displacements: the motion from the frame
        # before it to the frame after it, at the times the pictures were taken.
        dropped = int((~keep).sum())
        rows = _merge_pairs(rows, keep)
        cams = _merge_pairs(cams, keep)
        times_a, index_a = times_a[keep], index_a[keep]
        if box_off is not None and len(box_off) == len(keep):
            box_off = box_off[keep]
        if dropped >= 0.4 * len(keep):
            fps = info.fps / 2  # every other frame repeated: the camera's own rate
        notes.append(f"{dropped} of {len(keep)} frames repeat the one before (a camera that delivers fewer frames "
                     f"than the {info.fps:g} fps the video says): dropped, the motion measured between the "
                     f"frames that remain ({fps:g} fps)")
        m = len(rows)
    ft, regular, note = frame_times_or_nominal(times_a, index_a, fps)
    if fields:
        ft = ft + 0.25 / info.fps  # a blended frame shows the mean instant of its two fields
    # Pixels per frame on the resized image → video pixels per second: by the frame rate
    # when the frames are evenly spaced (timestamps rounded to 1 ms would add jitter), by
    # each pair's own gap when they are not.
    per_s = (np.full((m, 1), fps) if regular else (1.0 / np.diff(ft))[:, None]) / scale
    return MotionSignals(
        t=0.5 * (ft[1:] + ft[:-1]),
        vx=rows[:, :, 0] * per_s,
        vy=rows[:, :, 1] * per_s,
        camera=cams * per_s,
        names=regions.names,
        fps=fps,
        first_frame=first,
        times=ft,
        regular=regular,
        notes=([note] if note else []) + notes,
        travel={n: float(d / scale) for n, d in zip(regions.names, mover.travel)} if mover.follow == "track" else {},
        box_offsets=box_off,
    )
