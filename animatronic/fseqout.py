"""FSEQ sequence files for Falcon Player (FPP) and xLights: the second writer of frames.

Written from FPP's published description of the format (docs/FSEQ_Sequence_File_Format.txt
in the FPP repository). All integers are little-endian.

Version 2 (``PSEQ``, major 2, minor 0)::

    0-3    'PSEQ'
    4-5    offset of the channel data (a multiple of 4)
    6, 7   minor version 0, major version 2
    8-9    header length: 32 + 8 × blocks + 6 × sparse ranges (the variable headers follow it)
    10-13  channels per frame in the file (the sum of the sparse ranges' lengths, if any)
    14-17  number of frames
    18     step time in ms
    19     flags, 0
    20     low nibble: compression (0 none, 1 zstd); high nibble: bits 8-11 of the block count
    21     bits 0-7 of the block count (0 when uncompressed)
    22     number of sparse ranges
    23     flags, 0
    24-31  64-bit unique id
    then   per block (u32 first frame, u32 compressed length); per sparse range (u24 first
           channel, 0-based; u24 channel count); variable headers (u16 length including these
           4 bytes, 2-character code, NUL-terminated text): 'mf' media file, 'sp' producer;
           zero padding to the data offset; the channel data: frame after frame, or with
           zstd one independent zstd frame per block.

Version 1 (for old players) has a 28-byte fixed header: 'PSEQ', data offset, minor 0,
major 1, u16 28, channel count, frame count, step ms, flags 0, u16 universe count 0, u16
universe size 0, gamma 1, colour encoding 2, u16 0; then the variable headers; no
compression, no sparse ranges.

Servo channel layout
--------------------
One *show channel* per string, in the rig's string order (the CSV's columns), each 1 byte
(8-bit) or 2 bytes (16-bit, **big-endian**: high byte first, as FPP's PCA9685 servo output
reads a 16-bit pair). The value is the string's position in bus units (ticks, or µs for a
hobby servo) scaled from the channel's ``min..max`` (``min_us..max_us`` for µs) onto
``1..255`` or ``1..65535``::

    code = 1 + round((value - min) / (max - min) × (2^bits - 2))

**0 is never written: it means "no data"** (FPP's servo output then holds, or goes to the
port's configured zero behaviour). A channel with ``max == min`` is written as 1. Decode with
``value = min + (code - 1) / (2^bits - 2) × (max - min)``. With 16 bits every Dynamixel tick
survives the round trip exactly (a range of ≤ 65 534 ticks); 8 bits are ≈ 8 ticks a step for
a 2048-tick range.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from animatronic.errors import UserError

__all__ = [
    "Compression", "FseqFile", "encode_channels", "decode_channels", "step_ms_for", "fseq_bytes", "save_fseq",
    "read_fseq", "parse_fseq", "channel_ranges", "FseqError", "PRODUCER",
]

Compression = Literal["none", "zstd"]

PRODUCER = "animatronic"
_V2_HEADER = 32
_V1_HEADER = 28
#: Target size of one zstd block's raw data (what FPP's own writer aims for).
_BLOCK_BYTES = 64 * 1024
#: FPP's writer starts with a small block so players have the first frames at once.
_FIRST_BLOCK_FRAMES = 10
_MAX_BLOCKS = 255  # 4095 needs FSEQ 2.1; 255 keeps every 2.0 reader happy


def step_ms_for(rate: float) -> int:
    """The FSEQ step time (whole ms, 1..255) of a frame rate.

    Raises
    ------
    UserError
        ``1000 / rate`` is not a whole number of milliseconds in 1..255.
    """
    step = 1000.0 / rate
    if abs(step - round(step)) > 1e-6 or not 1 <= round(step) <= 255:
        good = ", ".join(f"{1000 // s:g}" for s in (10, 20, 25, 40, 50) if 1000 % s == 0)
        raise UserError(f"FSEQ frames are whole milliseconds apart; {rate:g} Hz is {step:.3f} ms: use --rate {good} (Hz)",
                        where="--rate")
    return int(round(step))


def encode_channels(values: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int = 16) -> np.ndarray:
    """Bus-unit values → FSEQ channel bytes (see the module docstring).

    Parameters
    ----------
    values : np.ndarray, shape=(n, k)
        Per string, in bus units, already clamped to ``lo..hi``.
    lo, hi : np.ndarray, shape=(k,)
        Each channel's range in the same units.
    bits : {8, 16}

    Returns
    -------
    np.ndarray of uint8, shape=(n, k) or (n, 2k)
        16-bit codes as big-endian byte pairs.
    """
    if bits not in (8, 16):
        raise ValueError("bits must be 8 or 16")
    top = (1 << bits) - 2
    span = np.asarray(hi, float) - np.asarray(lo, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(span > 0, (np.asarray(values, float) - lo) / span, 0.0)
    code = 1 + np.rint(np.clip(u, 0.0, 1.0) * top).astype(np.int64)
    out: np.ndarray = code.astype(np.uint8) if bits == 8 else np.ascontiguousarray(code.astype(">u2")).view(np.uint8).reshape(len(code), -1)
    return out


def decode_channels(data: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int = 16) -> np.ndarray:
    """FSEQ channel bytes → bus-unit values (``nan`` where a channel is 0, "no data").

    Returns
    -------
    np.ndarray, shape=(n, k)
    """
    data = np.ascontiguousarray(data, dtype=np.uint8)
    code = data.astype(np.int64) if bits == 8 else data.view(">u2").astype(np.int64)
    top = (1 << bits) - 2
    v = np.asarray(lo, float) + (code - 1) / top * (np.asarray(hi, float) - np.asarray(lo, float))
    return np.where(code == 0, np.nan, v)


def _var_header(code: str, text: str) -> bytes:
    data = text.encode("utf-8") + b"\0"
    if len(data) + 4 > 0xFFFF:
        raise UserError(f"FSEQ variable header {code!r} is too long ({len(data)} bytes)")
    return struct.pack("<H2s", len(data) + 4, code.encode("ascii")) + data


def _round4(n: int) -> int:
    return (n + 3) & ~3


def _blocks(n_frames: int, frame_bytes: int) -> list[tuple[int, int]]:
    """(first frame, frame count) of each zstd block: a small first block, then blocks of
    about 64 KB of raw data, at most 255 in all."""
    if n_frames == 0:
        return []
    first = min(_FIRST_BLOCK_FRAMES, n_frames)
    rest = n_frames - first
    per = max(2, _BLOCK_BYTES // max(frame_bytes, 1))
    while rest and 1 + -(-rest // per) > _MAX_BLOCKS:
        per += 1 + per // 8
    out = [(0, first)]
    f = first
    while f < n_frames:
        c = min(per, n_frames - f)
        out.append((f, c))
        f += c
    return out


def fseq_bytes(
    data: np.ndarray,
    *,
    step_ms: int,
    version: int = 2,
    compression: Compression = "zstd",
    media: str | None = None,
    producer: str = PRODUCER,
    start_channel: int = 0,
    uid: int | None = None,
    level: int = 10,
) -> bytes:
    """A whole FSEQ file.

    Parameters
    ----------
    data : np.ndarray of uint8, shape=(n_frames, channels)
        The show's own channels, frame after frame.
    step_ms : int
    version : {1, 2}
    compression : {"zstd", "none"}
        Version 2 only (version 1 is always uncompressed).
    media : str, optional
        Audio file name for the ``mf`` header (FPP finds it by that name in its music folder).
    start_channel : int
        0-based channel of the first show channel in the player's channel space. Version 2
        writes a sparse range there (the file holds only the show's channels); version 1
        pads the channels before it with zeros ("no data").
    uid : int, optional
        The 64-bit unique id (v2); default: derived from the content, so the same show
        gives the same bytes.
    level : int
        zstd level of the blocks after the first (the first uses a fast level, as FPP's own
        writer does, so a player has its first frames at once).
    """
    data = np.ascontiguousarray(data, dtype=np.uint8)
    if data.ndim != 2:
        raise ValueError("data must be (frames, channels)")
    n, k = data.shape
    if version == 1:
        if start_channel:
            data = np.concatenate([np.zeros((n, start_channel), np.uint8), data], axis=1)
            k = data.shape[1]
        var = b"".join(_var_header(c, v) for c, v in (("mf", media), ("sp", producer)) if v)
        offset = _round4(_V1_HEADER + len(var))
        head = struct.pack("<4sHBBHIIBBHHBBH", b"PSEQ", offset, 0, 1, _V1_HEADER, k, n, step_ms, 0, 0, 0, 1, 2, 0)
        return head + var + bytes(offset - _V1_HEADER - len(var)) + data.tobytes()
    if version != 2:
        raise ValueError("FSEQ version must be 1 or 2")
    sparse = [(start_channel, k)] if start_channel else []
    raw = data.tobytes()
    if compression == "zstd":
        import zstandard

        blocks = _blocks(n, k)
        fast, good = zstandard.ZstdCompressor(level=-10), zstandard.ZstdCompressor(level=level)
        chunks = [(fast if i == 0 else good).compress(raw[f * k : (f + c) * k]) for i, (f, c) in enumerate(blocks)]
        index = [(f, len(z)) for (f, _), z in zip(blocks, chunks)]
        body = b"".join(chunks)
        ctype = 1
    elif compression == "none":
        index, body, ctype = [], raw, 0
    else:
        raise ValueError(f"unknown compression {compression!r}")
    if uid is None:
        import hashlib

        uid = int.from_bytes(hashlib.blake2b(raw + str((step_ms, media, start_channel)).encode(), digest_size=8).digest(), "little")
    nb = len(index)
    header_len = _V2_HEADER + 8 * nb + 6 * len(sparse)
    var = b"".join(_var_header(c, v) for c, v in (("mf", media), ("sp", producer)) if v)
    offset = _round4(header_len + len(var))
    if offset > 0xFFFF:
        raise UserError("FSEQ header longer than 65535 bytes")
    head = struct.pack(
        "<4sHBBHIIBBBBBBQ", b"PSEQ", offset, 0, 2, header_len, k, n, step_ms, 0,
        ((nb >> 4) & 0xF0) | ctype, nb & 0xFF, len(sparse), 0, uid,
    )
    head += b"".join(struct.pack("<II", f, length) for f, length in index)
    head += b"".join(s.to_bytes(3, "little") + c.to_bytes(3, "little") for s, c in sparse)
    return head + var + bytes(offset - header_len - len(var)) + body


def save_fseq(dest: "str | os.PathLike[str]", data: np.ndarray, **kw: Any) -> int:
    """Write :func:`fseq_bytes` to ``dest`` atomically; returns the file's size."""
    from animatronic.fileio import atomic_write_bytes

    blob = fseq_bytes(data, **kw)
    atomic_write_bytes(dest, blob)
    return len(blob)


# -- reading (the format's description, independently of the writer above) -----------------


@dataclass
class FseqFile:
    """What :func:`read_fseq` finds.

    Attributes
    ----------
    frames : np.ndarray of uint8, shape=(n_frames, channel_count)
        The channel data as stored (sparse ranges one after another).
    """

    version: tuple[int, int]
    step_ms: int
    channel_count: int
    n_frames: int
    data_offset: int
    compression: int
    blocks: list[tuple[int, int]]
    sparse: list[tuple[int, int]]
    headers: dict[str, str] = field(default_factory=dict)
    uid: int = 0
    frames: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.uint8))

    @property
    def media(self) -> str | None:
        return self.headers.get("mf")

    def channels(self, first: int, count: int) -> np.ndarray:
        """Columns of absolute (0-based) channels ``first .. first+count-1`` of every frame."""
        if not self.sparse:
            return self.frames[:, first : first + count]
        col = 0
        for start, length in self.sparse:
            if start <= first and first + count <= start + length:
                return self.frames[:, col + first - start : col + first - start + count]
            col += length
        raise KeyError(f"channels {first}..{first + count - 1} are not in the file's sparse ranges")


class FseqError(ValueError):
    """Not an FSEQ file we can read; the message says where."""


def _u(b: bytes, at: int, n: int) -> int:
    return int.from_bytes(b[at : at + n], "little")


def parse_fseq(blob: bytes) -> FseqFile:
    """Read an FSEQ v1 or v2 file (uncompressed or zstd) from its bytes."""
    if len(blob) < 8 or blob[:4] != b"PSEQ":
        raise FseqError("not an FSEQ file (no 'PSEQ' at byte 0)")
    offset, minor, major = _u(blob, 4, 2), blob[6], blob[7]
    if offset > len(blob):
        raise FseqError(f"data offset {offset} is past the end of the file ({len(blob)} bytes)")
    channels, n = _u(blob, 10, 4), _u(blob, 14, 4)
    step = blob[18]
    pos = _u(blob, 8, 2)
    blocks: list[tuple[int, int]] = []
    sparse: list[tuple[int, int]] = []
    ctype, uid = 0, 0
    if major == 2:
        ctype = blob[20] & 0x0F
        nb = ((blob[20] & 0xF0) << 4) | blob[21]
        at = 32
        for _ in range(nb):
            blocks.append((_u(blob, at, 4), _u(blob, at + 4, 4)))
            at += 8
        for _ in range(blob[22]):
            sparse.append((_u(blob, at, 3), _u(blob, at + 3, 3)))
            at += 6
        if at != pos:
            raise FseqError(f"header length says {pos}, the block and sparse tables end at {at}")
        uid = _u(blob, 24, 8)
    elif major != 1:
        raise FseqError(f"FSEQ version {major}.{minor} is not 1.x or 2.x")
    headers: dict[str, str] = {}
    while pos + 4 <= offset:
        length = _u(blob, pos, 2)
        if length < 4:
            break  # padding
        code = blob[pos + 2 : pos + 4].decode("latin-1")
        headers[code] = blob[pos + 4 : pos + length].split(b"\0", 1)[0].decode("utf-8", "replace")
        pos += length
    body = blob[offset:]
    size = channels * n
    if ctype == 0:
        raw = body[:size]
    elif ctype == 1:
        import zstandard

        d = zstandard.ZstdDecompressor()
        parts, at = [], 0
        for _first, length in blocks:
            if length == 0:
                continue
            parts.append(d.decompressobj().decompress(body[at : at + length]))
            at += length
        raw = b"".join(parts)
    else:
        raise FseqError(f"compression type {ctype} is not supported (0 none, 1 zstd)")
    if len(raw) != size:
        raise FseqError(f"channel data is {len(raw)} bytes, header says {n} frames × {channels} channels = {size}")
    frames = np.frombuffer(raw, np.uint8).reshape(n, channels) if channels else np.zeros((n, 0), np.uint8)
    return FseqFile(
        version=(major, minor), step_ms=step, channel_count=channels, n_frames=n, data_offset=offset,
        compression=ctype, blocks=blocks, sparse=sparse, headers=headers, uid=uid, frames=frames,
    )


def read_fseq(path: "str | os.PathLike[str]") -> FseqFile:
    """:func:`parse_fseq` of a file; errors name the file."""
    from pathlib import Path

    p = Path(path)
    try:
        blob = p.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read FSEQ file ({exc.strerror})", file=p) from None
    try:
        return parse_fseq(blob)
    except FseqError as exc:
        raise UserError(str(exc), file=p) from None


def channel_ranges(channels: Sequence[Any], units: str) -> tuple[np.ndarray, np.ndarray]:
    """Each channel's ``min..max`` in ``units`` (``"ticks"`` or ``"us"``)."""
    if units == "us":
        return np.array([c.min_us for c in channels], float), np.array([c.max_us for c in channels], float)
    return np.array([c.min for c in channels], float), np.array([c.max for c in channels], float)
