"""Fast CSV of numeric columns.

Formatting millions of numbers one by one in Python (``np.savetxt``, the csv module) takes
seconds for an hour of frames; here every number is turned into ASCII digits with whole-
array integer arithmetic, and the padding is dropped with one boolean mask.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import IO

import numpy as np

__all__ = ["format_csv", "write_csv", "save_csv", "time_decimals"]

_ZERO = ord("0")


def time_decimals(rate: float) -> int:
    """Fewest decimals that write every multiple of ``1 / rate`` exactly (at most 6)."""
    for d in range(7):
        if abs(10**d / rate - round(10**d / rate)) < 1e-9:
            return d
    return 6


# '0000' .. '9999' as one uint32 each: digits come four at a time from one lookup.
_LUT = np.array([list(f"{i:04d}".encode()) for i in range(10000)], dtype=np.uint8).view(np.uint32).ravel()


def _layout(x: np.ndarray, decimals: int) -> tuple[np.ndarray, int, bool]:
    """Scaled integers of a column, the digits its largest value needs, any negatives."""
    q = np.rint(np.asarray(x, dtype=float) * 10.0**decimals).astype(np.int64)
    if not len(q):
        return q, decimals + 1, False
    lo, hi = int(q.min()), int(q.max())
    return q, max(len(str(max(abs(lo), abs(hi)))), decimals + 1), lo < 0


def _width(ndig: int, decimals: int, signed: bool) -> int:
    return int(signed) + ndig + (1 if decimals else 0)


def _write_column(chars: np.ndarray, keep: np.ndarray, q: np.ndarray, ndig: int, decimals: int, signed: bool) -> None:
    """Fill ``chars``/``keep`` (shape (width, n): one row per character position, so every
    write is contiguous) with one column, right-aligned.

    The layout is ``[sign][digits][.decimals]``; ``keep`` masks the sign of positive
    numbers and leading zeros.
    """
    n = len(q)
    a = np.abs(q) if signed else q
    nchunk = -(-ndig // 4)
    digits = np.empty((n, nchunk), dtype=np.uint32)
    rest = a
    for k in range(nchunk - 1, -1, -1):
        if k == 0:
            low = rest
        else:
            rest, low = np.divmod(rest, 10000)
        digits[:, k] = _LUT[low]
    d8 = digits.view(np.uint8)[:, nchunk * 4 - ndig :]
    row = 0
    if signed:
        chars[0] = ord("-")
        keep[0] = q < 0
        row = 1
    int_digits = ndig - decimals
    chars[row : row + int_digits] = d8[:, :int_digits].T
    # A leading digit is kept when the value reaches its place (the units digit always).
    for j in range(int_digits - 1):
        np.greater_equal(a, 10 ** (ndig - 1 - j), out=keep[row + j])
    keep[row + int_digits - 1] = True
    if decimals:
        row += int_digits
        chars[row] = ord(".")
        chars[row + 1 : row + 1 + decimals] = d8[:, int_digits:].T
        keep[row : row + 1 + decimals] = True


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
    laid = [_layout(c, d) for c, d in zip(columns, decimals)]
    widths = [_width(nd, d, sg) for (_, nd, sg), d in zip(laid, decimals)]
    total = sum(widths) + len(columns)  # one separator or newline after each column
    chars = np.empty((total, n), dtype=np.uint8)
    keep = np.empty((total, n), dtype=bool)
    pos = 0
    for (q, nd, sg), d, w in zip(laid, decimals, widths):
        _write_column(chars[pos : pos + w], keep[pos : pos + w], q, nd, d, sg)
        pos += w
        chars[pos] = ord(",")
        keep[pos] = True
        pos += 1
    chars[-1] = ord("\n")
    body: bytes = np.ascontiguousarray(chars.T)[np.ascontiguousarray(keep.T)].tobytes()
    return head + body


def write_csv(fh: IO[bytes], header: Sequence[str], columns: Sequence[np.ndarray], decimals: Sequence[int], *, chunk: int = 200_000) -> None:
    """Write CSV to a binary file in chunks of rows (bounded memory for long shows)."""
    fh.write((",".join(header) + "\n").encode())
    n = len(columns[0]) if columns else 0
    for a in range(0, n, chunk):
        body = format_csv([], [c[a : a + chunk] for c in columns], decimals)
        fh.write(body[1:])  # drop the empty header line


def save_csv(dest: "str | os.PathLike[str]", header: Sequence[str], columns: Sequence[np.ndarray], decimals: Sequence[int]) -> None:
    """Write CSV to ``dest`` atomically, or to standard output when ``dest`` is ``"-"``."""
    import sys

    from animatronic.fileio import atomic_write

    if str(dest) == "-":
        write_csv(sys.stdout.buffer, header, columns, decimals)
        sys.stdout.flush()
        return
    with atomic_write(dest, "wb") as fh:
        write_csv(fh, header, columns, decimals)
