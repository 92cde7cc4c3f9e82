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

__all__ = ["METHODS", "PRESETS", "DEFAULT_PRESET", "make_dis", "median_xy", "MotionSignals", "make_flow", "RegionReducer", "measure_motion"]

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

#: Background pixels sampled per frame for the camera's motion: a sparse grid is enough
#: for a median (its standard error is ~2 % of the spread) and costs ~0.05 ms, not ~0.8 ms
#: for 20 000 samples.
_BACKGROUND_SAMPLES = 4_000

FlowFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def make_dis(preset: str = DEFAULT_PRESET) -> cv2.DISOpticalFlow:
    """An OpenCV DIS optical-flow object with the settings of :data:`PRESETS` ``[preset]``."""
    base, settings = PRESETS[preset]
    dis = cv2.DISOpticalFlow_create(base)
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
        return lambda a, b: dis.calc(a, b, None)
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


class RegionReducer:
    """Turns a dense flow field into per-region median vectors and the camera's motion.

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
    """

    def __init__(self, boxes: list[Box], shape: tuple[int, int], *, background: Box | None = None,
                 remove_camera: bool = True) -> None:
        h, w = shape
        self._slices = [(slice(b.y, b.y + b.h), slice(b.x, b.x + b.w)) for b in boxes]
        self.remove_camera = remove_camera
        self._bg: np.ndarray | None = None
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
        """
        out = np.empty((len(self._slices), 2))
        for i, (sy, sx) in enumerate(self._slices):
            out[i] = median_xy(flow[sy, sx].reshape(-1, 2))
        cam = np.zeros(2)
        if self._bg is not None:
            cam = median_xy(flow.reshape(-1, 2)[self._bg]).astype(float)
            out -= cam
        return out, cam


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
    reducer = RegionReducer(boxes, (h, w), background=bg, remove_camera=remove_camera)
    capacity = max((last if last is not None else info.frame_count) - first, 16)
    rows = np.empty((capacity, len(boxes), 2))
    cams = np.empty((capacity, 2))
    times: list[float] = []
    index: list[int] = []
    m = 0
    prev = None
    for i, ts, img in iter_timed_frames(info, first=first, last=last, scale=scale):
        if prev is not None:
            if m == len(rows):  # headers can undercount: grow
                rows = np.concatenate([rows, np.empty_like(rows)])
                cams = np.concatenate([cams, np.empty_like(cams)])
            rows[m], cams[m] = reducer(flow_fn(prev, img))
            m += 1
        prev = img
        times.append(ts)
        index.append(i)
        if on_frame is not None:
            on_frame(i)
    if m < 1:
        raise UserError(
            "need at least two frames for optical flow" + (f" (from frame {first})" if first else ""), file=info.path
        )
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
        notes=[note] if note else [],
    )
