"""A frame with a labelled pixel grid and the region boxes, for placing regions by eye."""

from __future__ import annotations

import cv2
import numpy as np

from animatronic.analysis.regions import Regions

__all__ = ["draw_regions", "grid_step"]

_COLOURS = [(40, 220, 40), (40, 200, 255), (255, 120, 40), (220, 60, 220), (60, 60, 255), (255, 255, 60)]


def grid_step(width: int) -> int:
    """A round grid spacing giving about 16 lines across (every other one labelled)."""
    raw = width / 16
    for step in (5, 10, 20, 25, 50, 100, 200, 250, 500):
        if step >= raw:
            return step
    return 1000


def draw_regions(frame: np.ndarray, regions: Regions | None, *, grid: int | None = None, title: str = "") -> bytes:
    """PNG bytes of ``frame`` (BGR) with a grid every ``grid`` px and the regions' boxes.

    The grid lines are labelled with their pixel coordinate; every box with its name and
    its ``[x, y, w, h]``; the background box dashed grey.
    """
    img = frame.copy()
    h, w = img.shape[:2]
    step = grid or grid_step(w)
    font = cv2.FONT_HERSHEY_SIMPLEX
    fs = max(w / 1600, 0.35)
    th = max(int(round(w / 900)), 1)
    overlay = img.copy()
    for x in range(0, w, step):
        cv2.line(overlay, (x, 0), (x, h - 1), (255, 255, 255), 1)
    for y in range(0, h, step):
        cv2.line(overlay, (0, y), (w - 1, y), (255, 255, 255), 1)
    img = cv2.addWeighted(overlay, 0.35, img, 0.65, 0)
    for x in range(0, w, step * 2):
        cv2.putText(img, str(x), (x + 2, int(14 * fs / 0.35)), font, fs, (0, 0, 0), th + 2, cv2.LINE_AA)
        cv2.putText(img, str(x), (x + 2, int(14 * fs / 0.35)), font, fs, (255, 255, 255), th, cv2.LINE_AA)
    for y in range(step * 2, h, step * 2):
        cv2.putText(img, str(y), (2, y - 3), font, fs, (0, 0, 0), th + 2, cv2.LINE_AA)
        cv2.putText(img, str(y), (2, y - 3), font, fs, (255, 255, 255), th, cv2.LINE_AA)
    if regions is not None:
        if regions.background is not None:
            b = regions.background
            for x in range(b.x, b.x + b.w, 12):  # dashed
                cv2.line(img, (x, b.y), (min(x + 6, b.x + b.w), b.y), (200, 200, 200), th)
                cv2.line(img, (x, b.y + b.h - 1), (min(x + 6, b.x + b.w), b.y + b.h - 1), (200, 200, 200), th)
            for y in range(b.y, b.y + b.h, 12):
                cv2.line(img, (b.x, y), (b.x, min(y + 6, b.y + b.h)), (200, 200, 200), th)
                cv2.line(img, (b.x + b.w - 1, y), (b.x + b.w - 1, min(y + 6, b.y + b.h)), (200, 200, 200), th)
            cv2.putText(img, "background", (b.x + 3, b.y + int(30 * fs / 0.35)), font, fs, (200, 200, 200), th, cv2.LINE_AA)
        for k, r in enumerate(regions.regions):
            c = _COLOURS[k % len(_COLOURS)]
            b = r.box
            cv2.rectangle(img, (b.x, b.y), (b.x + b.w - 1, b.y + b.h - 1), c, th + 1)
            label = r.name + (f" ({r.string})" if r.string else "")
            cv2.putText(img, label, (b.x, max(b.y - 4, 10)), font, fs * 1.2, (0, 0, 0), th + 2, cv2.LINE_AA)
            cv2.putText(img, label, (b.x, max(b.y - 4, 10)), font, fs * 1.2, c, th, cv2.LINE_AA)
    if title:
        (tw, _), _ = cv2.getTextSize(title, font, fs, th)
        org = (max(w - tw - 6, 0), h - 6)
        cv2.putText(img, title, org, font, fs, (0, 0, 0), th + 2, cv2.LINE_AA)
        cv2.putText(img, title, org, font, fs, (255, 255, 255), th, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes PNG
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
