"""Dynamixel X-series servos over Protocol 2.0, through ``dynamixel-sdk``.

Per frame the player sends one Sync Write of Goal Position (address 116, 4 bytes) for
every servo; between frames it may Sync Read Present Position (132) to notice a servo
that stopped answering. At start each servo is pinged, put in position mode with its
position limits from the show's channel (EEPROM: only with torque off, and only written
when different, to spare the EEPROM), given a Profile Velocity from the channel's speed
limit, a Bus Watchdog, and torque.

USB-serial adapters (FTDI, as in the U2D2) hold replies for their latency timer, 16 ms by
default; set it to 1 ms (:func:`latency_advice`). It does not delay writes.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import select
import struct
import termios
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import serial
from dynamixel_sdk import INST_READ, COMM_PORT_BUSY, COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

from animatronic.errors import UserError
from animatronic.servo import controltable as ct
from animatronic.servo.bus import BusError, PortGone, ServoBus, ServoErrors, ServoInfo
from animatronic.show.model import Channel

__all__ = ["DynamixelBus", "latency_timer", "latency_advice", "ticks_s_to_profile_velocity", "error_text"]

#: What goes wrong on a serial port that vanished: pyserial, the OS, termios.
_PORT_ERRORS = (serial.SerialException, OSError, termios.error)

_GOAL = ct.item("goal_position")
_PRESENT = ct.item("present_position")
#: Misses in a row before a servo is reported as not answering (a loaded machine can be late once).
_MISSES_TO_REPORT = 3
#: Seconds between retries of a servo that stopped answering.
_RETRY_S = 2.0
#: Reply latency allowed while setting up and scanning, where nothing is due on a clock:
#: a patient wait instead of a "no answer" from a busy machine or a slow adapter.
_SETUP_LATENCY_MS = 20.0


def latency_timer(port: str) -> int | None:
    """The FTDI latency timer (ms) of a USB-serial port, or ``None`` if it has none."""
    try:
        name = Path(os.path.realpath(port)).name
    except OSError:
        return None
    if not re.fullmatch(r"ttyUSB\d+", name):
        return None
    try:
        return int(Path(f"/sys/bus/usb-serial/devices/{name}/latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


def latency_advice(port: str) -> str | None:
    """One line of advice when the port's latency timer is above 1 ms."""
    lt = latency_timer(port)
    if lt is None or lt <= 1:
        return None
    name = Path(os.path.realpath(port)).name
    return (
        f"{port}: USB latency timer is {lt} ms, so every reply waits up to {lt} ms; set it to 1 ms: "
        f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{name}/latency_timer"
    )


def ticks_s_to_profile_velocity(ticks_per_s: float) -> int:
    """Profile Velocity (units of 0.229 rev/min) for a speed in ticks/s; 0 = no limit."""
    if not math.isfinite(ticks_per_s) or ticks_per_s <= 0:
        return 0
    rpm = ticks_per_s / ct.TICKS_PER_REV * 60.0
    return max(1, math.ceil(rpm / ct.RPM_PER_UNIT))


class _Port(PortHandler):
    """The SDK's port with a reply timeout that follows the adapter's real latency.

    The SDK assumes 16 ms (the FTDI default) on every port, so a missing servo would cost
    34 ms of the sending thread's time; with the timer at 1 ms (or a pseudo-terminal) a
    few milliseconds are enough.
    """

    def __init__(self, port_name: str, latency_ms: float) -> None:
        super().__init__(port_name)
        self.latency_ms = latency_ms

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 - SDK name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0


class DynamixelBus(ServoBus):
    """Dynamixel X-series servos on one serial port (Protocol 2.0).

    Parameters
    ----------
    port : str
        Serial device (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``, a pseudo-terminal).
    baud : int
        Bit rate the servos are set to (default 1 Mbps).
    latency_ms : float, optional
        Reply latency of the adapter; read from the FTDI latency timer when not given.
    """

    kind = "dynamixel"
    units = "ticks"
    can_monitor = True

    def __init__(self, port: str, baud: int = 1_000_000, *, latency_ms: float | None = None) -> None:
        super().__init__(port)
        self.baud = baud
        lt = latency_timer(port)
        self.latency_ms = float(latency_ms if latency_ms is not None else (lt if lt is not None else 2.0))
        self._port: _Port | None = None
        self._ph = PacketHandler(2.0)
        self._gw: GroupSyncWrite | None = None
        self._ids: list[int] = []
        self._cols: list[tuple[int, int]] = []
        self._misses: dict[int, int] = {}
        self._last_retry = 0.0
        self._pack = struct.Struct("<i").pack
        self.corrupt_packets = 0
        self.tx_failures = 0
        #: Monotonic seconds, the clock of :meth:`poll` deadlines (an injected clock in tests).
        self.now = time.monotonic

    def describe(self) -> str:
        return f"Dynamixel on {self.port} at {self.baud} baud"

    # -- port ------------------------------------------------------------------------------

    def open(self) -> None:
        if not os.path.exists(self.port):
            # A port that is not there at start is bad input (exit 2), not a fault during the show.
            raise UserError(f"serial port {self.port} not found (is the adapter plugged in? try: ls /dev/serial/by-id/)", where="--port")
        port = _Port(self.port, self.latency_ms)
        try:
            ok = port.setBaudRate(self.baud)
        except _PORT_ERRORS as exc:
            raise BusError(f"cannot open {self.port}: {_reason(exc)}") from None
        if not ok:
            raise BusError(f"{self.port}: the adapter cannot run at {self.baud} baud")
        self._port = port

    def attach(self, port: PortHandler, *, now=time.monotonic) -> None:
        """Use an SDK port that is already open (:class:`~animatronic.servo.simport.SimPort`:
        a virtual bus in this process, on an injected clock) instead of opening :attr:`port`."""
        self._port = port
        self.now = now

    def set_line_baud(self, baud: int) -> None:
        """Switch the adapter to another bit rate (after the servos were told to change)."""
        port, _ = self.sdk
        try:
            ok = port.setBaudRate(baud)
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        if not ok:
            raise BusError(f"{self.port}: the adapter cannot run at {baud} baud")
        self.baud = baud

    def _gone(self, exc: BaseException) -> PortGone:
        return PortGone(f"port {self.port} went away ({_reason(exc)})")

    @property
    def sdk(self) -> tuple[PortHandler, PacketHandler]:
        """The SDK's port and packet handler, for commands that need raw access."""
        if self._port is None:
            raise BusError("the bus is not open")
        return self._port, self._ph

    # -- single reads and writes (set-up, scan) --------------------------------------------------

    def read(self, dxl_id: int, name: str, *, tries: int = 2) -> int | None:
        """One control-table item, or ``None`` if the servo did not answer.

        Sends the READ with the SDK's ``txRxPacket`` and checks the status packet's own
        length: a late reply to an earlier instruction (a loaded machine) has the same id
        but no data, and the SDK's ``readNByteTxRx`` helpers would take its CRC for the
        value (or fail with an IndexError). Such a reply is skipped for the next one.
        """
        it = ct.item(name)
        port, ph = self.sdk
        want_len = it.size + 4  # instruction, error, data, CRC
        for _ in range(tries):
            tx = [0] * 14
            tx[4], tx[5], tx[6], tx[7] = dxl_id, 7, 0, INST_READ
            tx[8:12] = [it.address & 0xFF, it.address >> 8, it.size & 0xFF, it.size >> 8]
            try:
                rx, result, _ = ph.txRxPacket(port, tx)
                if result == COMM_SUCCESS:
                    port.setPacketTimeout(it.size + 11)
                while result == COMM_SUCCESS and (rx[4] != dxl_id or (rx[5] | rx[6] << 8) != want_len):
                    rx, result = ph.rxPacket(port, False)
            except _PORT_ERRORS as exc:
                raise self._gone(exc) from None
            if result == COMM_SUCCESS and not rx[8] & 0x7F:
                return int.from_bytes(bytes(rx[9 : 9 + it.size]), "little", signed=it.signed)
        return None

    def write(self, dxl_id: int, name: str, value: int, *, tries: int = 2) -> int:
        """Write one item; returns the servo's error number (0 = done, -1 = no answer)."""
        it = ct.item(name)
        port, ph = self.sdk
        data = list((int(value) & ((1 << (8 * it.size)) - 1)).to_bytes(it.size, "little"))
        for _ in range(tries):
            try:
                result, error = ph.writeTxRx(port, dxl_id, it.address, it.size, data)
            except _PORT_ERRORS as exc:
                raise self._gone(exc) from None
            if result == COMM_SUCCESS:
                return error & 0x7F
        return -1

    def reboot(self, dxl_id: int) -> bool:
        """REBOOT one servo (clears a hardware error; RAM back to its defaults); True if it
        acknowledged."""
        port, ph = self.sdk
        try:
            result, _ = ph.reboot(port, dxl_id)
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        return result == COMM_SUCCESS

    def ping_all(self) -> dict[int, tuple[int, int]]:
        """Broadcast ping: ``{id: (model number, firmware)}`` of every servo that answers."""
        port, ph = self.sdk
        try:
            found, result = ph.broadcastPing(port)
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        return {int(i): (int(v[0]), int(v[1])) for i, v in found.items()}

    def ping(self, dxl_id: int, *, tries: int = 1) -> int | None:
        """Model number, or ``None`` when the servo does not answer (``tries`` times)."""
        port, ph = self.sdk
        for _ in range(max(1, tries)):
            try:
                model, result, _ = ph.ping(port, dxl_id)
            except _PORT_ERRORS as exc:
                raise self._gone(exc) from None
            except IndexError:  # a late, shorter reply to something else: no answer to this
                continue
            if result == COMM_SUCCESS:
                return int(model)
        return None

    @contextlib.contextmanager
    def _patient(self) -> Iterator[None]:
        """Generous reply timeouts for set-up and scans (see ``_SETUP_LATENCY_MS``)."""
        port = self._port
        saved = getattr(port, "latency_ms", None)
        if saved is None:
            yield
            return
        port.latency_ms = max(saved, _SETUP_LATENCY_MS)
        try:
            yield
        finally:
            port.latency_ms = saved

    def scan(self) -> list[ServoInfo]:
        with self._patient():
            return self._scan()

    def _scan(self) -> list[ServoInfo]:
        out = []
        for dxl_id, (model, firmware) in sorted(self.ping_all().items()):
            out.append(ServoInfo(
                id=dxl_id, model=model, model_name=ct.model_name(model), firmware=firmware,
                position=self.read(dxl_id, "present_position"), torque=bool(self.read(dxl_id, "torque_enable")),
                extra={k: v for k in ("operating_mode", "min_position_limit", "max_position_limit", "present_input_voltage", "present_temperature")
                       if (v := self.read(dxl_id, k)) is not None},
            ))
        return out

    # -- show set-up -----------------------------------------------------------------------

    def configure(self, channels: Sequence[Channel], *, speeds: np.ndarray | None = None, watchdog_ms: float = 0.0) -> list[int]:
        with self._patient():
            return self._configure(channels, speeds, watchdog_ms)

    def _configure(self, channels: Sequence[Channel], speeds: np.ndarray | None, watchdog_ms: float) -> list[int]:
        self.channels = list(channels)
        self.errors = {ch.id: ServoErrors() for ch in self.channels}
        found = self.ping_all()
        missing = [ch.id for ch in self.channels if ch.id not in found]
        self.active = np.array([ch.id in found for ch in self.channels], dtype=bool)
        problems: list[str] = []
        for j, ch in enumerate(self.channels):
            if not self.active[j]:
                continue
            problems += self._setup_servo(ch, None if speeds is None else float(speeds[j]), watchdog_ms)
        if problems:
            raise BusError("; ".join(problems))
        self._cols = [(j, ch.id) for j, ch in enumerate(self.channels) if self.active[j]]
        self._ids = [dxl_id for _, dxl_id in self._cols]
        port, ph = self.sdk
        self._gw = GroupSyncWrite(port, ph, _GOAL.address, _GOAL.size)
        for dxl_id in self._ids:
            self._gw.addParam(dxl_id, bytes(4))
        self._misses = {i: 0 for i in self._ids}
        return missing

    def _setup_servo(self, ch: Channel, speed: float | None, watchdog_ms: float) -> list[str]:
        dxl_id = ch.id
        name = self.id_name(dxl_id)
        want_eeprom = {
            "operating_mode": 3,
            "min_position_limit": max(0, int(math.floor(ch.min))),
            "max_position_limit": min(4095, int(math.ceil(ch.max))),
        }
        have = {k: self.read(dxl_id, k) for k in want_eeprom}
        drive = self.read(dxl_id, "drive_mode")
        if drive is not None and drive & 0x04:
            want_eeprom["drive_mode"] = drive & ~0x04  # velocity-based profile
            have["drive_mode"] = drive
        changes = {k: v for k, v in want_eeprom.items() if have.get(k) != v}
        if changes:
            # EEPROM items are writable only with torque off.
            self.write(dxl_id, "torque_enable", 0)
            for k, v in changes.items():
                err = self.write(dxl_id, k, v)
                if err:
                    return [f"{name}: cannot set {k} = {v} ({error_text(err)})"]
        steps = [
            ("bus_watchdog", 0),  # also clears a watchdog that fired in an earlier run
            ("profile_acceleration", 0),
            ("profile_velocity", ticks_s_to_profile_velocity(speed) if speed is not None else 0),
            ("torque_enable", 1),
        ]
        if watchdog_ms > 0:
            steps.append(("bus_watchdog", max(1, min(127, round(watchdog_ms / 20.0)))))
        for k, v in steps:
            err = self.write(dxl_id, k, v)
            if err:
                return [f"{name}: cannot set {k} = {v} ({error_text(err)})"]
        return []

    # -- per frame ---------------------------------------------------------------------------

    def send(self, values: np.ndarray) -> None:
        gw = self._gw
        if gw is None or not self._ids:
            return
        pack = self._pack
        for j, dxl_id in self._cols:
            gw.changeParam(dxl_id, pack(int(values[j])))
        try:
            result = gw.txPacket()
            if result == COMM_PORT_BUSY:  # a read that ended abnormally left the flag set
                self._port.is_using = False
                result = gw.txPacket()
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        if result != COMM_SUCCESS:
            self.tx_failures += 1

    def sync_read(self, ids: Sequence[int], address: int, length: int) -> tuple[dict[int, bytes], list[int]]:
        """One Sync Read; returns ``({id: data}, ids that did not answer)``.

        The SDK's :meth:`GroupSyncRead.rxPacket` stops at the first missing servo; here
        every status packet in the reply window is collected with the SDK's own parser,
        so one lost servo does not hide the others.
        """
        got, missing, _ = self._sync_read(ids, address, length)
        return got, missing

    def _sync_read(
        self, ids: Sequence[int], address: int, length: int, deadline: float | None = None
    ) -> tuple[dict[int, bytes], list[int], bool]:
        """:meth:`sync_read` that gives up at monotonic ``deadline`` (the next frame);
        the third value says whether it had to (then silence proves nothing)."""
        port, ph = self.sdk
        cut = False
        if not ids:
            return {}, [], cut
        gr = GroupSyncRead(port, ph, address, length)
        for i in ids:
            gr.addParam(i)
        got: dict[int, bytes] = {}
        try:
            if gr.txPacket() != COMM_SUCCESS:
                return {}, list(ids), cut
            want = set(ids)
            wait = getattr(port, "wait_readable", None) or _select_waiter(port.ser.fileno())
            while want - got.keys():
                # Sleep until bytes arrive instead of letting the SDK spin: a spinning
                # (possibly real-time) thread would starve whatever has to answer.
                remaining = (port.packet_timeout - port.getTimeSinceStart()) / 1000.0
                if deadline is not None and deadline - self.now() < remaining:
                    remaining, cut = deadline - self.now(), True
                if port.ser.in_waiting == 0 and (remaining <= 0 or not wait(remaining)):
                    break
                cut = False
                pkt, result = ph.rxPacket(port, False)
                if result == COMM_SUCCESS:
                    i = pkt[4]
                    if i in want:
                        got[i] = bytes(pkt[9 : 9 + length])
                        if pkt[8] & 0x80 and i in self.errors:
                            self.errors[i].hardware += 1
                elif result == COMM_RX_CORRUPT:
                    self.corrupt_packets += 1
                    if pkt and len(pkt) > 4 and pkt[4] in self.errors:
                        self.errors[pkt[4]].corrupt += 1
                    if port.isPacketTimeout():
                        break
                elif result == COMM_RX_TIMEOUT or port.isPacketTimeout():
                    break
                else:
                    break
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        finally:
            port.is_using = False
        if cut:
            # Out of time, but if the replies had long been due, silence is a verdict.
            due_ms = port.tx_time_per_byte * (11 + length) * len(ids) + self.latency_ms + 2.0
            cut = port.getTimeSinceStart() < due_ms
        return got, [i for i in ids if i not in got], cut

    def present(self) -> np.ndarray:
        out = np.full(len(self.channels), np.nan)
        got, _ = self.sync_read(self._ids, _PRESENT.address, _PRESENT.size)
        for j, ch in enumerate(self.channels):
            if ch.id in got:
                out[j] = int.from_bytes(got[ch.id], "little", signed=True)
        return out

    def poll(self, now: float, deadline: float | None = None) -> list[str]:
        """Sync Read Present Position of the answering servos (and, every 2 s, one that
        stopped answering), giving up at ``deadline``; returns a message when a servo
        stops or starts answering."""
        ids = [i for i in self._ids if self.errors[i].missing_since is None]
        lost = [i for i in self._ids if self.errors[i].missing_since is not None]
        if lost and now - self._last_retry > _RETRY_S:
            self._last_retry = now
            ids.append(lost[int(now) % len(lost)])
        got, missing, cut = self._sync_read(ids, _PRESENT.address, _PRESENT.size, deadline)
        if cut:
            missing = []  # out of time before the replies were due: no verdict
        events = []
        for i in got:
            self._misses[i] = 0
            if self.errors[i].missing_since is not None:
                self.errors[i].missing_since = None
                events.append(f"{self.id_name(i)} answers again")
        for i in missing:
            e = self.errors[i]
            if e.missing_since is not None:
                continue
            e.timeouts += 1
            self._misses[i] += 1
            if self._misses[i] >= _MISSES_TO_REPORT:
                e.missing_since = now
                events.append(f"{self.id_name(i)} stopped answering; the show goes on without its read-back")
        return events

    def close(self, *, torque_off: bool = False) -> None:
        if self._port is None:
            return
        try:
            for dxl_id in self._ids:
                self.write(dxl_id, "bus_watchdog", 0)
                if torque_off:
                    self.write(dxl_id, "torque_enable", 0)
        except BusError:
            pass
        try:
            self._port.closePort()
        except _PORT_ERRORS:
            pass
        self._port = None


def _select_waiter(fd: int):
    """``wait(timeout_s) -> bool``: whether ``fd`` became readable in time."""
    return lambda timeout: bool(select.select([fd], [], [], timeout)[0])


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc) or type(exc).__name__
    return text


def error_text(err: int) -> str:
    """``"access error"`` for a status error number (-1: the servo did not answer)."""
    return {
        -1: "no answer", 1: "result fail", 2: "instruction error", 3: "CRC error", 4: "data range error",
        5: "data length error", 6: "data limit error", 7: "access error",
    }.get(err, f"error {err}")
