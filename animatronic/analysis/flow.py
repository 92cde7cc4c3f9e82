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
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from animatronic.analysis.regions import Box, Regions
from animatronic.analysis.video import VideoInfo, iter_frames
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
        Time of each row in seconds: the midpoint of its two frames, ``(k - ½) / fps``.
    vx, vy : np.ndarray, shape=(m, n_regions)
        Velocity in pixels per second (x right, y down), the camera's motion removed.
    camera : np.ndarray, shape=(m, 2)
        The camera's (background) velocity that was removed, pixels per second.
    names : list of str
        Region names, the columns.
    fps : float
    first_frame : int
        Index of the first frame read.
    """

    t: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    camera: np.ndarray
    names: list[str]
    fps: float
    first_frame: int = 0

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
    m = 0
    prev = None
    for i, img in iter_frames(info, first=first, last=last, scale=scale):
        if prev is not None:
            if m == len(rows):  # headers can undercount: grow
                rows = np.concatenate([rows, np.empty_like(rows)])
                cams = np.concatenate([cams, np.empty_like(cams)])
            rows[m], cams[m] = reducer(flow_fn(prev, img))
            m += 1
        prev = img
        if on_frame is not None:
            on_frame(i)
    if m < 1:
        raise UserError(
            "need at least two frames for optical flow" + (f" (from frame {first})" if first else ""), file=info.path
        )
    k = first + 1 + np.arange(m)
    fps_scale = info.fps / scale  # pixels per frame on the resized image → video pixels per second
    return MotionSignals(
        t=(k - 0.5) / info.fps,
        vx=rows[:m, :, 0] * fps_scale,
        vy=rows[:m, :, 1] * fps_scale,
        camera=cams[:m] * fps_scale,
        names=regions.names,
        fps=info.fps,
        first_frame=first,
    )
