"""``sim``: a virtual Dynamixel bus on a pseudo-terminal that speaks real Protocol 2.0.

The real ``dynamixel-sdk`` talks to it unchanged: it opens the pseudo-terminal's slave
path like any ``/dev/ttyUSB0``. Behind the master end a :class:`SimServer` parses every
packet (CRC, byte stuffing), answers PING, READ, WRITE, REG WRITE/ACTION, REBOOT, FACTORY
RESET, SYNC READ/WRITE and BULK READ/WRITE with status packets, keeps a control table per
servo (:mod:`animatronic.servo.controltable`: EEPROM locked while torque is on, read-only
items, position limits, Status Return Level, Bus Watchdog, id and baud changes), moves
each servo from its present position toward its goal at the profile speed, and records
every packet it receives with its arrival time (``time.monotonic()``, the same clock in
every process on Linux).

A servo may pull a :class:`SimString`: slack on one side of its taut point, loaded
(Present Current rising) past it, and unable to move beyond the point where the figure
binds; held there against a goal further on it stalls at full current and, after
``overload_s``, shuts down with an Overload hardware error (torque off, the alert bit in
every status packet) until it is rebooted, as a real X-series servo does. That is what
``servos calibrate`` can be tried on without a robot.

With a ``baud`` the bus also checks the line rate: the client's pseudo-terminal speed
(set by pyserial through termios, read back on the master end) must equal a servo's
Baud Rate item, or the servo does not hear it, as on a real bus.

:class:`VirtualBus` runs the server in a separate process by default, so its reading
loop never competes for the GIL with the player's sending thread; arrival times are then
an outside view of when frames reached the "servos". Fault injection (a servo that stops
answering, corrupt status packets, a port that vanishes) is driven from the parent.

Not modelled: Return Delay Time (replies come at once), FAST SYNC/BULK READ, indirect
addressing (the indirect items are plain memory), current/PWM control, two servos that
share an id (the bus keeps one per id; ``servos set-id`` refuses taken ids), a string
that back-drives a servo whose torque is off.
"""

from __future__ import annotations

import os
import select
import socket
import struct
import subprocess
import termios
import sys
import threading
import time
import tty
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any, NamedTuple

import numpy as np

from animatronic.servo import controltable as ct
from animatronic.servo.protocol import (
    ALERT, BROADCAST_ID, ERR, INST, Corrupt, Packet, PacketReader, status_packet,
)

__all__ = ["SimServo", "SimServer", "SimString", "VirtualBus", "Record", "MODEL_DEFAULT", "OVERLOAD", "line_rate"]

MODEL_DEFAULT = 1200  # XL330-M288

_GOAL = ct.item("goal_position")
_TORQUE = ct.item("torque_enable")
_ID = ct.item("id")
_WATCHDOG = ct.item("bus_watchdog")
_WATCHDOG_FIRED = 0xFF  # the item reads -1 after the watchdog stopped the servo
_BAUD = ct.item("baud_rate")
_HW_ERROR = ct.item("hardware_error_status")
#: Hardware Error Status bit of an overload (and the Shutdown bit that turns torque off for it).
OVERLOAD = 0x20

#: termios speed constants → bit rates (what pyserial set on the pseudo-terminal).
_TERMIOS_RATES = {getattr(termios, f"B{r}"): r for r in ct.BAUD_CODES.values() if hasattr(termios, f"B{r}")}


def line_rate(fd: int) -> int | None:
    """The bit rate the client set on a pseudo-terminal (``None``: unknown or custom)."""
    try:
        return _TERMIOS_RATES.get(termios.tcgetattr(fd)[4])
    except termios.error:
        return None


@dataclass
class SimString:
    """A string on a virtual servo's spool.

    Attributes
    ----------
    taut : int
        Position (ticks) where the string is just taut: on the far side of ``bind`` it
        is slack and the servo turns freely.
    bind : int
        Position where the figure binds: the servo cannot turn past it.
    overload_s : float
        Seconds of stalling against the bind before the Overload shutdown.
    """

    taut: int
    bind: int
    overload_s: float = 1.0

    @property
    def direction(self) -> int:
        """+1 when pulling means larger positions."""
        return 1 if self.bind >= self.taut else -1


def _writable_span(address: int, length: int) -> tuple[list[ct.Item], int]:
    """The items a write of ``length`` bytes at ``address`` covers, or an error number.

    A write must start and end on item boundaries and touch only RW items (gaps between
    items are skipped); otherwise the servo answers Access Error or Data Length Error.
    """
    items = [it for it in ct.ITEMS if it.address < address + length and it.end > address]
    if not items:
        return [], ERR["access"]
    if items[0].address != address or items[-1].end != address + length:
        return [], ERR["data_length"]
    if any(it.access != "RW" for it in items):
        return [], ERR["access"]
    return items, 0


class SimServo:
    """One virtual X-series servo: control-table memory and a motion model.

    Parameters
    ----------
    dxl_id : int
    model : int
        Model number (:data:`animatronic.servo.controltable.MODELS`).
    position : int
        Present (and goal) position at power-up.
    """

    def __init__(self, dxl_id: int, model: int = MODEL_DEFAULT, position: int = 2048) -> None:
        self.model = ct.MODELS.get(model) or ct.Model(model, f"model {model}", 1, 60.0, {})
        self.mem = bytearray(ct.TABLE_SIZE)
        self.online = True
        self._pos = float(position)
        self._last = time.monotonic()
        self._last_comm = self._last
        self._speed = 0.0  # ticks/s of the current move (time-based profiles)
        self._registered: tuple[int, bytes] | None = None
        self.string: SimString | None = None
        self._stall_since: float | None = None
        #: Another master keeps the torque on: a write of Torque Enable = 0 does not stick.
        self.hold_torque = False
        self.factory_reset(keep_id=False)
        self.set("id", dxl_id)
        self.set("goal_position", position)
        self.set("present_position", position)

    # -- memory --------------------------------------------------------------------------

    @property
    def id(self) -> int:
        return self.mem[_ID.address]

    @property
    def baud(self) -> int | None:
        """The bit rate its Baud Rate item selects."""
        return ct.BAUD_CODES.get(self.mem[_BAUD.address])

    def get(self, name: str) -> int:
        it = ct.item(name)
        raw = bytes(self.mem[it.address : it.end])
        return int.from_bytes(raw, "little", signed=it.signed)

    def set(self, name: str, value: int) -> None:
        """Poke a value, bypassing access rules (power-up state, tests, the monitor)."""
        it = ct.item(name)
        self.mem[it.address : it.end] = int(value).to_bytes(it.size, "little", signed=it.signed and value < 0)
        if name == "present_position":
            self._pos = float(value)

    def factory_reset(self, *, keep_id: bool = True, keep_baud: bool = False) -> None:
        dxl_id, baud = self.mem[_ID.address], self.mem[8]
        self.mem[:] = bytes(ct.TABLE_SIZE)
        for it in ct.ITEMS:
            v = self.model.defaults.get(it.name, it.default)
            self.mem[it.address : it.end] = int(v).to_bytes(it.size, "little", signed=it.signed and v < 0)
        self.set("model_number", self.model.number)
        self.set("firmware_version", self.model.firmware)
        if keep_id:
            self.mem[_ID.address] = dxl_id
        if keep_baud:
            self.mem[8] = baud
        self.set("present_position", round(self._pos))
        self.set("goal_position", round(self._pos))

    def reboot(self) -> None:
        """RAM back to its defaults; EEPROM and the position are kept."""
        eeprom = bytes(self.mem[: ct.EEPROM_END])
        self.factory_reset()
        self.mem[: ct.EEPROM_END] = eeprom

    # -- motion ---------------------------------------------------------------------------

    def _max_speed(self) -> float:
        """Ticks per second the servo moves at for the current profile."""
        rpm_limit = min(self.model.no_load_rpm, self.get("velocity_limit") * ct.RPM_PER_UNIT or self.model.no_load_rpm)
        if self.get("drive_mode") & 0x04:  # time-based profile: speed fixed when the goal was set
            return self._speed or rpm_limit / 60.0 * ct.TICKS_PER_REV
        pv = self.get("profile_velocity")
        rpm = rpm_limit if pv == 0 else min(pv * ct.RPM_PER_UNIT, rpm_limit)
        return rpm / 60.0 * ct.TICKS_PER_REV

    def update(self, now: float) -> None:
        """Advance the motion model and the watchdog to ``now``."""
        dt = max(0.0, now - self._last)
        self._last = now
        torque = self.mem[_TORQUE.address] == 1
        wd = self.mem[_WATCHDOG.address]
        if torque and 0 < wd < 128 and now - self._last_comm > wd * 0.020:
            # Bus Watchdog: no packet for too long → stop where it is, refuse goals.
            self.mem[_WATCHDOG.address] = _WATCHDOG_FIRED
            self.set("goal_position", round(self._pos))
        vel = 0.0
        st = self.string
        goal = self.get("goal_position")
        arrived = now  # when the horn got where it is now (the motion is integrated lazily)
        if torque:
            target = goal
            if st is not None and st.direction * (goal - st.bind) > 0:
                target = st.bind  # the figure binds: the horn goes no further
            speed = self._max_speed()
            step = speed * dt
            d = target - self._pos
            if abs(d) <= step:
                new = float(target)
                arrived = now - dt + (abs(d) / speed if speed > 0 else 0.0)
            else:
                new = self._pos + (step if d > 0 else -step)
            vel = (new - self._pos) / dt if dt > 0 else 0.0
            self._pos = new
        if st is not None:
            self._string_load(now, arrived, torque, goal, st)
        p = round(self._pos)
        self.set("present_position", p)
        self.set("present_velocity", round(vel / ct.TICKS_PER_REV * 60.0 / ct.RPM_PER_UNIT))
        moving = abs(self.get("goal_position") - p) > self.get("moving_threshold")
        self.mem[122] = int(moving)
        self.mem[123] = int(moving) | (0 if moving else 0x01)
        self.set("realtime_tick", int(now * 1000) % 32768)

    def _string_load(self, now: float, arrived: float, torque: bool, goal: int, st: SimString) -> None:
        """Present Current from the string's tension; the stall and the Overload shutdown."""
        d = st.direction
        full = 1000 if self.model.name.startswith("XL430") else max(1, self.get("current_limit"))  # XL430: load in 0.1 %
        stalled = torque and d * (goal - st.bind) > self.get("moving_threshold") and abs(self._pos - st.bind) < 1.0
        if not torque:
            current = 0
        elif stalled:
            current = full
        else:
            stretch = d * (self._pos - st.taut)
            span = max(1, abs(st.bind - st.taut))
            current = round(0.6 * full * min(1.0, stretch / span)) if stretch > 0 else 0
        self.set("present_current", d * current)
        if not stalled:
            self._stall_since = None
            return
        if self._stall_since is None:
            self._stall_since = arrived
        if now - self._stall_since >= st.overload_s and self.get("shutdown") & OVERLOAD:
            self.mem[_HW_ERROR.address] |= OVERLOAD
            self.mem[_TORQUE.address] = 0
            self._stall_since = None
            self.set("present_current", 0)

    def touch(self, now: float) -> None:
        """A packet for this servo arrived (feeds the Bus Watchdog)."""
        self.update(now)
        self._last_comm = now

    # -- instructions ---------------------------------------------------------------------

    def read(self, address: int, length: int, now: float) -> tuple[int, bytes]:
        self.update(now)
        if length <= 0 or address + length > ct.TABLE_SIZE:
            return ERR["access"], b""
        return 0, bytes(self.mem[address : address + length])

    def write(self, address: int, data: bytes, now: float) -> int:
        """Apply a WRITE; returns the status error number (0 = done)."""
        self.update(now)
        items, err = _writable_span(address, len(data))
        if err:
            return err
        torque = self.mem[_TORQUE.address] == 1
        if torque and any(it.area == "eeprom" for it in items):
            return ERR["access"]
        values = {}
        for it in items:
            off = it.address - address
            values[it.name] = int.from_bytes(data[off : off + it.size], "little", signed=it.signed)
        if "goal_position" in values or "goal_velocity" in values:
            if self.mem[_WATCHDOG.address] == _WATCHDOG_FIRED:
                return ERR["data_range"]
        if "goal_position" in values:
            g = values["goal_position"]
            mode = self.get("operating_mode")
            lo, hi = (self.get("min_position_limit"), self.get("max_position_limit")) if mode == 3 else (-1_048_575, 1_048_575)
            if not lo <= g <= hi:
                return ERR["data_limit"]
        if "bus_watchdog" in values and values["bus_watchdog"] > 127:
            return ERR["data_range"]
        if "id" in values and not 0 <= values["id"] <= 252:
            return ERR["data_range"]
        if "baud_rate" in values and values["baud_rate"] not in ct.BAUD_CODES:
            return ERR["data_range"]
        for it in items:
            off = it.address - address
            self.mem[it.address : it.end] = data[off : off + it.size]
        if values.get("torque_enable") == 0 and self.hold_torque and torque:
            self.mem[_TORQUE.address] = 1  # another master turned it straight back on
        if values.get("torque_enable") == 1 and self.mem[_HW_ERROR.address]:
            self.mem[_TORQUE.address] = 0  # after a shutdown only a reboot brings torque back
            return 0
        if values.get("torque_enable") == 1 and not torque:
            # Torque on: hold where the horn is instead of jumping to an old goal.
            self.set("goal_position", round(self._pos))
        if "goal_position" in values and self.get("drive_mode") & 0x04:
            pv = self.get("profile_velocity")
            self._speed = abs(values["goal_position"] - self._pos) / (pv / 1000.0) if pv else 0.0
        return 0


class Record(NamedTuple):
    """One packet the virtual bus received: arrival time, instruction, id, parameters.

    A tuple, not a dataclass: a long show records hundreds of thousands of them, and
    tuples of plain values are not walked by the garbage collector.
    """

    t: float
    inst: int
    id: int
    params: bytes
    raw: bytes
    corrupt: bool = False


class SimServer:
    """The servos on one virtual bus and the Protocol 2.0 dispatcher.

    Feed it the bytes that came down the wire with :meth:`receive`; it returns the bytes
    the servos answer. Everything it received is kept in :attr:`records`.
    """

    def __init__(self, servos: Iterable[SimServo]) -> None:
        self.servos: dict[int, SimServo] = {s.id: s for s in servos}
        self.reader = PacketReader()
        self.records: list[Record] = []
        self.corrupt_every = 0  # flip the CRC of every N-th status packet (0: never)
        self.stale = 0  # precede the next N READ replies with a data-less status (a late reply)
        #: Bit rate the client's line runs at; servos at another rate do not hear it (None: any).
        self.line_baud: int | None = None
        #: Follow the pseudo-terminal's line rate (see :func:`line_rate`).
        self.check_baud = False
        self._status_count = 0
        self.counts = {"packets": 0, "corrupt_in": 0, "corrupt_out": 0, "status": 0}

    # -- bytes in, bytes out --------------------------------------------------------------

    def receive(self, data: bytes, now: float) -> bytes:
        out = bytearray()
        for p in self.reader.feed(data):
            if isinstance(p, Corrupt):
                self.counts["corrupt_in"] += 1
                self.records.append(Record(now, -1, p.id, b"", p.raw, corrupt=True))
                s = self._online(p.id)
                if s is not None:
                    out += self._status(s, ERR["crc"])
                continue
            self.counts["packets"] += 1
            self.records.append(Record(now, p.inst, p.id, p.params, p.raw))
            out += self.handle(p, now)
        return bytes(out)

    def _hears(self, s: SimServo) -> bool:
        return s.online and (self.line_baud is None or s.baud == self.line_baud)

    def _online(self, dxl_id: int) -> SimServo | None:
        s = self.servos.get(dxl_id)
        return s if s is not None and self._hears(s) else None

    def _targets(self, dxl_id: int) -> list[SimServo]:
        if dxl_id == BROADCAST_ID:
            return [s for _, s in sorted(self.servos.items()) if self._hears(s)]
        s = self._online(dxl_id)
        return [s] if s else []

    def _status(self, s: SimServo, error: int, params: bytes = b"", *, kind: str = "write", dxl_id: int | None = None) -> bytes:
        level = s.get("status_return_level")
        if kind != "ping" and (level == 0 or (level == 1 and kind != "read")):
            return b""
        if s.mem[_HW_ERROR.address]:
            error |= ALERT  # a hardware error is flagged in every status packet
        pkt = status_packet(s.id if dxl_id is None else dxl_id, error, params)
        self._status_count += 1
        self.counts["status"] += 1
        if self.corrupt_every and self._status_count % self.corrupt_every == 0:
            self.counts["corrupt_out"] += 1
            pkt = pkt[:-1] + bytes([pkt[-1] ^ 0x5A])
        return pkt

    def _rekey(self) -> None:
        self.servos = {s.id: s for s in self.servos.values()}

    def handle(self, p: Packet, now: float) -> bytes:
        """Carry out one instruction; returns the status packets (maybe none)."""
        targets = self._targets(p.id)
        for s in targets:
            s.touch(now)
        unicast = p.id != BROADCAST_ID
        prm = p.params
        out = bytearray()
        if p.inst == INST["ping"]:
            for s in targets:
                out += self._status(s, 0, struct.pack("<HB", s.model.number, s.model.firmware), kind="ping")
        elif p.inst == INST["read"]:
            if unicast and targets:
                if len(prm) != 4:
                    return self._status(targets[0], ERR["data_length"], kind="read")
                addr, n = struct.unpack("<HH", prm)
                err, data = targets[0].read(addr, n, now)
                if self.stale:
                    self.stale -= 1
                    out += self._status(targets[0], 0)
                out += self._status(targets[0], err, data, kind="read")
        elif p.inst in (INST["write"], INST["reg_write"]):
            if len(prm) < 3:
                return self._status(targets[0], ERR["data_length"]) if unicast and targets else b""
            addr = prm[0] | prm[1] << 8
            for s in targets:
                old_id = s.id  # a new id takes effect after the status packet
                if p.inst == INST["write"]:
                    err = s.write(addr, prm[2:], now)
                else:
                    s._registered, err = (addr, bytes(prm[2:])), 0
                    s.mem[69] = 1
                if unicast:
                    out += self._status(s, err, dxl_id=old_id)
            self._rekey()
        elif p.inst == INST["action"]:
            for s in targets:
                old_id = s.id
                if s._registered is not None:
                    err = s.write(s._registered[0], s._registered[1], now)
                    s._registered, s.mem[69] = None, 0
                else:
                    err = ERR["result_fail"]
                if unicast:
                    out += self._status(s, err, dxl_id=old_id)
            self._rekey()
        elif p.inst == INST["reboot"]:
            for s in targets:
                if unicast:
                    out += self._status(s, 0)
                s.reboot()
        elif p.inst == INST["factory_reset"]:
            option = prm[0] if prm else 0xFF
            for s in targets:
                if unicast:
                    out += self._status(s, 0)
                s.factory_reset(keep_id=option in (0x01, 0x02), keep_baud=option == 0x02)
            self._rekey()
        elif p.inst == INST["sync_write"]:
            if len(prm) >= 4:
                addr, n = struct.unpack_from("<HH", prm)
                for off in range(4, len(prm) - n, n + 1):
                    s = self._online(prm[off])
                    if s is not None:
                        s.touch(now)
                        s.write(addr, prm[off + 1 : off + 1 + n], now)
                self._rekey()
        elif p.inst == INST["sync_read"]:
            if len(prm) >= 5:
                addr, n = struct.unpack_from("<HH", prm)
                for dxl_id in prm[4:]:
                    s = self._online(dxl_id)
                    if s is not None:
                        s.touch(now)
                        err, data = s.read(addr, n, now)
                        out += self._status(s, err, data, kind="read")
        elif p.inst == INST["bulk_read"]:
            for off in range(0, len(prm) - 4, 5):
                dxl_id, addr, n = struct.unpack_from("<BHH", prm, off)
                s = self._online(dxl_id)
                if s is not None:
                    s.touch(now)
                    err, data = s.read(addr, n, now)
                    out += self._status(s, err, data, kind="read")
        elif p.inst == INST["bulk_write"]:
            off = 0
            while off + 5 <= len(prm):
                dxl_id, addr, n = struct.unpack_from("<BHH", prm, off)
                s = self._online(dxl_id)
                if s is not None:
                    s.touch(now)
                    s.write(addr, prm[off + 5 : off + 5 + n], now)
                off += 5 + n
            self._rekey()
        elif unicast and targets:
            out += self._status(targets[0], ERR["instruction"])
        return bytes(out)

    # -- views ----------------------------------------------------------------------------

    def goal_frames(self, ids: list[int], since: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Goal Position frames received by Sync Write (and unicast Write) to address 116.

        Returns
        -------
        t : np.ndarray, shape=(n,)
            Arrival times (``time.monotonic()`` seconds).
        goals : np.ndarray of int64, shape=(n, len(ids))
            Goal position per id; -1 where the frame did not carry that id.
        """
        col = {dxl_id: j for j, dxl_id in enumerate(ids)}
        ts: list[float] = []
        rows: list[list[int]] = []
        for r in self.records[since:]:
            if r.corrupt or len(r.params) < 4:
                continue
            if r.inst == INST["sync_write"]:
                addr, n = struct.unpack_from("<HH", r.params)
                if addr != _GOAL.address or n != 4:
                    continue
                row = [-1] * len(ids)
                for off in range(4, len(r.params) - 4, 5):
                    j = col.get(r.params[off])
                    if j is not None:
                        row[j] = int.from_bytes(r.params[off + 1 : off + 5], "little", signed=True)
            elif r.inst == INST["write"] and r.params[:2] == bytes([_GOAL.address, 0]) and len(r.params) == 6:
                j = col.get(r.id)
                if j is None:
                    continue
                row = [-1] * len(ids)
                row[j] = int.from_bytes(r.params[2:6], "little", signed=True)
            else:
                continue
            ts.append(r.t)
            rows.append(row)
        return np.asarray(ts, dtype=float), np.asarray(rows, dtype=np.int64).reshape(len(rows), len(ids))


# -- serving on a pseudo-terminal ---------------------------------------------------------------


def _make_server(config: Mapping[str, Any]) -> SimServer:
    servos = [SimServo(int(i), int(m), int(config.get("positions", {}).get(i, 2048))) for i, m in config["servos"].items()]
    baud = config.get("baud")
    strings = config.get("strings", {})
    for s in servos:
        if baud is not None:
            s.mem[_BAUD.address] = ct.baud_code(baud)
        if s.id in strings:
            s.string = SimString(*strings[s.id])
    server = SimServer(servos)
    server.check_baud = baud is not None
    return server


def _command(server: SimServer, cmd: str, args: tuple, now: float) -> Any:
    """The control channel: what the parent may ask the virtual bus."""
    if cmd == "records":
        (since,) = args
        return server.records[since:]
    if cmd == "goal_frames":
        ids, since = args
        return server.goal_frames(list(ids), since)
    if cmd == "count":
        return len(server.records)
    if cmd == "remove":
        server.servos[args[0]].online = False
        return None
    if cmd == "restore":
        server.servos[args[0]].online = True
        return None
    if cmd == "add":
        dxl_id, model, position = args
        server.servos[dxl_id] = SimServo(dxl_id, model, position)
        return None
    if cmd == "corrupt":
        server.corrupt_every = int(args[0])
        return None
    if cmd == "stale":
        server.stale = int(args[0])
        return None
    if cmd == "string":
        dxl_id, taut, bind, overload_s = args
        server.servos[dxl_id].string = None if taut is None else SimString(int(taut), int(bind), float(overload_s))
        return None
    if cmd == "hold_torque":
        dxl_id, on = args
        server.servos[dxl_id].hold_torque = bool(on)
        return None
    if cmd == "get":
        dxl_id, name = args
        s = server.servos[dxl_id]
        s.update(now)
        return s.get(name)
    if cmd == "set":
        dxl_id, name, value = args
        server.servos[dxl_id].set(name, value)
        return None
    if cmd == "table":
        s = server.servos[args[0]]
        s.update(now)
        return bytes(s.mem)
    if cmd == "snapshot":
        # Present position, goal, torque of every servo, for the live monitor.
        out = {}
        for dxl_id, s in sorted(server.servos.items()):
            s.update(now)
            out[dxl_id] = {
                "model": s.model.name, "online": s.online, "present": s.get("present_position"),
                "goal": s.get("goal_position"), "torque": s.get("torque_enable"), "moving": s.get("moving"),
                "current": s.get("present_current"), "hardware_error": s.get("hardware_error_status"),
                "baud": s.baud,
            }
        return out
    if cmd == "counts":
        return dict(server.counts, dropped=server.reader.dropped)
    raise ValueError(f"unknown virtual-bus command {cmd!r}")


def _serve(master: int, conn: Any, server: SimServer) -> None:
    """Answer the pseudo-terminal and the control channel until told to stop.

    Blocks in ``poll`` between packets: the loop costs nothing while the bus is idle.
    """
    poller = select.poll()
    poller.register(master, select.POLLIN)
    poller.register(conn.fileno(), select.POLLIN)
    while True:
        for fd, _ in poller.poll():
            if fd == master:
                try:
                    data = os.read(master, 65536)
                except OSError:
                    return
                now = time.monotonic()
                if server.check_baud:
                    server.line_baud = line_rate(master)
                out = server.receive(data, now)
                if out:
                    os.write(master, out)
            else:
                try:
                    cmd, args = conn.recv()
                except (EOFError, OSError):
                    return
                if cmd == "stop":
                    conn.send(("ok", None))
                    return
                try:
                    conn.send(("ok", _command(server, cmd, args, time.monotonic())))
                except Exception as exc:  # noqa: BLE001 - report to the parent, keep serving
                    conn.send(("error", f"{type(exc).__name__}: {exc}"))


def _open_pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


def _child_entry(fd: int, realtime: bool = False) -> None:
    """Entry point of the virtual-bus process (``fd``: its end of the control socket)."""
    import signal

    if realtime:
        # Real servos answer from their own microcontroller; a virtual one should not
        # wait behind whatever else the machine runs, or its arrival times would
        # measure the scheduler instead of the player. Above the player's sender (10).
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        except (AttributeError, PermissionError, OSError):
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _child_main(Connection(fd))


def _child_main(conn: Any) -> None:
    """Serve one virtual bus: read the config, open the pty, report its path, serve."""
    import gc

    config = conn.recv()
    master, slave, path = _open_pty()
    server = _make_server(config)
    gc.freeze()  # what exists now never needs collecting: keep collections short
    conn.send(("ready", path))
    try:
        _serve(master, conn, server)
    finally:
        # Closing the master is what a vanished port looks like to the client (EIO).
        os.close(master)
        os.close(slave)


class VirtualBus:
    """A virtual Dynamixel bus: servos behind a pseudo-terminal path the SDK can open.

    Parameters
    ----------
    servos : mapping of id to model number, or iterable of ids
        The servos on the bus (model XL330-M288 when only ids are given).
    positions : mapping of id to int, optional
        Power-up present positions (default 2048).
    process : bool
        Serve from a separate process (default) so that the server never takes the GIL
        from the caller's threads; ``False`` serves from a thread (quicker to start).
    realtime : bool
        Ask for real-time (SCHED_FIFO) priority for the server process, as a servo's own
        microcontroller would have; silently refused without the privilege.
    baud : int, optional
        The servos' Baud Rate at power-up; the bus then checks the client's line rate
        (a servo at another rate does not hear it). ``None``: any line rate works.
    strings : mapping of id to SimString, optional
        Strings on the servos' spools (a stall past the bind, load past taut).

    Examples
    --------
    >>> with VirtualBus(range(1, 10)) as vb:          # doctest: +SKIP
    ...     port = PortHandler(vb.port)               # the real SDK, unchanged
    """

    def __init__(
        self,
        servos: Mapping[int, int] | Iterable[int],
        *,
        positions: Mapping[int, int] | None = None,
        process: bool = True,
        realtime: bool = True,
        baud: int | None = None,
        strings: Mapping[int, SimString] | None = None,
    ) -> None:
        table = dict(servos) if isinstance(servos, Mapping) else {int(i): MODEL_DEFAULT for i in servos}
        for dxl_id in table:
            if not 0 <= dxl_id <= 252:
                raise ValueError(f"Dynamixel ids are 0..252, got {dxl_id}")
        if baud is not None:
            ct.baud_code(baud)  # ValueError for a rate the servos cannot run at
        self.config = {
            "servos": table, "positions": dict(positions or {}), "baud": baud,
            "strings": {int(i): (st.taut, st.bind, st.overload_s) for i, st in (strings or {}).items()},
        }
        self.process = process
        self.realtime = realtime
        self.port = ""
        self._conn: Any = None
        self._worker: Any = None
        self._lock = threading.Lock()

    def start(self) -> "VirtualBus":
        a, b = socket.socketpair()
        if self.process:
            # A fresh interpreter (not fork: the caller may run audio threads; not
            # multiprocessing's spawn: that re-imports the caller's __main__). Its own
            # session, so a Ctrl-C meant for the player does not kill the servos first.
            fd = b.fileno()
            self._worker = subprocess.Popen(
                [sys.executable, "-c", f"from animatronic.servo.sim import _child_entry; _child_entry({fd}, {self.realtime})"],
                pass_fds=(fd,), stdin=subprocess.DEVNULL, start_new_session=True,
            )
            b.close()
        else:
            self._worker = threading.Thread(target=_child_main, args=(Connection(b.detach()),), daemon=True, name="animatronic-sim")
            self._worker.start()
        conn = Connection(a.detach())
        conn.send(self.config)
        if not conn.poll(30):
            conn.close()
            raise RuntimeError("the virtual bus did not start")
        tag, self.port = conn.recv()
        self._conn = conn
        return self

    def __enter__(self) -> "VirtualBus":
        return self.start() if self._conn is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        return self._conn is not None

    def call(self, cmd: str, *args: Any) -> Any:
        if self._conn is None:
            raise RuntimeError("the virtual bus is not running")
        with self._lock:
            self._conn.send((cmd, args))
            tag, value = self._conn.recv()
        if tag == "error":
            raise RuntimeError(value)
        return value

    # -- what tests, the bench and the monitor ask ------------------------------------------

    def records(self, since: int = 0) -> list[Record]:
        """Every packet received (from index ``since``), with arrival times."""
        return self.call("records", since)

    def goal_frames(self, ids: Iterable[int], since: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`SimServer.goal_frames`."""
        return self.call("goal_frames", tuple(ids), since)

    def count(self) -> int:
        return self.call("count")

    def remove(self, dxl_id: int) -> None:
        """The servo stops answering (and ignores writes), as if its cable came loose."""
        self.call("remove", dxl_id)

    def restore(self, dxl_id: int) -> None:
        self.call("restore", dxl_id)

    def add(self, dxl_id: int, model: int = MODEL_DEFAULT, position: int = 2048) -> None:
        self.call("add", dxl_id, model, position)

    def corrupt(self, every: int) -> None:
        """Flip the CRC of every ``every``-th status packet (0 turns it off)."""
        self.call("corrupt", every)

    def stale_replies(self, n: int) -> None:
        """Precede each of the next ``n`` READ replies with a data-less status packet from
        the same servo, as a late reply to an earlier instruction looks."""
        self.call("stale", n)

    def string(self, dxl_id: int, string: SimString | None) -> None:
        """Put a string on a servo's spool (``None`` takes it off)."""
        if string is None:
            self.call("string", dxl_id, None, None, 0.0)
        else:
            self.call("string", dxl_id, string.taut, string.bind, string.overload_s)

    def hold_torque(self, dxl_id: int, on: bool = True) -> None:
        """Another master keeps the servo's torque on: Torque Enable = 0 does not stick, so
        EEPROM writes get an Access Error."""
        self.call("hold_torque", dxl_id, on)

    def get(self, dxl_id: int, name: str) -> int:
        """A control-table value of one servo (after advancing its motion)."""
        return self.call("get", dxl_id, name)

    def set(self, dxl_id: int, name: str, value: int) -> None:
        """Poke a control-table value directly (bypasses access rules)."""
        self.call("set", dxl_id, name, value)

    def table(self, dxl_id: int) -> bytes:
        return self.call("table", dxl_id)

    def snapshot(self) -> dict[int, dict[str, Any]]:
        return self.call("snapshot")

    def counts(self) -> dict[str, int]:
        return self.call("counts")

    def close(self) -> None:
        """Stop serving; the pseudo-terminal goes away (clients see the port vanish)."""
        if self._conn is None:
            return
        try:
            self.call("stop")
        except (OSError, EOFError, RuntimeError):
            pass
        self._conn.close()
        self._conn = None
        if self.process:
            try:
                self._worker.wait(5)
            except subprocess.TimeoutExpired:
                self._worker.kill()
                self._worker.wait()
        else:
            self._worker.join(5)
