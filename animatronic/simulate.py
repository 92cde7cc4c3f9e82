"""A synthetic front view of the head moving as a show commands.

The picture is the paper's head seen from the front: a stack of 50 slices drawn as a
layered, stair-stepped outline, with eyes, brows, nose and mouth, and a fine speckle on the
slices and a textured backdrop so that optical flow has something to hold. Each frame is
the rest picture warped by a smooth displacement field that is a sum of one field per
gesture, scaled by the string pulls of that instant (millimetres → pixels at a 150 mm head):

============  =====================  ===================================================
gesture       pulls (mm)             what moves
============  =====================  ===================================================
brow          (a + b) / 2            the top layers come down toward the eyes
nod           b − a                  the face moves down (forward) or up (back)
squash        (c + d) / 2            the whole head settles a little
tilt          d − c                  the head rolls about the neck (d: image left down)
turn          (f + i − g − h) / 2    the face slides sideways (clockwise: image right)
jaw           e                      chin and lower lip drop; the mouth opens; a little
                                     of it reaches the nose and cheeks (soft body)
============  =====================  ===================================================

Left and right are the robot's: its left eye (LE) and left ear (string c) are on the
right of the picture. The neck's bottom slices stay put.

The same frame times as a real camera: frame k shows the pose at ``k / fps − delay``.
:func:`head_regions` gives the six face regions (F, LE, RE, N, M, C) of the paper's
Fig. 16 for a render, with the strings that drive them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from animatronic.analysis.regions import Box, Region, Regions
from animatronic.errors import UserError
from animatronic.render import Frames

__all__ = ["HeadView", "HEAD_STRINGS", "head_regions", "pose_at", "string_delays", "simulate_video", "SimulateResult"]

#: Strings the drawing understands (the head rig's).
HEAD_STRINGS: tuple[str, ...] = tuple("abcdefghi")
N_SLICES = 50
HEAD_MM = 150.0  # the head's height, for millimetres → pixels

# Feature positions: s is the height down the head (0 top, 1 bottom of the neck), u the
# position across it (−1 .. 1 of the widest half-width; + is the picture's right).
_PROFILE_S = np.array([0.0, 0.04, 0.12, 0.25, 0.42, 0.56, 0.68, 0.78, 0.84, 0.87, 1.0])
_PROFILE_W = np.array([0.30, 0.58, 0.82, 0.95, 1.00, 0.93, 0.78, 0.56, 0.42, 0.36, 0.36])
_EYE_S, _EYE_U = 0.38, 0.40
_BROW_S = 0.31
_NOSE_S0, _NOSE_S1 = 0.41, 0.56
_MOUTH_S, _MOUTH_U = 0.655, 0.30


#: The folded head's coupling (``simulate --folded``), fitted so that the Life of Pi show
#: gives the paper's table-3 pattern (forehead–mouth ≈ 0.73, the eyes ≈ 0.88; see
#: ``bench/paper_table3.py``): a local pull spreads along the stack over ``spread`` of the
#: head's height (an exponential kernel; 25 of the 50 slices), ``coupling`` of it spread
#: (the rest stays where it was drawn), and an ear string moves its side ``ear_squash`` ×
#: as far as a rigid roll would (it squashes the slices on its side too).
FOLDED = {"spread": 0.5, "coupling": 0.9, "ear_squash": 2.4}


def _smooth(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


@dataclass
class SimulateResult:
    """What :func:`simulate_video` wrote: frame count, rate, size, seconds, whether it has
    sound, and the face regions of the drawing."""

    frames: int
    fps: float
    size: tuple[int, int]
    duration: float
    audio: bool
    regions: Regions
    #: The drawing's scale: pixels per millimetre of a 150 mm head (``tune --px-per-mm``).
    px_per_mm: float = 0.0


class HeadView:
    """The head drawn at one frame size; :meth:`frame` poses it.

    Parameters
    ----------
    width, height : int
        Frame size in pixels.
    gain : float
        Exaggerate the motion by this factor (1: true scale for a 150 mm head).
    seed : int
        Seed of the speckle textures.
    folded : bool
        Couple the slices as the folded head does (:data:`FOLDED`): a local pull (brow,
        jaw, the ears' squash) spreads along the stack of slices, and an ear string also
        squashes its side of the head. Off: each gesture moves only its part of the face.
    """

    def __init__(self, width: int, height: int, *, gain: float = 1.0, seed: int = 0, folded: bool = False) -> None:
        if width < 64 or height < 64:
            raise UserError(f"frame size {width}x{height} is too small to draw the head (at least 64x64)")
        self.width, self.height = width, height
        self.head_h = float(min(0.86 * height, 1.05 * width))
        self.half_w = 0.34 * self.head_h  # widest half-width
        self.cx = width / 2.0
        self.top = (height - self.head_h) / 2.0 + 0.02 * self.head_h
        self.px_per_mm = gain * self.head_h / HEAD_MM
        self.folded = folded
        rng = np.random.default_rng(seed)
        self.rest, self.mask = self._draw_rest(rng)
        self._bases()

    # -- geometry --------------------------------------------------------------------------

    def y_of(self, s: float) -> float:
        return self.top + s * self.head_h

    def x_of(self, u: float) -> float:
        return self.cx + u * self.half_w

    def half_width(self, s: np.ndarray | float) -> np.ndarray:
        return np.interp(s, _PROFILE_S, _PROFILE_W) * self.half_w

    # -- the rest picture ------------------------------------------------------------------

    def _speckle(self, rng: np.random.Generator, sigma: float, amp: float) -> np.ndarray:
        white = rng.standard_normal((self.height, self.width)).astype(np.float32)
        n = np.asarray(cv2.GaussianBlur(white, (0, 0), sigma))
        return n * (amp / (n.std() + 1e-6))

    def _draw_rest(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        h, w = self.height, self.width
        scale = self.head_h / 400.0
        # Backdrop: a pale, blotchy wall (texture for the camera's motion).
        img = np.empty((h, w, 3), np.float32)
        img[:] = (150, 160, 150)
        img += (self._speckle(rng, 1.2 * max(scale, 0.5), 14) + self._speckle(rng, 6 * scale + 1, 18))[..., None]

        # Slices: stacked bands, the stair-stepped outline of the layered head.
        mask = np.zeros((h, w), np.uint8)
        band = self.head_h / N_SLICES
        skin = np.array([150, 180, 220], np.float32)
        for i in range(N_SLICES):
            s = (i + 0.5) / N_SLICES
            hw = float(self.half_width(s))
            y0, y1 = int(round(self.y_of(i / N_SLICES))), int(round(self.y_of((i + 1) / N_SLICES)))
            x0, x1 = int(round(self.cx - hw)), int(round(self.cx + hw))
            shade = 1.0 + (0.05 if i % 2 else -0.05) - 0.12 * s
            img[y0:y1, x0:x1] = skin * shade
            mask[y0:y1, x0:x1] = 255
            # The edge of each slice: a darker line, and a thin rim at its ends.
            img[y0:y0 + max(1, int(band / 6)), x0:x1] = skin * shade * 0.72
            img[y0:y1, x0:x0 + max(1, int(2 * scale))] *= 0.6
            img[y0:y1, max(x1 - max(1, int(2 * scale)), x0):x1] *= 0.6
        inside = mask > 0
        img[inside] += self._speckle(rng, 1.0 * max(scale, 0.6), 16)[inside][:, None]

        def pt(s: float, u: float) -> tuple[int, int]:
            return int(round(self.x_of(u))), int(round(self.y_of(s)))

        def ax(a: float, b: float) -> tuple[int, int]:
            return max(int(round(a)), 1), max(int(round(b)), 1)

        aa = cv2.LINE_AA
        # Eyes (whites, iris, pupil) and brows.
        for side in (-1, 1):
            c = pt(_EYE_S, side * _EYE_U)
            cv2.ellipse(img, c, ax(0.16 * self.half_w, 0.035 * self.head_h), 0, 0, 360, (235, 240, 240), -1, aa)
            cv2.circle(img, c, max(int(0.03 * self.head_h), 2), (70, 90, 60), -1, aa)
            cv2.circle(img, c, max(int(0.013 * self.head_h), 1), (20, 20, 20), -1, aa)
            b0, b1 = pt(_BROW_S, side * (_EYE_U - 0.15)), pt(_BROW_S - 0.01, side * (_EYE_U + 0.15))
            cv2.line(img, b0, b1, (60, 70, 90), max(int(0.012 * self.head_h), 1), aa)
        # Nose: a shaded ridge and nostrils.
        ridge = np.array([pt(_NOSE_S0, -0.03), pt(_NOSE_S0, 0.03), pt(_NOSE_S1, 0.13), pt(_NOSE_S1, -0.13)], np.int32)
        cv2.fillConvexPoly(img, ridge, (120, 150, 190), aa)
        for side in (-1, 1):
            cv2.ellipse(img, pt(_NOSE_S1 - 0.01, side * 0.07), ax(0.035 * self.half_w, 0.009 * self.head_h),
                        0, 0, 360, (50, 60, 90), -1, aa)
        # Mouth at rest: lips around a closed line (the opening is drawn per frame).
        mc = pt(_MOUTH_S, 0.0)
        cv2.ellipse(img, mc, ax(_MOUTH_U * self.half_w, 0.03 * self.head_h), 0, 0, 360, (90, 90, 175), -1, aa)
        cv2.line(img, pt(_MOUTH_S, -_MOUTH_U * 0.95), pt(_MOUTH_S, _MOUTH_U * 0.95), (40, 30, 70),
                 max(int(0.006 * self.head_h), 1), aa)
        return np.clip(img, 0, 255).astype(np.uint8), mask

    # -- motion ----------------------------------------------------------------------------

    def _bases(self) -> None:
        """Displacement per millimetre of each gesture, in the head's bounding box."""
        h, w = self.height, self.width
        soft = cv2.GaussianBlur(self.mask.astype(np.float32) / 255.0, (0, 0), max(self.head_h / 200.0, 1.0))
        soft = np.clip(soft * 2.0, 0.0, 1.0)
        ys, xs = np.nonzero(soft > 1e-3)
        pad = 2
        self._y0, self._y1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, h)
        self._x0, self._x1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, w)
        yy, xx = np.mgrid[self._y0:self._y1, self._x0:self._x1].astype(np.float32)
        self._grid_x, self._grid_y = xx, yy
        m = soft[self._y0:self._y1, self._x0:self._x1]
        s = (yy - self.top) / self.head_h
        u = (xx - self.cx) / np.maximum(self.half_width(np.clip(s, 0, 1)), 1.0)
        k = self.px_per_mm
        head = (1.0 - _smooth(0.70, 0.92, s)) * m  # the neck's bottom slices stay put
        zero = np.zeros_like(s)
        pivot_x, pivot_y = self.cx, self.y_of(0.88)
        radius = self.half_w  # an ear string pulls its side of the head down by the pull
        jaw = 0.15 * _smooth(0.40, _MOUTH_S, s) + 0.85 * _smooth(_MOUTH_S, _MOUTH_S + 0.045, s)
        jaw = jaw * (1.0 - _smooth(0.80, 0.92, s)) * np.exp(-((u / 0.9) ** 2)) * m
        self._basis: dict[str, tuple[np.ndarray, np.ndarray]] = {
            "brow": (zero, k * (1.0 - _smooth(0.02, 0.40, s)) * m),
            "nod": (zero, k * 0.8 * head * np.clip(1.0 - s, 0, 1)),
            "squash": (zero, k * 0.2 * head),
            "tilt": (k / radius * (yy - pivot_y) * head, -k / radius * (xx - pivot_x) * head),
            "turn": (k * 1.2 * np.sqrt(np.clip(1 - u * u, 0, 1)) * head, zero),
            "jaw": (zero, k * 1.6 * jaw),
        }
        self._lip = (int(round(self.y_of(_MOUTH_S))) - self._y0, int(round(self.cx)) - self._x0)
        # The mouth's opening per mm of each gesture: the gap between the lips, from the
        # bases as drawn (the coupling below spreads motion, it does not close the mouth).
        ly, lx = self._lip
        up = max(ly - int(0.005 * self.head_h), 0)
        lo = min(ly + int(0.03 * self.head_h), m.shape[0] - 1)
        self._lip_rows = (up, lo)
        self._gap = {name: float(by[lo, lx] - by[up, lx]) for name, (_, by) in self._basis.items()}
        if self.folded:
            self._fold(soft[self._y0:self._y1, self._x0:self._x1])

    def _fold(self, soft: np.ndarray) -> None:
        """Couple the slices (:data:`FOLDED`): the local gestures' fields spread along the
        stack, an exponential kernel in the height (a slice drags its neighbours through the
        hinges and the strings threading them all); the ears' pull also squashes their side."""
        lam = FOLDED["spread"] * self.head_h
        c = FOLDED["coupling"]
        half = int(4 * lam)
        k = np.exp(-np.abs(np.arange(-half, half + 1)) / lam).astype(np.float32)
        k = (k / k.sum()).reshape(-1, 1)
        # Normalised by the head's own weight under the kernel: the edges keep their amplitude.
        weight = np.maximum(cv2.filter2D(soft, -1, k, borderType=cv2.BORDER_CONSTANT), 1e-3)

        def spread(a: np.ndarray) -> np.ndarray:
            if not a.any():
                return a
            return ((1.0 - c) * a + c * cv2.filter2D(a, -1, k, borderType=cv2.BORDER_CONSTANT) / weight * soft).astype(np.float32)

        for name in ("brow", "jaw", "squash"):
            bx, by = self._basis[name]
            self._basis[name] = (spread(bx), spread(by))
        bx, by = self._basis["tilt"]
        self._basis["tilt"] = (FOLDED["ear_squash"] * bx, FOLDED["ear_squash"] * by)

    @staticmethod
    def gestures(pulls: dict[str, float]) -> dict[str, float]:
        """Gesture amounts (mm) from string pulls (mm); missing strings are slack."""
        p = {sid: float(pulls.get(sid, 0.0)) for sid in HEAD_STRINGS}
        return {
            "brow": 0.5 * (p["a"] + p["b"]),
            "nod": p["b"] - p["a"],
            "squash": 0.5 * (p["c"] + p["d"]),
            "tilt": p["d"] - p["c"],
            "turn": 0.5 * (p["f"] + p["i"] - p["g"] - p["h"]),
            "jaw": p["e"],
        }

    def displacement(self, pulls: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Displacement field ``(dx, dy)`` in the head's box for these pulls."""
        dx = np.zeros_like(self._grid_x)
        dy = np.zeros_like(self._grid_y)
        for name, amount in self.gestures(pulls).items():
            if amount == 0.0:
                continue
            bx, by = self._basis[name]
            if bx is not None and bx.any():
                dx += np.float32(amount) * bx
            dy += np.float32(amount) * by
        return dx, dy

    def frame(self, pulls: dict[str, float]) -> np.ndarray:
        """The head posed by ``pulls`` (mm per string), as a BGR image."""
        dx, dy = self.displacement(pulls)
        # Backward map: the output pixel p shows the rest picture at p − D(p) (D is smooth
        # and small, so this is the forward warp to well under a pixel).
        crop = cv2.remap(self.rest, self._grid_x - dx, self._grid_y - dy, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT)
        out = self.rest.copy()
        out[self._y0:self._y1, self._x0:self._x1] = crop
        # The opening mouth: dark, between the displaced upper and lower lip.
        ly, lx = self._lip
        up, _ = self._lip_rows
        opening = sum(amount * self._gap[name] for name, amount in self.gestures(pulls).items())
        if opening > 0.3:
            cx = self._x0 + lx + float(dx[ly, lx])
            cy = self._y0 + ly + float(dy[up, lx]) + 0.5 * opening
            shift = 4
            cv2.ellipse(out, (int(round(cx * 16)), int(round(cy * 16))),
                        (int(round(_MOUTH_U * 0.9 * self.half_w * 16)), int(round(0.5 * opening * 16))),
                        0, 0, 360, (35, 25, 60), -1, cv2.LINE_AA, shift)
        return out

    # -- regions ---------------------------------------------------------------------------

    def regions(self) -> Regions:
        """The paper's six face regions (Fig. 16) for this frame size, and a background box."""
        side = 0.09 * self.head_h

        def box(s: float, u: float, wf: float = 1.0, hf: float = 1.0) -> Box:
            bw, bh = side * wf, side * hf
            x, y = self.x_of(u) - bw / 2, self.y_of(s) - bh / 2
            return Box(int(round(x)), int(round(y)), max(int(round(bw)), 2), max(int(round(bh)), 2))

        regs = (
            Region("F", box(0.17, 0.0, 1.6), string="b", label="forehead"),
            Region("LE", box(_EYE_S, _EYE_U, 1.3), string="c", label="left eye"),
            Region("RE", box(_EYE_S, -_EYE_U, 1.3), string="d", label="right eye"),
            Region("N", box(0.50, 0.0), label="nose"),
            Region("M", box(_MOUTH_S + 0.055, 0.0, 1.6, 0.8), string="e", label="mouth"),
            Region("C", box(0.56, -0.62), label="cheek"),
        )
        # Backdrop left of the head, if the frame has room for one.
        left = int(self.cx - self.half_w * 1.05)
        bg = None
        if left >= 24:
            m = max(int(0.02 * self.height), 2)
            bg = Box(m, m, max(left - 2 * m, 8), self.height - 2 * m)
        return Regions(regions=regs, background=bg, size=(self.width, self.height))


def head_regions(width: int, height: int) -> Regions:
    """The six face regions of :class:`HeadView` at this frame size."""
    return HeadView(width, height).regions()


def pose_at(frames: Frames, t: np.ndarray) -> np.ndarray:
    """String pulls (mm) at times ``t`` by linear interpolation of rendered frames.

    Times before the first frame hold the first pose (the rest pose, for a delay).

    Parameters
    ----------
    frames : Frames
    t : np.ndarray, shape=(n,) or (n, n_strings)
        One time per frame, or one per frame and string (a delay per string).

    Returns
    -------
    np.ndarray, shape=(n, n_strings)
    """
    t = np.asarray(t, dtype=float)
    k = frames.pulls.shape[1]
    if t.ndim == 1:
        return np.stack([np.interp(t, frames.t, frames.pulls[:, j]) for j in range(k)], axis=1)
    return np.stack([np.interp(t[:, j], frames.t, frames.pulls[:, j]) for j in range(k)], axis=1)


def string_delays(delay_ms: float | Mapping[str, float], strings: list[str]) -> np.ndarray:
    """The delay (ms) of each of ``strings``: one for all, or a mapping per string whose
    ``"*"`` entry (default 0) covers the strings it leaves out."""
    if isinstance(delay_ms, Mapping):
        rest = float(delay_ms.get("*", 0.0))
        return np.array([float(delay_ms.get(sid, rest)) for sid in strings])
    return np.full(len(strings), float(delay_ms))


def simulate_video(
    frames: Frames,
    out: str | os.PathLike[str],
    *,
    duration: float,
    fps: float = 30.0,
    size: tuple[int, int] = (640, 480),
    delay_ms: float | Mapping[str, float] = 0.0,
    lead_ms: float = 0.0,
    gain: float = 1.0,
    shake_px: float = 0.0,
    seed: int = 0,
    folded: bool = False,
    audio: Path | None = None,
    ffmpeg: str | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> SimulateResult:
    """Render the head moving as ``frames`` command into a video file (written atomically).

    Parameters
    ----------
    frames : Frames
        Rendered show (:func:`animatronic.pipeline.render_show`).
    out : path-like
        ``.mp4`` (mp4v), ``.avi`` (MJPG) or ``.mkv`` (FFV1, lossless).
    duration : float
        Seconds of show to draw; frames ``0 .. floor(duration × fps)``.
    delay_ms : float or mapping of str to float
        The motion trails the show by this much: frame k shows the pose at
        ``k / fps − delay``. A mapping gives a delay per string (a slow servo, a stretchy
        string); strings it leaves out get its ``"*"`` entry, else 0.
    lead_ms : float
        The bus's lead (``bus.lead_ms``): ``play`` sends every frame this much early, so
        the simulated robot gets it early too (frame k shows ``k / fps − delay + lead``).
        Per-string leads are in ``frames`` already (``render_show(..., leads=True)``).
    gain : float
        Motion exaggeration (1: true scale for a 150 mm head).
    shake_px : float
        Camera shake: the whole picture jitters by this much (standard deviation, pixels).
    folded : bool
        Couple the slices as the folded head does (see :class:`HeadView`).
    audio : Path, optional
        Audio file to mux in (needs ``ffmpeg``).
    ffmpeg : str, optional
        The ffmpeg program to mux with.
    on_frame : callable, optional
        ``on_frame(k, n)`` after every frame written.
    """
    from animatronic.analysis.video import mux_audio, temp_beside, video_writer

    if sorted(frames.strings) != list(HEAD_STRINGS):
        raise UserError(
            "simulate draws the head rig (strings a–i, as in the paper); this show's rig has strings "
            f"{', '.join(frames.strings)}"
        )
    view = HeadView(size[0], size[1], gain=gain, seed=seed, folded=folded)
    n = int(np.floor(duration * fps + 1e-9)) + 1
    ids = frames.strings
    delays = string_delays(delay_ms, ids)
    base = np.arange(n) / fps + lead_ms / 1000.0
    rng = np.random.default_rng(seed + 1)

    def write_all(path: Path, staged: bool = True) -> None:
        with video_writer(path, fps=fps, size=size, staged=staged) as w:
            for k0 in range(0, n, 256):  # pose a block at a time: bounded memory for long shows
                poses = pose_at(frames, base[k0:k0 + 256, None] - delays[None, :] / 1000.0)
                for j, row in enumerate(poses):
                    img = view.frame(dict(zip(ids, row)))
                    if shake_px > 0:
                        sx, sy = rng.normal(0.0, shake_px, 2)
                        img = cv2.warpAffine(img, np.array([[1, 0, sx], [0, 1, sy]], dtype=np.float32), size,
                                             flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
                    w.write(img)
                    if on_frame is not None:
                        on_frame(k0 + j, n)

    muxed = False
    if audio is not None and ffmpeg is not None:
        with temp_beside(out) as final:
            silent = final.with_name(final.stem + ".silent" + final.suffix)
            try:
                write_all(silent, staged=False)  # read back at once by the muxer
                mux_audio(silent, audio, final, duration=n / fps, ffmpeg=ffmpeg)
            finally:
                silent.unlink(missing_ok=True)
        muxed = True
    else:
        write_all(Path(out))
    return SimulateResult(frames=n, fps=fps, size=size, duration=n / fps, audio=muxed, regions=view.regions(),
                          px_per_mm=view.head_h / HEAD_MM)
