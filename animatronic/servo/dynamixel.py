"""Dynamixel servos over Protocol 2.0 and 1.0, through ``dynamixel-sdk``.

Per frame the player sends one Sync Write of Goal Position per kind of servo on the bus:
X-series in Protocol 2.0 (address 116, 4 bytes), AX/MX in Protocol 1.0 (address 30,
2 bytes; AX positions are 10-bit, 0..1023), or an X-series servo switched to 1.0 (116,
4 bytes in 1.0 framing). One port may carry both protocols, as ROBOTIS's
``protocol_combined`` example does. Between frames it may read Present Position back to
notice a servo that stopped answering: one Fast Sync Read (0x8A, one status packet for
all) where every servo supports it (X-series, firmware 45 and later), else a Sync Read
(one status packet each), and a READ per 1.0 servo (1.0 has no Sync Read).

At start each servo is pinged (one by one: a broadcast ping waits ~0.8 s for 252 ids), its Return Delay Time set to 0 (the factory 500 µs per
reply would eat the frame budget), put in position mode with its position limits from
the channel (EEPROM: only with torque off, and only written when different, to spare the
EEPROM), given a speed limit, a Bus Watchdog (X-series), and torque.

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
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import serial
from dynamixel_sdk import (
    COMM_PORT_BUSY, COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, INST_READ, GroupSyncRead, GroupSyncWrite,
    PacketHandler, PortHandler,
)

from animatronic.errors import UserError
from animatronic.servo import controltable as ct
from animatronic.servo.bus import BusError, PortGone, ServoBus, ServoChannel, ServoErrors, ServoInfo
from animatronic.servo.protocol import crc16, wire_bytes_s

__all__ = [
    "DynamixelBus", "latency_timer", "latency_advice", "ticks_s_to_profile_velocity", "error_text", "frame_budget",
    "FrameBudget", "servos_that_fit",
]

#: What goes wrong on a serial port that vanished: pyserial, the OS, termios.
_PORT_ERRORS = (serial.SerialException, OSError, termios.error)

_PRESENT = ct.item("present_position")
#: Misses in a row before a servo is reported as not answering (a loaded machine can be late once).
_MISSES_TO_REPORT = 3
#: Seconds between retries of a servo that stopped answering.
_RETRY_S = 2.0
#: X-series firmware that has Fast Sync Read and Fast Bulk Read.
FAST_READ_FIRMWARE = 45
#: Extra reply timeout on a pseudo-terminal (see :class:`DynamixelBus`). The virtual bus
#: answers when the OS runs its process: beside ``stress-ng --cpu 4`` on 2 cores, of 1000
#: ping round trips 21 % took over the SDK's 34 ms at load 15 (worst 105 ms), 50 % at load 19
#: (p99 125 ms, worst 172 ms; ``bench/stress.py`` measures it first); three to five times
#: the worst. It costs time only when a servo is silent (set-up, scans), never a frame's
#: deadline.
PTY_SLACK_MS = 500.0
#: Reply latency allowed while setting up and scanning, where nothing is due on a clock:
#: a patient wait instead of a "no answer" from a busy machine or a slow adapter.
_SETUP_LATENCY_MS = 20.0


def _is_pty(port: str) -> bool:
    try:
        return os.path.realpath(port).startswith("/dev/pts/")
    except OSError:
        return False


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


def _moving_speed_1(ticks_per_s: float, ticks_per_rev: float) -> int:
    """Moving Speed of a Protocol 1.0 servo (0.111 rev/min a unit, 0 = no limit)."""
    if not math.isfinite(ticks_per_s) or ticks_per_s <= 0:
        return 0
    return max(1, min(1023, math.ceil(ticks_per_s / ticks_per_rev * 60.0 / 0.111)))


@dataclass(frozen=True)
class FrameBudget:
    """Wire time of one frame against the frame period.

    ``write_ms`` is every frame's Sync Write(s) of Goal Position; ``read_ms`` the read-back
    the player fits into the gap after a frame (one Fast Sync Read or Sync Read, plus a
    READ per 1.0 servo), 0 without one.
    """

    write_ms: float
    read_ms: float
    period_ms: float

    @property
    def fits(self) -> bool:
        """The frames alone fit the period (else they queue up and fall ever later)."""
        return self.write_ms <= self.period_ms

    @property
    def read_fits(self) -> bool:
        """A frame and its read-back fit one period."""
        return self.write_ms + self.read_ms <= self.period_ms


def frame_budget(n2: int, n1: int = 0, *, baud: int, rate: float, monitor: bool = True, fast: bool = True,
                 goal_bytes_1: int = 2) -> FrameBudget:
    """The wire time a frame needs at ``baud`` for ``n2`` Protocol 2.0 and ``n1`` 1.0 servos.

    A 2.0 Sync Write of Goal Position is 14 + 5 n bytes; a 1.0 one 8 + (1 + size) n. The
    read-back is one Fast Sync Read (14 + n out, 8 + 8 n back) or a Sync Read (14 + n out,
    15 n back), plus a READ per 1.0 servo (8 out, 8 back). Return Delay Time is 0, as
    :meth:`DynamixelBus.configure` sets it; 10 bits a byte.
    """
    b = wire_bytes_s(baud) * 1e3
    write = (14 + 5 * n2 if n2 else 0) + (8 + (1 + goal_bytes_1) * n1 if n1 else 0)
    read = ((14 + n2 + (8 + 8 * n2 if fast else 15 * n2) if n2 else 0) + 16 * n1) if monitor else 0
    return FrameBudget(write * b, read * b, 1e3 / rate)


def servos_that_fit(baud: int, rate: float, *, monitor: bool = True, fast: bool = True) -> int:
    """How many Protocol 2.0 servos fit a frame at ``baud`` and ``rate`` (0..252)."""
    n = 0
    while n < 252 and (b := frame_budget(n + 1, baud=baud, rate=rate, monitor=monitor, fast=fast)).fits and (
            not monitor or b.read_fits):
        n += 1
    return n


class _Port(PortHandler):
    """The SDK's port with a reply timeout that follows the adapter's real latency.

    The SDK assumes 16 ms (the FTDI default) on every port, so a missing servo would cost
    34 ms of the sending thread's time; with the timer at 1 ms a few milliseconds are
    enough. ``slack_ms`` is added for a port whose replies can be late for other reasons
    (a pseudo-terminal on a busy machine).
    """

    def __init__(self, port_name: str, latency_ms: float, slack_ms: float = 0.0) -> None:
        super().__init__(port_name)
        self.latency_ms = latency_ms
        self.slack_ms = slack_ms

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 - SDK name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0 + self.slack_ms


class DynamixelBus(ServoBus):
    """Dynamixel servos on one serial port (Protocol 2.0, 1.0, or both).

    Parameters
    ----------
    port : str
        Serial device (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``, a pseudo-terminal).
    baud : int
        Bit rate the servos are set to (default 1 Mbps).
    latency_ms : float, optional
        Reply latency of the adapter; read from the FTDI latency timer when not given.
    slack_ms : float, optional
        Extra reply timeout for one-off exchanges (set-up, scans; the per-frame read-back
        keeps to its deadline). Default: :data:`PTY_SLACK_MS` on a pseudo-terminal (the
        virtual bus, whose replies cross a kernel work queue that a busy machine can hold
        up for milliseconds), else 0.
    """

    kind = "dynamixel"
    units = "ticks"
    can_monitor = True

    def __init__(self, port: str, baud: int = 1_000_000, *, latency_ms: float | None = None, slack_ms: float | None = None) -> None:
        super().__init__(port)
        self.baud = baud
        lt = latency_timer(port)
        self.latency_ms = float(latency_ms if latency_ms is not None else (lt if lt is not None else 2.0))
        self.slack_ms = float(slack_ms if slack_ms is not None else PTY_SLACK_MS if _is_pty(port) else 0.0)
        #: The SDK's port: a :class:`_Port` once opened, or any SDK port attached.
        self._port: PortHandler | None = None
        self._phs = {1: PacketHandler(1.0), 2: PacketHandler(2.0)}
        self._ph = self._phs[2]
        #: Model number and firmware of each servo seen (ping), which fixes its control table.
        self.models: dict[int, int] = {}
        self.firmware: dict[int, int] = {}
        self.protocols: dict[int, int] = {}
        self._groups: list[tuple[GroupSyncWrite, list[tuple[int, int]], struct.Struct]] = []
        self._ids: list[int] = []
        self._misses: dict[int, int] = {}
        self._last_retry = 0.0
        self.corrupt_packets = 0
        self.tx_failures = 0
        #: Whether :meth:`poll` reads back with Fast Sync Read (every 2.0 servo supports it).
        self.fast_read = False
        #: Monotonic seconds, the clock of :meth:`poll` deadlines (an injected clock in tests).
        self.now = time.monotonic

    def describe(self) -> str:
        return f"Dynamixel on {self.port} at {self.baud} baud"

    # -- port ------------------------------------------------------------------------------

    def open(self) -> None:
        if self.slack_ms == 0.0 and _is_pty(self.port):
            self.slack_ms = PTY_SLACK_MS
        if not os.path.exists(self.port):
            # A port that is not there at start is bad input (exit 2), not a fault during the show.
            raise UserError(f"serial port {self.port} not found (is the adapter plugged in? try: ls /dev/serial/by-id/)", where="--port")
        port = _Port(self.port, self.latency_ms, self.slack_ms)
        try:
            ok = port.setBaudRate(self.baud)
        except _PORT_ERRORS as exc:
            raise BusError(f"cannot open {self.port}: {_reason(exc)}") from None
        if not ok:
            raise BusError(f"{self.port}: the adapter cannot run at {self.baud} baud")
        self._port = port

    def attach(self, port: PortHandler, *, now: Callable[[], float] = time.monotonic) -> None:
        """Use an SDK port made elsewhere instead of opening :attr:`port`: the virtual bus
        in this process (:class:`~animatronic.servo.sim.loopback.LoopbackPort`, also
        ``servo.simport.SimPort``) on an injected clock; ``now`` is that clock."""
        if not port.is_open and not port.openPort():
            raise BusError(f"cannot open {port.getPortName()}")
        if port.baudrate != self.baud:
            port.setBaudRate(self.baud)
        self._port = port
        self.now = now

    @contextlib.contextmanager
    def _patient(self) -> Iterator[None]:
        """Generous reply timeouts for set-up and scans (see ``_SETUP_LATENCY_MS``)."""
        port = self._port
        saved = getattr(port, "latency_ms", None)
        if port is None or saved is None:
            yield
            return
        port.latency_ms = max(saved, _SETUP_LATENCY_MS)
        try:
            yield
        finally:
            port.latency_ms = saved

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
        """The SDK's port and (Protocol 2.0) packet handler, for commands that need raw access."""
        if self._port is None:
            raise BusError("the bus is not open")
        return self._port, self._ph

    def handler(self, protocol: int) -> PacketHandler:
        """The SDK's packet handler of a protocol (1 or 2)."""
        return self._phs[protocol]

    def table(self, dxl_id: int) -> ct.ControlTable:
        """The control table of a servo (by the model it answered a ping with)."""
        return ct.table(self.models.get(dxl_id, ct.DEFAULT_MODEL))

    def _protocol(self, dxl_id: int) -> int:
        return self.protocols.get(dxl_id, 2)

    # -- single reads and writes (set-up, scan) --------------------------------------------------

    def read(self, dxl_id: int, name: str, *, tries: int = 2) -> int | None:
        """One control-table item, or ``None`` if the servo did not answer.

        Sends the READ with the SDK's ``txRxPacket`` and checks the status packet's own
        length: a late reply to an earlier instruction (a loaded machine) has the same id
        but no data, and the SDK's ``readNByteTxRx`` helpers would take its CRC for the
        value (or fail with an IndexError). Such a reply is skipped for the next one.
        """
        it = self.table(dxl_id).item(name)
        data = self.read_bytes(dxl_id, it.address, it.size, tries=tries)
        return None if data is None else int.from_bytes(data, "little", signed=it.signed)

    def read_bytes(self, dxl_id: int, address: int, size: int, *, tries: int = 2) -> bytes | None:
        """``size`` bytes from ``address`` of one servo (either protocol), or ``None``."""
        return self.read_with_error(dxl_id, address, size, tries=tries)[0]

    def read_with_error(self, dxl_id: int, address: int, size: int, *, tries: int = 2) -> tuple[bytes | None, int]:
        """:meth:`read_bytes` and the status packet's error byte (-1: no answer).

        The data of a read the servo refused is ``None``. A Protocol 1.0 servo reports its
        alarms (input voltage, overheating, overload...) in the error bits of every status
        packet, with the data it read: those come back with the data (as 2.0's alert bit).
        """
        port, _ = self.sdk
        proto = self._protocol(dxl_id)
        ph = self._phs[proto]
        last = -1
        for _ in range(tries):
            if proto == 2:
                tx = [0] * 14
                tx[4], tx[5], tx[6], tx[7] = dxl_id, 7, 0, INST_READ
                tx[8:12] = [address & 0xFF, address >> 8, size & 0xFF, size >> 8]
                want_len, at = size + 4, 9  # instruction, error, data, CRC
            else:
                tx = [0] * 8
                tx[2], tx[3], tx[4], tx[5], tx[6] = dxl_id, 4, INST_READ, address, size
                want_len, at = size + 2, 5  # error, data, checksum
            try:
                rx, result, _ = ph.txRxPacket(port, tx)
                if result == COMM_SUCCESS:
                    port.setPacketTimeout(size + 11)
                while result == COMM_SUCCESS and not self._is_reply(rx, dxl_id, want_len, proto):
                    rx, result = ph.rxPacket(port, False) if proto == 2 else ph.rxPacket(port)
            except _PORT_ERRORS as exc:
                raise self._gone(exc) from None
            if result != COMM_SUCCESS:
                continue
            err = rx[8] if proto == 2 else rx[4]
            if not err & (0x7F if proto == 2 else ct.REFUSED_1):
                return bytes(rx[at : at + size]), err
            last = err
        return None, last

    @staticmethod
    def _is_reply(rx: list[int], dxl_id: int, want_len: int, proto: int) -> bool:
        if proto == 2:
            return rx[4] == dxl_id and (rx[5] | rx[6] << 8) == want_len
        return rx[2] == dxl_id and rx[3] == want_len

    def write(self, dxl_id: int, name: str, value: int, *, tries: int = 2) -> int:
        """Write one item; returns the servo's error number (0 = done, -1 = no answer;
        Protocol 1.0 error bits are passed on as they are)."""
        it = self.table(dxl_id).item(name)
        port, _ = self.sdk
        ph = self._phs[self._protocol(dxl_id)]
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
        port, _ = self.sdk
        try:
            result, _ = self._phs[self._protocol(dxl_id)].reboot(port, dxl_id)
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        return result == COMM_SUCCESS

    def ping_all(self) -> dict[int, tuple[int, int]]:
        """Broadcast ping (Protocol 2.0): ``{id: (model number, firmware)}`` of every servo
        that answers."""
        port, ph = self.sdk
        try:
            found, result = ph.broadcastPing(port)
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        out = {int(i): (int(v[0]), int(v[1])) for i, v in found.items()}
        for i, (m, fw) in out.items():
            self.models[i], self.firmware[i], self.protocols[i] = m, fw, 2
        return out

    def ping(self, dxl_id: int, *, tries: int = 1, protocol: int | None = None) -> int | None:
        """Model number, or ``None`` when the servo does not answer (``tries`` times)."""
        port, _ = self.sdk
        proto = protocol or self._protocol(dxl_id)
        ph = self._phs[proto]
        for _ in range(max(1, tries)):
            try:
                model, result, _ = ph.ping(port, dxl_id)
            except _PORT_ERRORS as exc:
                raise self._gone(exc) from None
            except IndexError:  # a late, shorter reply to something else: no answer to this
                continue
            if result == COMM_SUCCESS:
                self.models[dxl_id], self.protocols[dxl_id] = int(model), proto
                return int(model)
        return None

    def scan(self, *, protocol: int = 2, ids: Sequence[int] | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[ServoInfo]:
        """Every servo that answers, with what can be read about it.

        Protocol 2.0: one broadcast ping (``ids`` filters what it found). Protocol 1.0 has
        no broadcast ping: each id of ``ids`` (default 0..252; twice when ``ids`` are
        given: the ids that did not answer once more with the full timeout) is pinged with
        the adapter's own short timeout (on a pseudo-terminal 25 ms more, not the set-up's
        :data:`PTY_SLACK_MS`, which would make a sweep of 253 ids take minutes).
        """
        found = self.find(protocol=protocol, ids=ids, progress=progress)
        with self._patient():
            return self._scan(found)

    def find(self, *, protocol: int = 2, ids: Sequence[int] | None = None,
             progress: Callable[[int, int], None] | None = None) -> dict[int, tuple[int, int]]:
        """The servos that answer in ``protocol``: ``{id: (model number, firmware or 0)}``
        (see :meth:`scan` for how each protocol looks); a 1.0 sweep reports
        ``progress(ids asked, ids to ask)``."""
        if protocol == 2:
            return {i: v for i, v in self.ping_all().items() if ids is None or i in ids}
        port = self._port
        slack = getattr(port, "slack_ms", None)
        todo = list(range(253) if ids is None else ids)
        found = {}
        if port is not None and slack is not None:
            port.slack_ms = min(slack, 25.0)
        try:
            for k, i in enumerate(todo):
                if (m := self.ping(i, protocol=1)) is not None:
                    found[i] = (m, 0)
                if progress is not None:
                    progress(k + 1, len(todo))
        finally:
            if port is not None and slack is not None:
                port.slack_ms = slack
        if ids is not None:
            # The few ids asked for by name get a second, patient ping: a servo (or a busy
            # machine's virtual bus) that was late once is not reported missing.
            for i in todo:
                if i not in found and (m := self.ping(i, protocol=1)) is not None:
                    found[i] = (m, 0)
        return found

    def _scan(self, found: dict[int, tuple[int, int]]) -> list[ServoInfo]:
        out = []
        for dxl_id, (model, firmware) in sorted(found.items()):
            tab = self.table(dxl_id)
            if not firmware:
                firmware = self.read(dxl_id, "firmware_version") or 0
            names = [k for k in ("operating_mode", "min_position_limit", "max_position_limit", "cw_angle_limit",
                                 "ccw_angle_limit", "present_input_voltage", "present_voltage", "present_temperature",
                                 "return_delay_time") if tab.has(k)]
            out.append(ServoInfo(
                id=dxl_id, model=model, model_name=ct.model_name(model), firmware=firmware,
                position=self.read(dxl_id, "present_position"), torque=bool(self.read(dxl_id, "torque_enable")),
                extra={k: v for k in names if (v := self.read(dxl_id, k)) is not None},
            ))
        return out

    # -- show set-up -----------------------------------------------------------------------

    def configure(self, channels: Sequence[ServoChannel], *, speeds: np.ndarray | None = None, watchdog_ms: float = 0.0) -> list[int]:
        with self._patient():
            return self._configure(channels, speeds, watchdog_ms)

    def _configure(self, channels: Sequence[ServoChannel], speeds: np.ndarray | None, watchdog_ms: float) -> list[int]:
        self.channels = list(channels)
        self.errors = {ch.id: ServoErrors() for ch in self.channels}
        # Unicast pings: the ids are known, and a broadcast ping waits ~0.8 s for 252 of them.
        found = {ch.id for ch in self.channels if self.ping(ch.id, tries=2, protocol=ch.protocol) is not None}
        missing = [ch.id for ch in self.channels if ch.id not in found]
        self.active = np.array([ch.id in found for ch in self.channels], dtype=bool)
        problems: list[str] = []
        for j, ch in enumerate(self.channels):
            if not self.active[j]:
                continue
            problems += self._setup_servo(ch, None if speeds is None else float(speeds[j]), watchdog_ms)
        if problems:
            raise BusError("; ".join(problems))
        cols = [(j, ch.id) for j, ch in enumerate(self.channels) if self.active[j]]
        self._ids = [dxl_id for _, dxl_id in cols]
        self._groups = []
        port, _ = self.sdk
        by_kind: dict[tuple[int, int, int, bool], list[tuple[int, int]]] = {}
        for j, dxl_id in cols:
            it = self.table(dxl_id).item("goal_position")
            by_kind.setdefault((self._protocol(dxl_id), it.address, it.size, it.signed), []).append((j, dxl_id))
        for (proto, addr, size, signed), members in sorted(by_kind.items(), reverse=True):
            gw = GroupSyncWrite(port, self._phs[proto], addr, size)
            for _, dxl_id in members:
                gw.addParam(dxl_id, bytes(size))
            pack = struct.Struct({(4, True): "<i", (4, False): "<I", (2, True): "<h", (2, False): "<H"}[(size, signed)])
            self._groups.append((gw, members, pack))
        self._misses = {i: 0 for i in self._ids}
        self.fast_read = self.supports_fast_read([i for i in self._ids if self._protocol(i) == 2])
        return missing

    def _setup_servo(self, ch: ServoChannel, speed: float | None, watchdog_ms: float) -> list[str]:
        dxl_id = ch.id
        name = self.id_name(dxl_id)
        tab = self.table(dxl_id)
        model = tab.model
        if ch.model and ch.model.lower() != model.name.lower():
            return [f"{name}: the show expects a {ch.model}, but a {model.name} answers at id {dxl_id}"]
        top = 1023 if model.series == "AX" else 4095
        lo, hi = max(0, int(math.floor(ch.min))), int(math.ceil(ch.max))
        if hi > top:
            return [f"{name}: max {hi} is beyond the {model.name}'s positions 0..{top}; set max (and zero) in its [channels] table"]
        if tab.has("operating_mode"):
            want_eeprom = {"return_delay_time": 0, "operating_mode": 3, "min_position_limit": lo, "max_position_limit": hi}
        else:  # Protocol 1.0 AX/MX: joint mode between the angle limits
            want_eeprom = {"return_delay_time": 0, "cw_angle_limit": lo, "ccw_angle_limit": hi}
        have = {k: self.read(dxl_id, k) for k in want_eeprom}
        if tab.has("drive_mode"):
            drive = self.read(dxl_id, "drive_mode")
            if drive is not None and drive & 0x04:
                want_eeprom["drive_mode"] = drive & ~0x04  # velocity-based profile
                have["drive_mode"] = drive
        changes = {k: v for k, v in want_eeprom.items() if have.get(k) != v}
        if changes:
            # X-series EEPROM is writable only with torque off.
            self.write(dxl_id, "torque_enable", 0)
            for k, v in changes.items():
                err = self.write(dxl_id, k, v)
                if err:
                    return [f"{name}: cannot set {k} = {v} ({error_text(err, self._protocol(dxl_id))})"]
        if tab.has("profile_velocity"):
            steps = [
                ("bus_watchdog", 0),  # also clears a watchdog that fired in an earlier run
                ("profile_acceleration", 0),
                ("profile_velocity", ticks_s_to_profile_velocity(speed) if speed is not None else 0),
                ("torque_enable", 1),
            ]
            if watchdog_ms > 0:
                steps.append(("bus_watchdog", max(1, min(127, round(watchdog_ms / 20.0)))))
        else:
            steps = [("moving_speed", _moving_speed_1(speed, model.ticks_per_rev) if speed is not None else 0), ("torque_enable", 1)]
        for k, v in steps:
            err = self.write(dxl_id, k, v)
            if err:
                return [f"{name}: cannot set {k} = {v} ({error_text(err, self._protocol(dxl_id))})"]
        return []

    # -- per frame ---------------------------------------------------------------------------

    def send(self, values: np.ndarray) -> None:
        for gw, members, pack in self._groups:
            for j, dxl_id in members:
                gw.changeParam(dxl_id, pack.pack(int(values[j])))
            try:
                result = gw.txPacket()
                if result == COMM_PORT_BUSY:  # a read that ended abnormally left the flag set
                    self.sdk[0].is_using = False
                    result = gw.txPacket()
            except _PORT_ERRORS as exc:
                raise self._gone(exc) from None
            if result != COMM_SUCCESS:
                self.tx_failures += 1

    def sync_read(self, ids: Sequence[int], address: int, length: int, *, fast: bool = False) -> tuple[dict[int, bytes], list[int]]:
        """One Sync Read (``fast``: Fast Sync Read) of Protocol 2.0 servos; returns
        ``({id: data}, ids that did not answer)``.

        The SDK's :meth:`GroupSyncRead.rxPacket` stops at the first missing servo (and its
        ``fastSyncRead`` fails whole); here every status packet (or every part of the fast
        one, each checked by its own CRC) in the reply window is kept, so one lost servo
        does not hide the others.
        """
        got, missing, _ = self._sync_read(ids, address, length, fast=fast)
        return got, missing

    def _wait(self, deadline: float | None) -> tuple[bool, bool]:
        """Wait for bytes until the reply window or ``deadline`` ends: ``(ready, cut)``."""
        port, _ = self.sdk
        remaining = (port.packet_timeout - port.getTimeSinceStart()) / 1000.0
        cut = False
        if deadline is not None and deadline - self.now() < remaining:
            remaining, cut = deadline - self.now(), True
        if port.ser.in_waiting:
            return True, False
        if remaining <= 0:
            return False, cut
        wait = getattr(port, "wait_readable", None)  # an in-process port waits on its own clock
        # Sleep until bytes arrive instead of letting the SDK spin: a spinning (possibly
        # real-time) thread would starve whatever has to answer.
        if not (wait(remaining) if wait else select.select([port.ser.fileno()], [], [], remaining)[0]):
            return False, cut
        return True, False

    def _sync_read(
        self, ids: Sequence[int], address: int, length: int, deadline: float | None = None, *, fast: bool = False
    ) -> tuple[dict[int, bytes], list[int], bool]:
        """:meth:`sync_read` that gives up at monotonic ``deadline`` (the next frame);
        the third value says whether it had to before the replies were due (then only a
        servo whose turn came before one that answered counts as missing)."""
        port, ph = self.sdk
        cut = False
        if not ids:
            return {}, [], cut
        gr = GroupSyncRead(port, ph, address, length)
        for i in ids:
            gr.addParam(i)
        got: dict[int, bytes] = {}
        try:
            sent = gr.fastSyncReadTxPacket() if fast else gr.txPacket()
            if sent != COMM_SUCCESS:
                return {}, list(ids), cut
            if fast:
                port.setPacketTimeout((length + 4) * len(ids) + 8)
                cut = self._read_fast(set(ids), length, got, deadline)
            else:
                want = set(ids)
                while want - got.keys():
                    ready, cut = self._wait(deadline)
                    if not ready:
                        break
                    pkt, result = ph.rxPacket(port, False)
                    if result == COMM_SUCCESS:
                        i = pkt[4]
                        if i in want:
                            got[i] = bytes(pkt[9 : 9 + length])
                            if pkt[8] & 0x80 and i in self.errors:
                                self.errors[i].hardware += 1
                    elif result == COMM_RX_CORRUPT:
                        self._count_corrupt(pkt[4] if pkt and len(pkt) > 4 else None)
                        if port.isPacketTimeout():
                            break
                    else:
                        break
        except _PORT_ERRORS as exc:
            raise self._gone(exc) from None
        finally:
            port.is_using = False
        missing = [i for i in ids if i not in got]
        if cut:
            # Out of time, but if the replies had long been due, silence is a verdict.
            due_ms = port.tx_time_per_byte * (11 + length) * len(ids) + self.latency_ms + 2.0 + self.slack_ms
            cut = port.getTimeSinceStart() < due_ms
        if cut:
            # Replies come in the order asked: a servo whose turn came before one that
            # answered did not answer; after the last answer there is no verdict yet.
            last = max((k for k, i in enumerate(ids) if i in got), default=-1)
            missing = [i for i in ids[:last] if i not in got]
        return got, missing, cut

    def supports_fast_read(self, ids: Sequence[int]) -> bool:
        """Whether every servo of ``ids`` has Fast Sync Read (Protocol 2.0, firmware 45 or
        later; read from the servo once when no broadcast ping told it)."""
        for i in ids:
            if self._protocol(i) != 2:
                return False
            if i not in self.firmware:
                fw = self.read(i, "firmware_version")
                if fw is None:
                    return False
                self.firmware[i] = fw
            if self.firmware[i] < FAST_READ_FIRMWARE:
                return False
        return True

    def _count_corrupt(self, dxl_id: int | None) -> None:
        self.corrupt_packets += 1
        if dxl_id in self.errors:
            self.errors[dxl_id].corrupt += 1

    def _read_fast(self, want: set[int], length: int, got: dict[int, bytes], deadline: float | None) -> bool:
        """Read the one status packet of a Fast Sync Read into ``got``: each servo's part
        (``error, id, data, CRC``) counts once its CRC (over the packet up to there)
        checks, so the parts before a missing servo are kept. Returns whether the read
        says nothing of the servos still missing (cut short by ``deadline``, or a broken
        reply)."""
        port, _ = self.sdk
        buf = bytearray()
        part = length + 4
        head = b"\xff\xff\xfd\x00\xfe"
        while True:
            start = buf.find(head)
            if start > 0:
                del buf[:start]
            if len(buf) >= 8 and buf[7] != 0x55:
                del buf[:1]
                continue
            if len(buf) >= 8:
                verdict = self._fast_parts(buf, want, part, length, got)
                if verdict == "again":
                    continue
                if verdict == "broken":
                    return True
                if len(buf) >= 7 + (buf[5] | buf[6] << 8) or not want - got.keys():
                    return False
            ready, cut = self._wait(deadline)
            if not ready:
                return cut
            buf += port.ser.read(port.ser.in_waiting or 1)

    def _fast_parts(self, buf: bytearray, want: set[int], part: int, length: int, got: dict[int, bytes]) -> str:
        """Take the parts of ``buf`` (a fast status packet from its header) not yet in
        ``got``: ``"ok"``, ``"again"`` (it began with the end of a late reply to an earlier
        read: dropped, ``got`` cleared) or ``"broken"``."""
        head = buf[:5]
        off = 8 + len(got) * part
        while off + part <= len(buf):
            seg = buf[off : off + part]
            if crc16(buf[: off + part - 2]) != (seg[-2] | seg[-1] << 8) or seg[1] not in want:
                nxt = buf.find(head, 1)
                if 0 < nxt <= off + part:
                    # The end of a late reply to an earlier read came first (a busy
                    # machine): start again at the packet that follows it.
                    del buf[:nxt]
                    got.clear()
                    return "again"
                self._count_corrupt(seg[1] if seg[1] in self.errors else None)
                return "broken"
            got[seg[1]] = bytes(seg[2 : 2 + length])
            if seg[0] & 0x80 and seg[1] in self.errors:
                self.errors[seg[1]].hardware += 1
            off += part
        return "ok"

    def _read_each(self, ids: Sequence[int], deadline: float | None) -> tuple[dict[int, bytes], list[int]]:
        """Present Position of Protocol 1.0 servos, one READ each, while time allows."""
        got: dict[int, bytes] = {}
        for i in ids:
            if deadline is not None and deadline - self.now() < 0.002:
                break
            it = self.table(i).item("present_position")
            data = self.read_bytes(i, it.address, it.size, tries=1)
            if data is not None:
                got[i] = data
        return got, [i for i in ids if i not in got and (deadline is None or self.now() < deadline)]

    def _read_present(self, ids: Sequence[int], deadline: float | None = None) -> tuple[dict[int, int], list[int], bool]:
        """Present Position of ``ids`` (either protocol): ``({id: ticks}, missing, cut)``."""
        two = [i for i in ids if self._protocol(i) == 2]
        one = [i for i in ids if self._protocol(i) == 1]
        got2, missing, cut = self._sync_read(two, _PRESENT.address, _PRESENT.size, deadline, fast=self.fast_read)
        out = {i: int.from_bytes(d, "little", signed=True) for i, d in got2.items()}
        if one:
            got1, miss1 = self._read_each(one, deadline)
            out.update({i: int.from_bytes(d, "little") for i, d in got1.items()})
            missing = missing + miss1
        return out, missing, cut

    def present(self) -> np.ndarray:
        out = np.full(len(self.channels), np.nan)
        got, _, _ = self._read_present(self._ids)
        for j, ch in enumerate(self.channels):
            if ch.id in got:
                out[j] = got[ch.id]
        return out

    def poll(self, now: float, deadline: float | None = None) -> list[str]:
        """Read Present Position of the answering servos (and, every 2 s, one that stopped
        answering), giving up at ``deadline``; returns a message when a servo stops or
        starts answering."""
        ids = [i for i in self._ids if self.errors[i].missing_since is None]
        lost = [i for i in self._ids if self.errors[i].missing_since is not None]
        if lost and now - self._last_retry > _RETRY_S:
            self._last_retry = now
            ids.append(lost[int(now) % len(lost)])
        got, missing, _ = self._read_present(ids, deadline)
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

    def budget(self, rate: float, *, monitor: bool = True) -> FrameBudget:
        """:func:`frame_budget` of the configured servos at this bus's baud rate."""
        n1 = sum(1 for i in self._ids if self._protocol(i) == 1)
        return frame_budget(len(self._ids) - n1, n1, baud=self.baud, rate=rate, monitor=monitor, fast=self.fast_read)

    def close(self, *, torque_off: bool = False) -> None:
        if self._port is None:
            return
        try:
            for dxl_id in self._ids:
                if self.table(dxl_id).has("bus_watchdog"):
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


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc) or type(exc).__name__
    return text


_ERRORS_1 = {0x01: "input voltage error", 0x02: "angle limit error", 0x04: "overheating", 0x08: "range error",
             0x10: "checksum error", 0x20: "overload", 0x40: "instruction error"}


def error_text(err: int, protocol: int = 2) -> str:
    """``"access error"`` for a status error number (-1: the servo did not answer);
    Protocol 1.0 error bits are named one by one."""
    if protocol == 1 and err > 0:
        return ", ".join(t for bit, t in _ERRORS_1.items() if err & bit) or f"error {err}"
    return {
        -1: "no answer", 1: "result fail", 2: "instruction error", 3: "CRC error", 4: "data range error",
        5: "data length error", 6: "data limit error", 7: "access error",
    }.get(err, f"error {err}")
