"""Fast CSV of numeric columns.

Formatting millions of numbers one by one in Python (``np.savetxt``, the csv module) takes
seconds for an hour of frames; here every number is turned into ASCII digits with whole-
array integer arithmetic, and the padding is dropped with one boolean mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import BinaryIO

import numpy as np

__all__ = ["format_csv", "write_csv", "time_decimals"]

_ZERO = ord("0")


def time_decimals(rate: float) -> int:
    """Fewest decimals that write every multiple of ``1 / rate`` exactly (at most 6)."""
    for d in range(7):
        if abs(10**d / rate - round(10**d / rate)) < 1e-9:
            return d
    return 6


def _column_chars(x: np.ndarray, decimals: int) -> tuple[np.ndarray, np.ndarray]:
    """ASCII of one column, right-aligned in a fixed width, and a mask of real characters.

    Returns
    -------
    chars : np.ndarray of uint8, shape=(n, width)
    keep : np.ndarray of bool, shape=(n, width)
    """
    q = np.rint(np.asarray(x, dtype=float) * 10.0**decimals).astype(np.int64)
    neg = q < 0
    a = np.abs(q)
    top = int(a.max()) if len(a) else 0
    ndig = max(len(str(top)), decimals + 1)
    pows = 10 ** np.arange(ndig - 1, -1, -1, dtype=np.int64)
    digits = (a[:, None] // pows[None, :]) % 10
    # Number of digits each value needs (at least one before the point).
    lens = np.maximum(np.searchsorted(pows[::-1], a, side="right"), decimals + 1)
    width = 1 + ndig + (1 if decimals else 0)
    chars = np.empty((len(a), width), dtype=np.uint8)
    keep = np.empty((len(a), width), dtype=bool)
    chars[:, 0] = ord("-")
    keep[:, 0] = neg
    first = ndig - lens  # index of the first significant digit
    cols = np.arange(ndig)
    sig = cols[None, :] >= first[:, None]
    int_digits = ndig - decimals
    chars[:, 1 : 1 + int_digits] = digits[:, :int_digits] + _ZERO
    keep[:, 1 : 1 + int_digits] = sig[:, :int_digits]
    if decimals:
        chars[:, 1 + int_digits] = ord(".")
        keep[:, 1 + int_digits] = True
        chars[:, 2 + int_digits :] = digits[:, int_digits:] + _ZERO
        keep[:, 2 + int_digits :] = True
    return chars, keep


def format_csv(header: Sequence[str], columns: Sequence[np.ndarray], decimals: Sequence[int]) -> bytes:
    """CSV text of equal-length numeric columns.

    Parameters
    ----------
    header : sequence of str
        Column names (written as the first row).
    columns : sequence of np.ndarray, shape=(n,)
    decimals : sequence of int
        Fixed number of decimals per column (0 writes integers).

    Returns
    -------
    bytes
        ``\\n``-terminated rows.
    """
    head = (",".join(header) + "\n").encode()
    if not columns or len(columns[0]) == 0:
        return head
    n = len(columns[0])
    parts_c, parts_k = [], []
    sep_c = np.full((n, 1), ord(","), dtype=np.uint8)
    end_c = np.full((n, 1), ord("\n"), dtype=np.uint8)
    ones = np.ones((n, 1), dtype=bool)
    for i, (col, dec) in enumerate(zip(columns, decimals)):
        c, k = _column_chars(col, dec)
        parts_c.append(c)
        parts_k.append(k)
        parts_c.append(sep_c if i < len(columns) - 1 else end_c)
        parts_k.append(ones)
    chars = np.hstack(parts_c)
    keep = np.hstack(parts_k)
    return head + chars[keep].tobytes()


def write_csv(fh: BinaryIO, header: Sequence[str], columns: Sequence[np.ndarray], decimals: Sequence[int], *, chunk: int = 200_000) -> None:
    """Write CSV to a binary file in chunks of rows (bounded memory for long shows)."""
    fh.write((",".join(header) + "\n").encode())
    n = len(columns[0]) if columns else 0
    for a in range(0, n, chunk):
        body = format_csv([], [c[a : a + chunk] for c in columns], decimals)
        fh.write(body[1:])  # drop the empty header line
