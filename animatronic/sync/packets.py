"""FPP MultiSync sync packets (UDP port 32320, multicast 239.70.80.80), little-endian.

From FPP's src/MultiSync.h and MultiSync.cpp::

    ControlPkt  'F' 'P' 'P' 'D' | u8 packet type (1 = sync) | u16 extra data length
    SyncPkt     u8 action (0 start, 1 stop, 2 sync, 3 open) | u8 file type (0 sequence,
                1 media) | u32 frame number | f32 seconds elapsed | file name, NUL-terminated

``extra data length`` = 11 + len(name) (the SyncPkt with its one-byte name field, i.e. the
NUL), and FPP drops a packet whose length is not exactly 7 + that. A master sends a
sequence's Sync at frame 0, then every 4th frame up to frame 32, then every 10th
(:func:`seq_sync_due`); a media Sync once every half second (:func:`media_sync_due`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = [
    "PORT", "MULTICAST", "START", "STOP", "SYNC", "OPEN", "SEQ", "MEDIA", "SyncPacket", "encode", "decode",
    "seq_sync_due", "media_sync_due", "ACTIONS",
]

PORT = 32320
MULTICAST = "239.70.80.80"
MAGIC = b"FPPD"
CTRL_SYNC = 1
START, STOP, SYNC, OPEN = 0, 1, 2, 3
SEQ, MEDIA = 0, 1
ACTIONS = {START: "start", STOP: "stop", SYNC: "sync", OPEN: "open"}
_HEAD = struct.Struct("<4sBH")
_SYNC = struct.Struct("<BBIf")


@dataclass(frozen=True)
class SyncPacket:
    action: int
    file_type: int
    frame: int
    seconds: float
    name: str


def encode(action: int, file_type: int, name: str, frame: int = 0, seconds: float = 0.0) -> bytes:
    """One sync packet, as FPP's master builds it."""
    raw = name.encode("utf-8")
    if b"\0" in raw or len(raw) > 2000:
        raise ValueError("a sync file name is at most 2000 bytes, without NUL")
    return _HEAD.pack(MAGIC, CTRL_SYNC, _SYNC.size + 1 + len(raw)) + _SYNC.pack(action, file_type, frame & 0xFFFFFFFF, seconds) + raw + b"\0"


def decode(data: bytes) -> SyncPacket | str:
    """A sync packet, or why it is not one: ``"garbage"`` (no FPPD header), ``"truncated"``
    (shorter than it says, or than a sync packet), ``"other type"`` (another control
    packet: ping, command, blanking ...), ``"other version"`` (an action or file type this
    protocol version does not have, or bytes past the name)."""
    if len(data) < _HEAD.size or data[:4] != MAGIC:
        return "garbage"
    _, ptype, extra = _HEAD.unpack_from(data)
    if len(data) < _HEAD.size + extra:
        return "truncated"
    if ptype != CTRL_SYNC:
        return "other type"
    if len(data) != _HEAD.size + extra:
        return "other version"
    if extra < _SYNC.size + 1:
        return "truncated"
    action, ftype, frame, seconds = _SYNC.unpack_from(data, _HEAD.size)
    name_bytes = data[_HEAD.size + _SYNC.size :]
    if action not in ACTIONS or ftype not in (SEQ, MEDIA) or not name_bytes.endswith(b"\0") or b"\0" in name_bytes[:-1]:
        return "other version"
    if seconds != seconds or abs(seconds) > 1e7:  # NaN or absurd
        return "other version"
    return SyncPacket(action, ftype, frame, float(seconds), name_bytes[:-1].decode("utf-8", "replace"))


def seq_sync_due(frame: int, last_sent: int) -> bool:
    """Whether FPP's master sends a sequence Sync for ``frame`` (last one sent: ``last_sent``,
    -1 for none): frame 0, every 4th frame up to 32, then every 10th."""
    diff = frame - last_sent
    if frame > 32:
        return diff >= 10
    return frame == 0 or diff >= 4


def media_sync_due(seconds: float, last_half_second: int) -> int | None:
    """The half-second slot of ``seconds`` if a media Sync is due (a new one), else ``None``."""
    slot = int(seconds * 2.0)
    return None if slot == last_half_second else slot
