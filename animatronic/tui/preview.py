"""The face preview: the head of ``animatronic simulate`` drawn small, at the playhead.

The picture is :class:`animatronic.simulate.HeadView` — the same head model, warp and
mouth as the synthetic video — posed by the rendered string pulls at the playhead
(:func:`animatronic.simulate.pose_at`), shrunk to the pane and drawn with half-block
cells (each cell two pixels: the upper one as its colour, the lower one as its
background). It follows the playhead while scrubbing and playing, at most
:data:`MAX_FPS` pictures a second. The motion is exaggerated (:data:`GAIN`) because a
talking head moves only a few millimetres.
"""

from __future__ import annotations

import functools
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

if TYPE_CHECKING:
    from animatronic.tui.state import EditorState

__all__ = ["FacePreview", "GAIN", "MAX_FPS", "half_block_rows"]

#: Motion exaggeration of the preview (the video's true scale is 1).
GAIN = 4.0
MAX_FPS = 30.0
_BG = "#1c1c1c"


@functools.lru_cache(maxsize=4096)
def _cell_style(top: int, bottom: int) -> Style:
    # Colours packed as 0xRRGGBB (quantised), so a picture has a few hundred styles at most.
    return Style(color=Color.from_rgb(top >> 16, (top >> 8) & 255, top & 255),
                 bgcolor=Color.from_rgb(bottom >> 16, (bottom >> 8) & 255, bottom & 255))


def half_block_rows(rgb: np.ndarray) -> list[Strip]:
    """Strips of ``▀`` cells for an RGB picture of even height (two pixel rows per line).

    Parameters
    ----------
    rgb : np.ndarray, shape=(2 h, w, 3), uint8

    Returns
    -------
    list of Strip, h of them, each w cells
    """
    q = (rgb.astype(np.uint32) & 0xF8)  # 5 bits per channel: fewer distinct styles
    packed = (q[..., 0] << 16) | (q[..., 1] << 8) | q[..., 2]
    top, bottom = packed[0::2], packed[1::2]
    strips = []
    for tr, br in zip(top.tolist(), bottom.tolist()):
        segs: list[Segment] = []
        run = 0
        prev: tuple[int, int] | None = None
        for pair in zip(tr, br):
            if pair == prev:
                run += 1
                continue
            if prev is not None:
                segs.append(Segment("▀" * run, _cell_style(*prev)))
            prev, run = pair, 1
        if prev is not None:
            segs.append(Segment("▀" * run, _cell_style(*prev)))
        strips.append(Strip(segs, len(tr)))
    return strips


class FacePreview(Widget):
    """The head at the playhead (toggle with ``p``)."""

    DEFAULT_CSS = """
    FacePreview { height: 17; width: 1fr; background: #1c1c1c; border-bottom: solid $primary-background; }
    """

    def __init__(self, state: EditorState, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.state = state
        self._view: Any = None
        self._view_size: tuple[int, int] = (0, 0)
        self._strips: list[Strip] = []
        self._note = ""
        self._last = 0.0
        self._pending: Any = None
        #: Pictures drawn (for the benchmark and the tests).
        self.pictures = 0
        #: The RGB picture last drawn, shape (2 h, w, 3).
        self.picture: np.ndarray | None = None

    def on_mount(self) -> None:
        self.watch(self.state, "playhead", self._moved, init=False)
        self.watch(self.state, "pose", self._moved, init=False)

    def on_resize(self) -> None:
        self._view = None
        self.draw()

    def _moved(self) -> None:
        if not self.display:
            return
        wait = 1.0 / MAX_FPS - (time.perf_counter() - self._last)
        if wait <= 0:
            self.draw()
        elif self._pending is None:
            self._pending = self.set_timer(wait, self._late)

    def _late(self) -> None:
        self._pending = None
        self.draw()

    def _head(self, w: int, h: int) -> Any:
        from animatronic.simulate import HeadView

        if self._view is None or self._view_size != (w, h):
            # Drawn at 64 px or more (the head model's smallest), then shrunk to the pane.
            scale = max(1, int(np.ceil(64 / min(w, 2 * h))))
            self._view = HeadView(w * scale, 2 * h * scale, gain=GAIN)
            self._view_size = (w, h)
        return self._view

    def draw(self) -> None:
        """Pose the head at the playhead and repaint."""
        w, h = self.content_size.width, self.content_size.height - 1
        if w < 8 or h < 4:
            return
        s = self.state
        frames = s.pose
        if frames is None:
            self._note = "computing the show…"
            self._strips = []
            self.refresh()
            return
        from animatronic.simulate import HEAD_STRINGS, pose_at

        if sorted(frames.strings) != list(HEAD_STRINGS):
            self._note = "the preview draws the head rig (strings a–i)"
            self._strips = []
            self.refresh()
            return
        import cv2

        view = self._head(w, h)
        pulls = pose_at(frames, np.array([s.playhead]))[0]
        bgr = view.frame(dict(zip(frames.strings, pulls)))
        small = cv2.resize(bgr, (w, 2 * h), interpolation=cv2.INTER_AREA)
        self.picture = small[..., ::-1].copy()
        self._strips = half_block_rows(self.picture)
        self._note = f"face at {s.playhead:.2f} s (motion ×{GAIN:g})"
        self._last = time.perf_counter()
        self.pictures += 1
        self.refresh()

    def render_line(self, y: int) -> Strip:
        w = self.content_size.width
        if y < len(self._strips):
            return self._strips[y].adjust_cell_length(w, Style(bgcolor=_BG))
        if y == max(len(self._strips), self.content_size.height - 1):
            return Strip([Segment(self._note[:w].ljust(w), Style(color="#a8a8a8", bgcolor=_BG))], w)
        return Strip.blank(w, Style(bgcolor=_BG))
