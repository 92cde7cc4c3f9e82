"""Dynamixel Protocol 2.0 framing for the virtual bus: packets in, status packets out.

``FF FF FD 00 | ID | LEN_L LEN_H | INST | params | CRC_L CRC_H`` with ``LEN`` = stuffed
params + 3, a CRC-16 (poly 0x8005) over everything before the CRC, and byte stuffing that
turns ``FF FF FD`` in the body into ``FF FF FD FD``. The CRC is the SDK's own
(:meth:`Protocol2PacketHandler.updateCRC`), so the virtual bus and the real one cannot
disagree on it.

The real bus does not use this module: it goes through ``dynamixel-sdk`` end to end.
"""

from __future__ import annotations

from dataclasses import dataclass

from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

__all__ = [
    "HEADER", "BROADCAST_ID", "INST", "ERR", "Packet", "Corrupt", "PacketReader",
    "crc16", "stuff", "unstuff", "make_packet", "status_packet",
]

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE

#: Instruction codes.
INST = {
    "ping": 0x01, "read": 0x02, "write": 0x03, "reg_write": 0x04, "action": 0x05,
    "factory_reset": 0x06, "reboot": 0x08, "clear": 0x10, "status": 0x55,
    "sync_read": 0x82, "sync_write": 0x83, "fast_sync_read": 0x8A,
    "bulk_read": 0x92, "bulk_write": 0x93,
}
#: Status error numbers (low 7 bits of the error byte; bit 7 is the hardware alert).
ERR = {"result_fail": 1, "instruction": 2, "crc": 3, "data_range": 4, "data_length": 5, "data_limit": 6, "access": 7}
ALERT = 0x80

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


@dataclass(frozen=True)
class Packet:
    """One well-formed instruction packet, unstuffed."""

    id: int
    inst: int
    params: bytes
    raw: bytes


@dataclass(frozen=True)
class Corrupt:
    """A framed packet whose CRC did not match."""

    id: int
    raw: bytes


class PacketReader:
    """Split a byte stream into packets.

    Bytes before a header are dropped (a servo resynchronises on the next header the same
    way); a packet with a bad CRC comes out as :class:`Corrupt`.
    """

    #: Longest packet accepted; a longer length field means we locked onto noise.
    MAX_LEN = 4096

    def __init__(self) -> None:
        self._buf = bytearray()
        self.dropped = 0

    def feed(self, data: bytes) -> list[Packet | Corrupt]:
        self._buf += data
        out: list[Packet | Corrupt] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                keep = 3  # a header may be split across reads
                if len(buf) > keep:
                    self.dropped += len(buf) - keep
                    del buf[: len(buf) - keep]
                break
            if start:
                self.dropped += start
                del buf[:start]
            if len(buf) < 7:
                break
            n = buf[5] | buf[6] << 8
            if n < 3 or n > self.MAX_LEN:
                self.dropped += 1
                del buf[:1]
                continue
            total = 7 + n
            if len(buf) < total:
                break
            raw = bytes(buf[:total])
            del buf[:total]
            if crc16(raw[:-2]) != (raw[-2] | raw[-1] << 8):
                out.append(Corrupt(raw[4], raw))
                continue
            body = unstuff(raw[7:-2])
            out.append(Packet(raw[4], body[0], body[1:], raw))
        return out
