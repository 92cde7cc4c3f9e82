"""The servos on one virtual bus and their instruction dispatchers: bytes in, bytes out, time passed in.

:meth:`SimServer.receive` takes the bytes that came down the wire and the time they were
read, and returns :class:`Reply` chunks, each with the moment it is available to the
client: a reply is never available before it could have crossed the wire. The wire is
half-duplex at the line rate (10 bits a byte): an instruction packet has arrived once its
last byte has; each servo then waits its Return Delay Time (2 µs per unit) and sends its
status packet, the next servo of a Sync or Bulk Read only after the one before it.

Both protocols are served on one port, as on a real mixed bus: each packet is handed to
the servos that speak its protocol (:attr:`SimServo.protocol`). One table per protocol
maps instruction codes to handlers (:data:`HANDLERS_2`, :data:`HANDLERS_1`).

The control API (what tests, the bench and ``servos sim`` ask of a running bus) is the
set of methods marked :func:`control`; :meth:`SimServer.call` runs one of them by name
and refuses every other name, so a process that serves the bus exposes exactly these.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import numpy as np

from animatronic.servo import controltable as ct
from animatronic.servo.protocol import (
    ALERT, BROADCAST_ID, ERR, ERR_BITS_1, HW_BITS_1, INST, INST_1, Corrupt, Packet, PacketReader,
    crc16, status_packet, status_packet1, wire_bytes_s,
)
from animatronic.servo.sim.model import SimServo, SimString

__all__ = ["SimServer", "Reply", "Record", "CONTROL", "control", "HANDLERS_1", "HANDLERS_2"]

#: Names of the control calls (see :func:`control`).
CONTROL: set[str] = set()


def control(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Mark a :class:`SimServer` method as callable from outside (:meth:`SimServer.call`)."""
    CONTROL.add(fn.__name__)
    return fn


class Reply(NamedTuple):
    """Bytes the servos send and the moment their last byte has crossed the wire."""

    at: float
    data: bytes


class Record(NamedTuple):
    """One packet the virtual bus received.

    A tuple, not a dataclass: a long show records hundreds of thousands of them, and
    tuples of plain values are not walked by the garbage collector.

    Attributes
    ----------
    t : float
        When the bus read it (the caller's clock: ``time.monotonic()`` on the pty).
    inst, id : int
        ``inst`` is -1 for a corrupt packet.
    params, raw : bytes
    corrupt : bool
    end : float
        When its last byte had crossed the wire at the line rate.
    protocol : int
    """

    t: float
    inst: int
    id: int
    params: bytes
    raw: bytes
    corrupt: bool = False
    end: float = 0.0
    protocol: int = 2


# Which instructions a Status Return Level of 1 still answers.
_READS = {"ping", "read", "sync_read", "fast_sync_read", "bulk_read", "fast_bulk_read"}


class SimServer:
    """The servos on one virtual bus and the dispatchers of both protocols.

    Parameters
    ----------
    servos : iterable of SimServo
    baud : int
        Line rate the wire time is counted at while :attr:`line_baud` is unknown.
    wire : bool
        Model the wire time and Return Delay Time (``False``: replies at once).

    Attributes
    ----------
    line_baud : int or None
        The client's line rate (read from the pseudo-terminal); with :attr:`check_baud`
        servos at another rate do not hear it.
    received : list of Record
    tally : dict of str to int
    """

    def __init__(self, servos: Iterable[SimServo], *, baud: int = 1_000_000, wire: bool = True) -> None:
        self.servos: dict[int, SimServo] = {s.id: s for s in servos}
        self.reader = PacketReader()
        #: Every packet received, in order.
        self.received: list[Record] = []
        self.baud = baud
        self.wire = wire
        self.line_baud: int | None = None
        self.check_baud = False
        self.corrupt_every = 0  # flip the CRC of every N-th status packet (0: never)
        self.stale = 0  # precede the next N READ replies with a data-less status (a late reply)
        self.tally = {"packets": 0, "corrupt_in": 0, "corrupt_out": 0, "status": 0}
        self._status_count = 0
        self._line_free = 0.0  # when the wire is next idle
        self._now = 0.0
        self._out: list[Reply] = []

    # -- bytes in, bytes out --------------------------------------------------------------

    def byte_s(self) -> float:
        """Seconds per byte at the line rate."""
        return wire_bytes_s(self.line_baud or self.baud)

    def receive(self, data: bytes, now: float, *, sent: float | None = None) -> list[Reply]:
        """Take the bytes read at ``now`` (that left the client at ``sent``, if known:
        their wire time counts from then); return what the servos send back, and when."""
        self._out = []
        self._now = now
        start = now if sent is None else min(sent, now)
        for p in self.reader.feed(data, now):
            end = max(start, self._line_free) + (len(p.raw) * self.byte_s() if self.wire else 0.0)
            self._line_free = end
            if isinstance(p, Corrupt):
                self.tally["corrupt_in"] += 1
                self.received.append(Record(now, -1, p.id, b"", p.raw, True, end, p.protocol))
                s = self._online(p.id, p.protocol)
                if s is not None:
                    self._status(s, ERR["crc"], b"", "write", p.protocol, end)
                continue
            self.tally["packets"] += 1
            self.received.append(Record(now, p.inst, p.id, p.params, p.raw, False, end, p.protocol))
            handlers = HANDLERS_2 if p.protocol == 2 else HANDLERS_1
            handler = handlers.get(p.inst)
            targets = self._targets(p.id, p.protocol)
            for s in targets:
                s.touch(end)
            if handler is None:
                if p.id != BROADCAST_ID and targets:
                    self._status(targets[0], ERR["instruction"], b"", "write", p.protocol, end)
                continue
            handler(self, p, targets, end)
        return self._out

    def exchange(self, data: bytes, now: float) -> bytes:
        """:meth:`receive`, joined: every byte the servos send back (tests)."""
        return b"".join(r.data for r in self.receive(data, now))

    def _hears(self, s: SimServo, protocol: int) -> bool:
        return s.online and s.protocol == protocol and (not self.check_baud or self.line_baud is None or s.baud == self.line_baud)

    def _online(self, dxl_id: int, protocol: int = 2) -> SimServo | None:
        s = self.servos.get(dxl_id)
        return s if s is not None and self._hears(s, protocol) else None

    def _targets(self, dxl_id: int, protocol: int) -> list[SimServo]:
        if dxl_id == BROADCAST_ID:
            return [s for _, s in sorted(self.servos.items()) if self._hears(s, protocol)]
        s = self._online(dxl_id, protocol)
        return [s] if s else []

    def _send(self, pkt: bytes, after: float, delay: float) -> None:
        """Put ``pkt`` on the wire ``delay`` s after ``after`` (or once the wire is free)."""
        if not self.wire:
            self._out.append(Reply(self._now, pkt))
            return
        start = max(after, self._line_free) + delay
        end = start + len(pkt) * self.byte_s()
        self._line_free = end
        self._out.append(Reply(end, pkt))

    def _answers(self, s: SimServo, kind: str) -> bool:
        level = s.status_return_level
        return kind == "ping" or level == 2 or (level == 1 and kind in _READS)

    def _status(self, s: SimServo, error: int, params: bytes, kind: str, protocol: int, t: float,
                dxl_id: int | None = None) -> None:
        """Queue ``s``'s status packet (if its Status Return Level answers ``kind``)."""
        if not self._answers(s, kind):
            return
        i = s.id if dxl_id is None else dxl_id
        if protocol == 2:
            pkt = status_packet(i, error | (ALERT if s.hardware_error else 0), params)
        else:
            bits = ERR_BITS_1.get(error, 0x40) | sum(b1 for hw, b1 in HW_BITS_1.items() if s.hardware_error & hw)
            pkt = status_packet1(i, bits, params)
        self._send(self._maybe_corrupt(pkt), t, s.return_delay_s)

    def _maybe_corrupt(self, pkt: bytes) -> bytes:
        self._status_count += 1
        self.tally["status"] += 1
        if self.corrupt_every and self._status_count % self.corrupt_every == 0:
            self.tally["corrupt_out"] += 1
            return pkt[:-1] + bytes([pkt[-1] ^ 0x5A])
        return pkt

    def _rekey(self) -> None:
        self.servos = {s.id: s for s in self.servos.values()}

    # -- Protocol 2.0 instructions -------------------------------------------------------------

    def _ping(self, p: Packet, targets: list[SimServo], t: float) -> None:
        for s in targets:
            params = struct.pack("<HB", s.model.number, s.model.firmware) if p.protocol == 2 else b""
            self._status(s, 0, params, "ping", p.protocol, t)

    def _read(self, p: Packet, targets: list[SimServo], t: float) -> None:
        if p.id == BROADCAST_ID or not targets:
            return
        s = targets[0]
        if len(p.params) != (4 if p.protocol == 2 else 2):
            self._status(s, ERR["data_length"], b"", "read", p.protocol, t)
            return
        addr, n = struct.unpack("<HH" if p.protocol == 2 else "<BB", p.params)
        err, data = s.read(addr, n, t)
        if self.stale:
            self.stale -= 1
            self._status(s, 0, b"", "read", p.protocol, t)
        self._status(s, err, data, "read", p.protocol, t)

    def _write(self, p: Packet, targets: list[SimServo], t: float) -> None:
        alen = 2 if p.protocol == 2 else 1
        if len(p.params) < alen + 1:
            if p.id != BROADCAST_ID and targets:
                self._status(targets[0], ERR["data_length"], b"", "write", p.protocol, t)
            return
        addr = int.from_bytes(p.params[:alen], "little")
        for s in targets:
            old_id = s.id  # a new id takes effect after the status packet
            if p.inst == INST["write"]:
                err = s.write(addr, p.params[alen:], t)
            else:
                err = s.register(addr, p.params[alen:])
            if p.id != BROADCAST_ID:
                self._status(s, err, b"", "write", p.protocol, t, dxl_id=old_id)
        self._rekey()

    def _action(self, p: Packet, targets: list[SimServo], t: float) -> None:
        for s in targets:
            old_id = s.id
            err = s.action(t)
            if p.id != BROADCAST_ID:
                self._status(s, err, b"", "write", p.protocol, t, dxl_id=old_id)
        self._rekey()

    def _reboot(self, p: Packet, targets: list[SimServo], t: float) -> None:
        for s in targets:
            if p.id != BROADCAST_ID:
                self._status(s, 0, b"", "write", p.protocol, t)
            s.reboot()

    def _factory_reset(self, p: Packet, targets: list[SimServo], t: float) -> None:
        option = p.params[0] if p.params and p.protocol == 2 else 0xFF
        for s in targets:
            if p.id != BROADCAST_ID:
                self._status(s, 0, b"", "write", p.protocol, t)
            s.factory_reset(keep_id=option in (0x01, 0x02), keep_baud=option == 0x02)
        self._rekey()

    def _clear(self, p: Packet, targets: list[SimServo], t: float) -> None:
        for s in targets:
            err = s.clear(p.params, t)
            if p.id != BROADCAST_ID:
                self._status(s, err, b"", "write", p.protocol, t)

    def _sync_write(self, p: Packet, targets: list[SimServo], t: float) -> None:
        prm = p.params
        if p.protocol == 2:
            if len(prm) < 4:
                return
            addr, n = struct.unpack_from("<HH", prm)
            off = 4
        else:
            if len(prm) < 2:
                return
            addr, n = prm[0], prm[1]
            off = 2
        for o in range(off, len(prm) - n, n + 1):
            s = self._online(prm[o], p.protocol)
            if s is not None:
                s.touch(t)
                s.write(addr, prm[o + 1 : o + 1 + n], t)
        self._rekey()

    def _sync_read(self, p: Packet, targets: list[SimServo], t: float) -> None:
        if len(p.params) < 5:
            return
        addr, n = struct.unpack_from("<HH", p.params)
        self._read_each([(dxl_id, addr, n) for dxl_id in p.params[4:]], 2, p.inst == INST["fast_sync_read"], t)

    def _bulk_read(self, p: Packet, targets: list[SimServo], t: float) -> None:
        entries: list[tuple[int, int, int]]
        if p.protocol == 2:
            entries = [struct.unpack_from("<BHH", p.params, o) for o in range(0, len(p.params) - 4, 5)]
        else:  # 1.0: 0x00, then (length, id, address) per servo
            prm = p.params[1:]
            entries = [(prm[o + 1], prm[o + 2], prm[o]) for o in range(0, len(prm) - 2, 3)]
        self._read_each(entries, p.protocol, p.protocol == 2 and p.inst == INST["fast_bulk_read"], t)

    def _read_each(self, entries: list[tuple[int, int, int]], protocol: int, fast: bool, t: float) -> None:
        """A Sync or Bulk Read: each servo of ``entries`` (``(id, address, length)``) that is
        online answers with its own status packet in turn, or (``fast``) its part of one."""
        parts = []
        for dxl_id, addr, n in entries:
            s = self._online(dxl_id, protocol)
            if s is None:
                continue
            s.touch(t)
            err, data = s.read(addr, n, t)
            if fast:
                parts.append((s, err, data))
            else:
                self._status(s, err, data, "read", protocol, t)
        if fast:
            self._fast_status(parts, [n for _, _, n in entries], t)

    def _fast_status(self, parts: list[tuple[SimServo, int, bytes]], sizes: list[int], t: float) -> None:
        """One status packet for a Fast Sync/Bulk Read: per servo ``error, id, data, CRC``
        where each CRC covers the packet up to there; the last one is the packet's own.

        The length field counts every servo that was asked (the first one writes it); a
        servo that does not answer leaves its part out, so the packet ends short and the
        SDK reports it corrupt, while each part before the gap still checks by its CRC.
        Not byte-stuffed: the SDK does not unstuff a fast status packet either.
        """
        parts = [x for x in parts if self._answers(x[0], "read")]
        if not parts:
            return
        length = 1 + sum(k + 4 for k in sizes)
        pkt = bytearray(b"\xff\xff\xfd\x00" + bytes([BROADCAST_ID, length & 0xFF, length >> 8, INST["status"]]))
        for s, err, data in parts:
            pkt += bytes([err | (ALERT if s.hardware_error else 0), s.id]) + data
            c = crc16(pkt)
            pkt += bytes([c & 0xFF, c >> 8])
        self._send(self._maybe_corrupt(bytes(pkt)), t, parts[0][0].return_delay_s)

    def _bulk_write(self, p: Packet, targets: list[SimServo], t: float) -> None:
        prm, off = p.params, 0
        while off + 5 <= len(prm):
            dxl_id, addr, n = struct.unpack_from("<BHH", prm, off)
            s = self._online(dxl_id)
            if s is not None:
                s.touch(t)
                s.write(addr, prm[off + 5 : off + 5 + n], t)
            off += 5 + n
        self._rekey()

    # -- the control API -------------------------------------------------------------------

    def call(self, name: str, args: tuple[Any, ...], now: float) -> Any:
        """Run the control call ``name`` (one of :data:`CONTROL`) at time ``now``."""
        if name not in CONTROL:
            raise ValueError(f"unknown virtual-bus call {name!r}; known: {', '.join(sorted(CONTROL))}")
        self._now = now
        return getattr(self, name)(*args)

    @control
    def records(self, since: int = 0) -> list[Record]:
        """Every packet received (from index ``since``)."""
        return self.received[since:]

    @control
    def count(self) -> int:
        return len(self.received)

    @control
    def counts(self) -> dict[str, int]:
        """Packets, corrupt in and out, status packets, bytes dropped by the reader."""
        return dict(self.tally, dropped=self.reader.dropped, timeouts=self.reader.timeouts)

    @control
    def remove(self, dxl_id: int) -> None:
        """The servo stops answering (and ignores writes), as if its cable came loose."""
        self.servos[dxl_id].online = False

    @control
    def restore(self, dxl_id: int) -> None:
        self.servos[dxl_id].online = True

    @control
    def add(self, dxl_id: int, model: int = ct.DEFAULT_MODEL, position: int | None = None, protocol: int | None = None) -> None:
        """Plug in another servo."""
        self.servos[dxl_id] = SimServo(dxl_id, model, position, now=self._now, protocol=protocol)

    @control
    def corrupt(self, every: int) -> None:
        """Flip the CRC of every ``every``-th status packet (0 turns it off)."""
        self.corrupt_every = int(every)

    @control
    def stale_replies(self, n: int) -> None:
        """Precede each of the next ``n`` READ replies with a data-less status packet from
        the same servo, as a late reply to an earlier instruction looks."""
        self.stale = int(n)

    @control
    def string(self, dxl_id: int, string: SimString | None) -> None:
        """Put a string on a servo's spool (``None`` takes it off)."""
        self.servos[dxl_id].string = string

    @control
    def hold_torque(self, dxl_id: int, on: bool = True) -> None:
        """Another master keeps the servo's torque on: Torque Enable = 0 does not stick, so
        EEPROM writes get an Access Error."""
        self.servos[dxl_id].hold_torque = bool(on)

    @control
    def get(self, dxl_id: int, name: str) -> int:
        """A control-table value of one servo (after advancing its motion)."""
        s = self.servos[dxl_id]
        s.update(self._now)
        return s.get(name)

    @control
    def set(self, dxl_id: int, name: str, value: int) -> None:
        """Poke a control-table value directly (bypasses access rules)."""
        self.servos[dxl_id].set(name, value)

    @control
    def table(self, dxl_id: int) -> bytes:
        """A servo's whole memory."""
        s = self.servos[dxl_id]
        s.update(self._now)
        return bytes(s.mem)

    @control
    def snapshot(self) -> dict[int, dict[str, Any]]:
        """Present position, goal, torque ... of every servo, for the live view."""
        out = {}
        for dxl_id, s in sorted(self.servos.items()):
            s.update(self._now)
            out[dxl_id] = {
                "model": s.model.name, "online": s.online, "present": s.get("present_position"),
                "goal": s.get("goal_position"), "torque": s.get("torque_enable"), "moving": s.get("moving"),
                "current": s.get("present_current") if s.table.has("present_current") else None,
                "hardware_error": s.hardware_error, "baud": s.baud, "protocol": s.protocol,
            }
        return out

    @control
    def goal_frames(self, ids: Iterable[int], since: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Goal Position frames received by Sync Write (and unicast Write), either protocol.

        Returns
        -------
        t : np.ndarray, shape=(n,)
            Read times (``time.monotonic()`` seconds on the pty).
        goals : np.ndarray of int64, shape=(n, len(ids))
            Goal position per id; -1 where the packet did not carry that id.
        """
        ids = list(ids)
        col = {dxl_id: j for j, dxl_id in enumerate(ids)}
        goal = {i: (s.table.item("goal_position")) for i, s in self.servos.items() if i in col}
        ts: list[float] = []
        rows: list[list[int]] = []
        for r in self.received[since:]:
            if r.corrupt:
                continue
            writes = _goal_writes(r)
            if not writes:
                continue
            row = [-1] * len(ids)
            hit = False
            for dxl_id, addr, data in writes:
                j, g = col.get(dxl_id), goal.get(dxl_id)
                if j is not None and g is not None and addr == g.address and len(data) == g.size:
                    row[j] = int.from_bytes(data, "little", signed=g.signed)
                    hit = True
            if hit:
                ts.append(r.t)
                rows.append(row)
        return np.asarray(ts, dtype=float), np.asarray(rows, dtype=np.int64).reshape(len(rows), len(ids))


def _goal_writes(r: Record) -> list[tuple[int, int, bytes]]:
    """``(id, address, data)`` of each write a Write or Sync Write record carries."""
    prm = r.params
    if r.inst == INST["sync_write"]:
        if r.protocol == 2 and len(prm) >= 4:
            addr, n = struct.unpack_from("<HH", prm)
            off = 4
        elif r.protocol == 1 and len(prm) >= 2:
            addr, n, off = prm[0], prm[1], 2
        else:
            return []
        return [(prm[o], addr, prm[o + 1 : o + 1 + n]) for o in range(off, len(prm) - n, n + 1)]
    if r.inst == INST["write"]:
        alen = 2 if r.protocol == 2 else 1
        if len(prm) > alen:
            return [(r.id, int.from_bytes(prm[:alen], "little"), prm[alen:])]
    return []


Handler = Callable[[SimServer, Packet, list[SimServo], float], None]

#: Protocol 2.0 instruction → handler.
HANDLERS_2: dict[int, Handler] = {
    INST["ping"]: SimServer._ping, INST["read"]: SimServer._read, INST["write"]: SimServer._write,
    INST["reg_write"]: SimServer._write, INST["action"]: SimServer._action, INST["reboot"]: SimServer._reboot,
    INST["factory_reset"]: SimServer._factory_reset, INST["clear"]: SimServer._clear,
    INST["sync_write"]: SimServer._sync_write, INST["sync_read"]: SimServer._sync_read,
    INST["fast_sync_read"]: SimServer._sync_read, INST["bulk_read"]: SimServer._bulk_read,
    INST["fast_bulk_read"]: SimServer._bulk_read, INST["bulk_write"]: SimServer._bulk_write,
}
#: Protocol 1.0 instruction → handler (no Sync Read, no Clear; Bulk Read as the MX has it).
HANDLERS_1: dict[int, Handler] = {
    INST_1["ping"]: SimServer._ping, INST_1["read"]: SimServer._read, INST_1["write"]: SimServer._write,
    INST_1["reg_write"]: SimServer._write, INST_1["action"]: SimServer._action, INST_1["reboot"]: SimServer._reboot,
    INST_1["factory_reset"]: SimServer._factory_reset, INST_1["sync_write"]: SimServer._sync_write,
    INST_1["bulk_read"]: SimServer._bulk_read,
}
