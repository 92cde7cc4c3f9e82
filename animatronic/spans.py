"""Contiguous runs of a boolean mask on a frame grid, for messages like "at 1.20–1.45 s"."""

from __future__ import annotations

import numpy as np

__all__ = ["describe_spans"]


def describe_spans(t: np.ndarray, spans: np.ndarray, *, most: int = 3) -> str:
    """``"1.20–1.45 s, 3.00–3.10 s and 4 more (0.80 s in all)"``."""
    rate_dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    parts = []
    for a, b in spans[:most]:
        end = t[b - 1] + rate_dt
        parts.append(f"{t[a]:.2f}–{end:.2f} s")
    text = ", ".join(parts)
    if len(spans) > most:
        total = float(np.sum(spans[:, 1] - spans[:, 0])) * rate_dt
        text += f" and {len(spans) - most} more ({total:.2f} s in all)"
    return text
