"""Dynamixel Protocol 2.0 and 1.0 framing for the virtual bus: packets in, status packets out.

``FF FF FD 00 | ID | LEN_L LEN_H | INST | params | CRC_L CRC_H`` with ``LEN`` = stuffed
params + 3, a CRC-16 (poly 0x8005) over everything before the CRC, and byte stuffing that
turns ``FF FF FD`` in the body into ``FF FF FD FD``. The CRC is the SDK's own
(:meth:`Protocol2PacketHandler.updateCRC`), so the virtual bus and the real one cannot
disagree on it.

Protocol 1.0 (AX, MX with 1.0 firmware, an X-series servo with Protocol Type 1):
``FF FF | ID | LEN | INST | params | CHK`` with ``LEN`` = params + 2 and ``CHK`` the
inverted low byte of the sum of everything after the header; a status packet carries an
error *bit field* where the instruction would be. One port may carry both: a 2.0 header is
``FF FF FD 00``, which as 1.0 would be id 253 with an impossible length 0, so
:class:`PacketReader` tells them apart packet by packet, as the servos on a mixed bus do.

The real bus does not use this module: it goes through ``dynamixel-sdk`` end to end.
"""

from __future__ import annotations

from dataclasses import dataclass

from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

__all__ = [
    "HEADER", "BROADCAST_ID", "INST", "INST_1", "ERR", "ERR_BITS_1", "Packet", "Corrupt", "PacketReader",
    "crc16", "stuff", "unstuff", "make_packet", "status_packet", "checksum1", "make_packet1", "status_packet1",
    "wire_bytes_s",
]

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE

#: Instruction codes.
INST = {
    "ping": 0x01, "read": 0x02, "write": 0x03, "reg_write": 0x04, "action": 0x05,
    "factory_reset": 0x06, "reboot": 0x08, "clear": 0x10, "status": 0x55,
    "sync_read": 0x82, "sync_write": 0x83, "fast_sync_read": 0x8A,
    "bulk_read": 0x92, "bulk_write": 0x93, "fast_bulk_read": 0x9A,
}
#: Protocol 1.0 instruction codes (Bulk Read on MX only; no Sync Read).
INST_1 = {
    "ping": 0x01, "read": 0x02, "write": 0x03, "reg_write": 0x04, "action": 0x05, "factory_reset": 0x06,
    "reboot": 0x08, "sync_write": 0x83, "bulk_read": 0x92,
}
#: Status error numbers (low 7 bits of the error byte; bit 7 is the hardware alert).
ERR = {"result_fail": 1, "instruction": 2, "crc": 3, "data_range": 4, "data_length": 5, "data_limit": 6, "access": 7}
ALERT = 0x80
#: Protocol 1.0 status error bits for the 2.0 error numbers the servo model returns.
ERR_BITS_1 = {0: 0, 1: 0x08, 2: 0x40, 3: 0x10, 4: 0x08, 5: 0x08, 6: 0x02, 7: 0x08}
#: Protocol 1.0 error bits of the hardware: input voltage, overheating, overload.
HW_BITS_1 = {0x01: 0x01, 0x04: 0x04, 0x20: 0x20}

_PH = Protocol2PacketHandler()


def crc16(data: bytes | bytearray) -> int:
    """Protocol 2.0 CRC-16 of ``data`` (the SDK's table-driven implementation)."""
    return _PH.updateCRC(0, data, len(data))


def stuff(body: bytes) -> bytes:
    """Byte stuffing of a packet body (instruction and parameters)."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def make_packet(dxl_id: int, inst: int, params: bytes = b"") -> bytes:
    """A complete packet: header, id, length, stuffed body, CRC."""
    body = stuff(bytes([inst]) + bytes(params))
    n = len(body) + 2
    head = HEADER + bytes([dxl_id, n & 0xFF, n >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def status_packet(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet (instruction 0x55, then the error byte, then the parameters)."""
    return make_packet(dxl_id, INST["status"], bytes([error]) + bytes(params))


def wire_bytes_s(baud: int) -> float:
    """Seconds one byte takes on the wire (8 data bits, a start and a stop bit)."""
    return 10.0 / baud


def checksum1(body: bytes | bytearray) -> int:
    """Protocol 1.0 checksum of id, length, instruction and parameters."""
    return ~sum(body) & 0xFF


def make_packet1(dxl_id: int, inst: int, params: bytes = b"") -> bytes:
    """A complete Protocol 1.0 packet (an instruction, or a status with ``inst`` = error bits)."""
    body = bytes([dxl_id, len(params) + 2, inst]) + bytes(params)
    return b"\xff\xff" + body + bytes([checksum1(body)])


def status_packet1(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    """A Protocol 1.0 status packet: the error bits, then the parameters."""
    return make_packet1(dxl_id, error, params)


@dataclass(frozen=True)
class Packet:
    """One well-formed instruction packet, unstuffed; ``protocol`` 1 or 2."""

    id: int
    inst: int
    params: bytes
    raw: bytes
    protocol: int = 2


@dataclass(frozen=True)
class Corrupt:
    """A framed packet whose CRC (1.0: checksum) did not match."""

    id: int
    raw: bytes
    protocol: int = 2


class PacketReader:
    """Split a byte stream into packets of either protocol.

    Bytes before a header are dropped (a servo resynchronises on the next header the same
    way). A packet with a bad CRC comes out as :class:`Corrupt`, and the search for the
    next header goes on *inside* it: when a client's flush threw away the end of one
    packet, the length field of what is left swallows the start of the next, and that
    next packet is still found. A packet left incomplete for ``stale_s`` (a servo's
    receive timeout) is dropped before new bytes are read, so the next one starts clean.
    """

    #: Longest packet accepted; a longer length field means we locked onto noise.
    MAX_LEN = 4096

    def __init__(self, *, stale_s: float = 0.02) -> None:
        self._buf = bytearray()
        self._since: float | None = None
        self.stale_s = stale_s
        self.dropped = 0
        #: Incomplete packets given up after ``stale_s``.
        self.timeouts = 0

    def feed(self, data: bytes, now: float | None = None) -> list[Packet | Corrupt]:
        buf = self._buf
        if buf and now is not None and self._since is not None and now - self._since > self.stale_s:
            self.timeouts += 1
            self.dropped += len(buf)
            buf.clear()
        buf += data
        out: list[Packet | Corrupt] = []
        while True:
            start = buf.find(b"\xff\xff")
            if start < 0:
                keep = 1 if buf.endswith(b"\xff") else 0  # a header may be split across reads
                self.dropped += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.dropped += start
                del buf[:start]
            if len(buf) < 4:
                break
            if buf[2] == 0xFD and buf[3] == 0x00:
                if len(buf) < 7:
                    break
                n = buf[5] | buf[6] << 8
                if n < 3 or n > self.MAX_LEN:
                    self._skip(1)
                    continue
                total = 7 + n
                if len(buf) < total:
                    break
                raw = bytes(buf[:total])
                if crc16(raw[:-2]) != (raw[-2] | raw[-1] << 8):
                    out.append(Corrupt(raw[4], raw))
                    self._skip(2)
                    continue
                del buf[:total]
                body = unstuff(raw[7:-2])
                out.append(Packet(raw[4], body[0], body[1:], raw))
            else:
                dxl_id, n = buf[2], buf[3]
                if dxl_id == 0xFF or n < 2:
                    self._skip(1)
                    continue
                total = 4 + n
                if len(buf) < total:
                    break
                raw = bytes(buf[:total])
                if checksum1(raw[2:-1]) != raw[-1]:
                    out.append(Corrupt(dxl_id, raw, 1))
                    self._skip(2)
                    continue
                del buf[:total]
                out.append(Packet(dxl_id, raw[4], raw[5:-1], raw, 1))
        self._since = now if buf else None
        return out

    def _skip(self, n: int) -> None:
        self.dropped += n
        del self._buf[:n]


