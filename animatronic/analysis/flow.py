"""Dense optical flow, reduced to one motion vector per region per frame pair.

For every pair of consecutive frames, OpenCV computes a dense flow field (DIS by default,
Farneback on request). Each region's motion is the *median* flow inside its box (robust to
the few pixels that the flow gets wrong, and to a box that overlaps still background).
The camera's motion is the median flow over the background — the ``[background]`` box of
the regions file, or else the frame outside all regions, sampled on a sparse grid — and is
subtracted from every region, so that a shaking camera does not make every region look
alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from animatronic.analysis.regions import Box, Regions
from animatronic.analysis.video import VideoInfo, frame_times_or_nominal, iter_timed_frames
from animatronic.errors import UserError

__all__ = ["METHODS", "PRESETS", "DEFAULT_PRESET", "make_dis", "median_xy", "MotionSignals", "make_flow", "RegionReducer", "measure_motion",
           "CAMERA_MODELS", "match_brightness", "auto_preset", "LOSSY_PRESET", "BoxMover", "FOLLOW"]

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
}
DEFAULT_PRESET = "fine"
#: The preset for H.264, HEVC, VP9 and AV1 video: "fine" reads the encoder's artefacts in
#: small boxes as motion and came out further from the truth than a bare ULTRAFAST loop on
#: every such variant of the head; OpenCV's "fast" was closer on H.264 crf 18 and VP9 but
#: twice as far on HEVC; "ultrafast" is the bare loop's own flow (so never worse than it but
#: for what the camera model and brightness match add) at the bare loop's speed
#: (bench/video.py --variants). On MPEG-4 part 2 (mp4v) and lossless video "fine" stays
#: better (tests/test_analysis_synthetic.py).
LOSSY_PRESET = "ultrafast"


def auto_preset(modern_codec: bool) -> str:
    """The DIS preset ``--preset auto`` picks: :data:`LOSSY_PRESET` for H.264/HEVC/VP9/AV1."""
    return LOSSY_PRESET if modern_codec else DEFAULT_PRESET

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
    preset : {"fine", "ultrafast", "fast", "medium"}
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


CAMERA_MODELS: tuple[str, ...] = ("similarity", "translation")

#: Background points fitted per frame by the similarity model: RANSAC's cost grows with
#: them, and 1500 spread over the background pin 4 parameters to ~0.01 px.
_SIMILARITY_SAMPLES = 1_500
#: RANSAC inlier threshold (px): a background point "follows the camera" within this.
_RANSAC_PX = 0.5


class RegionReducer:
    """Turns a dense flow field into per-region median vectors and the camera's motion.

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
        Where the camera's motion is measured; None: everywhere outside the boxes.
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
        self.set_boxes(boxes)
        self.remove_camera = remove_camera
        self._bg: np.ndarray | None = None
        self.inliers: list[float] = []  # fraction of background points that follow the fit, per frame
        if remove_camera:
            mask = np.zeros((h, w), bool)
            if background is not None:
                mask[background.y:background.y + background.h, background.x:background.x + background.w] = True
            else:
                mask[:] = True
                for sy, sx in self._slices:
                    mask[sy, sx] = False
            idx = np.flatnonzero(mask)
            if len(idx) > _BACKGROUND_SAMPLES:
                idx = idx[:: int(np.ceil(len(idx) / _BACKGROUND_SAMPLES))]
            # Too little background to judge the camera by: leave the motion as measured.
            self._bg = idx if len(idx) >= 64 else None
        if self._bg is not None:
            sub = self._bg[:: max(len(self._bg) // _SIMILARITY_SAMPLES, 1)]
            self._sim_idx = sub
            self._sim_pts = np.stack([sub % w, sub // w], axis=1).astype(np.float32)

    def set_boxes(self, boxes: list[Box]) -> None:
        """Move the region boxes (region tracking); the background stays as it was set."""
        self._slices = [(slice(b.y, b.y + b.h), slice(b.x, b.x + b.w)) for b in boxes]
        self._centres = np.array([[b.x + (b.w - 1) / 2, b.y + (b.h - 1) / 2] for b in boxes], float).reshape(-1, 2)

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

    def disable_camera(self) -> None:
        """Stop removing the camera's motion (a background that cannot hold it)."""
        self._bg = None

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
        out = np.empty((len(self._slices), 2))
        for i, (sy, sx) in enumerate(self._slices):
            out[i] = median_xy(flow[sy, sx].reshape(-1, 2))
        cam = np.zeros(2)
        self.camera_at = np.zeros((len(self._slices), 2))  # the camera's motion at each box's centre
        if self._bg is None:
            return out, cam
        flat = flow.reshape(-1, 2)
        if self.camera == "similarity":
            f = flat[self._sim_idx]
            m, inl = cv2.estimateAffinePartial2D(self._sim_pts, self._sim_pts + f, method=cv2.RANSAC,
                                                 ransacReprojThreshold=_RANSAC_PX, maxIters=100,
                                                 confidence=0.99, refineIters=5)
            self.inliers.append(float(inl.mean()) if m is not None else 0.0)
            if m is not None:
                a = m[:, :2] - np.eye(2)
                h, w = self.shape
                # Zoom and roll that move the frame's corners by less than 0.1 px are the fit's
                # noise: leave them out (a still or shaking camera gets the median shift).
                if float(np.abs(a @ np.array([w / 2, h / 2])).max() + np.abs(a @ np.array([w / 2, -h / 2])).max()) >= 0.1:
                    cx, cy = (w - 1) / 2, (h - 1) / 2
                    rel = self._sim_pts - np.array([cx, cy], dtype=np.float32)
                    shift = median_xy(f - rel @ a.T.astype(np.float32)).astype(float)
                    self.camera_at = (self._centres - [cx, cy]) @ a.T + shift
                    out -= self.camera_at
                    return out, shift
        cam = median_xy(flat[self._bg]).astype(float)
        self.camera_at = np.broadcast_to(cam, out.shape).copy()
        out -= cam
        return out, cam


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
        h, w = self.shape
        out = []
        for (x, y), (bw, bh) in zip(self.pos, self.size):
            xi = int(np.clip(round(x), 0, max(w - bw, 0)))
            yi = int(np.clip(round(y), 0, max(h - bh, 0)))
            out.append(Box(xi, yi, bw, bh))
        return out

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
        h, w = self.shape
        if self.follow == "track" and self._frames % self.every == 0:
            for j, (tpl, _) in enumerate(self._templates):
                self._anchor(j, tpl, image)
        for j, (bw, bh) in enumerate(self.size):
            self.pos[j] = np.clip(self.pos[j], 0, [max(w - bw, 0), max(h - bh, 0)])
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
    on_frame: Callable[[int], None] | None = None,
) -> MotionSignals:
    """Stream a video and measure every region's motion.

    Parameters
    ----------
    info : VideoInfo
    regions : Regions
        Boxes already fitted to the video's frame size.
    method, preset : str
        See :func:`make_flow`.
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
    on_frame : callable, optional
        Called with the index of every frame read (for a progress bar).

    Raises
    ------
    UserError
        Fewer than two frames in the span.
    """
    flow_fn = make_flow(method, preset=preset)
    h = max(int(round(info.height * scale)), 1)
    w = max(int(round(info.width * scale)), 1)
    boxes = [r.box.scaled(scale, scale) for r in regions.regions]
    bg = regions.background.scaled(scale, scale) if regions.background else None
    reducer = RegionReducer(boxes, (h, w), background=bg, remove_camera=remove_camera, camera=camera)
    mover = BoxMover(boxes, (h, w), follow=follow or ("camera" if remove_camera else "none"), every=track_every)
    capacity = max((last if last is not None else info.frame_count) - first, 16)
    rows = np.empty((capacity, len(boxes), 2))
    cams = np.empty((capacity, 2))
    times: list[float] = []
    index: list[int] = []
    notes: list[str] = []
    offsets = [np.zeros((len(boxes), 2))]
    m = 0
    prev: np.ndarray | None = None
    prev_stats = 0.0
    light = [0, 0.0]  # pairs matched, largest change of gain
    for i, ts, img in iter_timed_frames(info, first=first, last=last, scale=scale):
        stats = float(cv2.mean(img)[0])
        if prev is None:
            mover.first(img)
            if remove_camera:
                texture = reducer.background_texture(img)
                if texture < 0.2:
                    where = "the [background] box" if bg is not None else "the frame outside the regions"
                    notes.append(
                        f"camera motion not removed: {where} is too uniform to measure it by (only "
                        f"{100 * texture:.0f} % of it has texture); give a [background] box on a textured, "
                        "still part of the scene")
                    reducer.disable_camera()
        else:
            if m == len(rows):  # headers can undercount: grow
                rows = np.concatenate([rows, np.empty_like(rows)])
                cams = np.concatenate([cams, np.empty_like(cams)])
            cur = img
            if normalise:
                cur, gain = match_brightness(img, prev_stats, stats)
                if gain != 1.0:
                    light[0] += 1
                    light[1] = max(light[1], abs(gain - 1.0))
            rows[m], cams[m] = reducer(flow_fn(prev, cur))
            moved = mover.step(rows[m] + reducer.camera_at, reducer.camera_at, img)
            if moved is not None:
                reducer.set_boxes(moved)
                offsets.append(mover.pos - mover.start)
            m += 1
        prev, prev_stats = img, stats
        times.append(ts)
        index.append(i)
        if on_frame is not None:
            on_frame(i)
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
    ft, regular, note = frame_times_or_nominal(np.array(times), np.array(index), info.fps)
    # Pixels per frame on the resized image → video pixels per second: by the frame rate
    # when the frames are evenly spaced (timestamps rounded to 1 ms would add jitter), by
    # each pair's own gap when they are not.
    per_s = (np.full((m, 1), info.fps) if regular else (1.0 / np.diff(ft))[:, None]) / scale
    return MotionSignals(
        t=0.5 * (ft[1:] + ft[:-1]),
        vx=rows[:m, :, 0] * per_s,
        vy=rows[:m, :, 1] * per_s,
        camera=cams[:m] * per_s,
        names=regions.names,
        fps=info.fps,
        first_frame=first,
        times=ft,
        regular=regular,
        notes=([note] if note else []) + notes,
        travel={n: float(d / scale) for n, d in zip(regions.names, mover.travel)} if mover.follow == "track" else {},
        box_offsets=np.array(offsets) / scale if mover.follow != "none" else None,
    )
