"""Pololu Maestro servo controllers over their compact serial protocol, through ``pyserial``.

Targets are in quarter-microseconds, 7 bits per byte: 1500 µs → ``70 2E``. One frame is
one Set Multiple Targets command (``9F count first lo hi ...``) per run of consecutive
channel numbers, all in one write; speed limits are Set Speed (``87``, quarter-µs per
10 ms). Set Multiple Targets exists on the Mini Maestro 12/18/24, not on the Micro
Maestro 6. Over USB the command port is the first of the Maestro's two ACM devices.

The Maestro does not report lost servos (a hobby servo has no way back), so
:meth:`MaestroBus.poll` reads nothing; :meth:`MaestroBus.present` asks Get Position
(``90 ch``), the position the Maestro is driving the pulse at.
"""

from __future__ import annotations

import math
import os
import termios
from collections.abc import Sequence

import numpy as np
import serial

from animatronic.errors import UserError
from animatronic.servo.bus import BusError, PortGone, ServoBus, ServoChannel, ServoErrors

__all__ = ["MaestroBus", "set_target", "set_multiple_targets", "quarter_us"]

_PORT_ERRORS = (serial.SerialException, OSError, termios.error)

SET_TARGET = 0x84
SET_MULTIPLE_TARGETS = 0x9F
SET_SPEED = 0x87
SET_ACCELERATION = 0x89
GET_POSITION = 0x90
GET_ERRORS = 0xA1


def quarter_us(us: float) -> int:
    """A pulse width in quarter-microseconds, as the Maestro counts (0..16383)."""
    return max(0, min(16383, int(round(us * 4.0))))


def _lo_hi(q: int) -> bytes:
    return bytes([q & 0x7F, (q >> 7) & 0x7F])


def set_target(channel: int, us: float) -> bytes:
    """Set Target: ``84 ch lo hi``."""
    return bytes([SET_TARGET, channel]) + _lo_hi(quarter_us(us))


def set_multiple_targets(first: int, us: Sequence[float]) -> bytes:
    """Set Multiple Targets for channels ``first, first+1, ...``: ``9F n first lo hi ...``."""
    out = bytearray([SET_MULTIPLE_TARGETS, len(us), first])
    for v in us:
        out += _lo_hi(quarter_us(v))
    return bytes(out)


def _runs(ids: Sequence[int]) -> list[tuple[int, list[int]]]:
    """Group column indices by runs of consecutive channel numbers: ``[(first, [cols])]``."""
    order = sorted(range(len(ids)), key=lambda j: ids[j])
    runs: list[tuple[int, list[int]]] = []
    for j in order:
        if runs and ids[j] == runs[-1][0] + len(runs[-1][1]):
            runs[-1][1].append(j)
        else:
            runs.append((ids[j], [j]))
    return runs


class MaestroBus(ServoBus):
    """Hobby servos on a Pololu Maestro.

    Parameters
    ----------
    port : str
        The Maestro's command port (``/dev/ttyACM0``).
    baud : int
        Only matters on the TTL serial pins; USB ignores it.
    """

    kind = "maestro"
    units = "us"

    def __init__(self, port: str, baud: int = 115_200, *, timeout: float = 0.05) -> None:
        super().__init__(port)
        self.baud = baud
        self.timeout = timeout
        self._ser: serial.Serial | None = None
        self._runs: list[tuple[int, list[int]]] = []

    def describe(self) -> str:
        return f"Maestro on {self.port}"

    def open(self) -> None:
        if not os.path.exists(self.port):
            # A port that is not there at start is bad input (exit 2), not a fault during the show.
            raise UserError(f"serial port {self.port} not found (is the Maestro plugged in? its command port is usually /dev/ttyACM0)", where="--port")
        try:
            self._ser = serial.Serial(self.port, self.baud, timeout=self.timeout, write_timeout=1.0)
        except _PORT_ERRORS as exc:
            raise BusError(f"cannot open {self.port}: {exc}") from None

    def _write(self, data: bytes) -> None:
        if self._ser is None:
            raise BusError("the bus is not open")
        try:
            self._ser.write(data)
        except _PORT_ERRORS as exc:
            raise PortGone(f"port {self.port} went away ({exc})") from None

    def configure(self, channels: Sequence[ServoChannel], *, speeds: np.ndarray | None = None, watchdog_ms: float = 0.0) -> list[int]:
        self.channels = list(channels)
        for ch in self.channels:
            if not 0 <= ch.id <= 23:
                raise BusError(f"string {ch.name}: Maestro channel {ch.id} does not exist (0..23)")
        self.errors = {ch.id: ServoErrors() for ch in self.channels}
        self.active = np.ones(len(self.channels), dtype=bool)
        self._runs = _runs([ch.id for ch in self.channels])
        cmds = bytearray()
        for j, ch in enumerate(self.channels):
            spd = 0 if speeds is None else speeds[j]
            # Speed unit: 0.25 µs per 10 ms; 0 = as fast as the servo goes.
            q = 0 if not math.isfinite(spd) or spd <= 0 else max(1, math.ceil(spd * 4.0 / 100.0))
            cmds += bytes([SET_SPEED, ch.id]) + _lo_hi(min(q, 16383))
            cmds += bytes([SET_ACCELERATION, ch.id]) + _lo_hi(0)
        self._write(bytes(cmds))
        return []

    def frame_bytes(self, values: np.ndarray) -> bytes:
        """The bytes of one frame (Set Multiple Targets per run of channels)."""
        out = bytearray()
        for first, cols in self._runs:
            out += set_multiple_targets(first, [float(values[j]) for j in cols])
        return bytes(out)

    def send(self, values: np.ndarray) -> None:
        self._write(self.frame_bytes(values))

    def present(self) -> np.ndarray:
        out = np.full(len(self.channels), np.nan)
        if self._ser is None:
            return out
        try:
            self._ser.reset_input_buffer()
            for j, ch in enumerate(self.channels):
                self._ser.write(bytes([GET_POSITION, ch.id]))
                r = self._ser.read(2)
                if len(r) == 2:
                    q = r[0] | r[1] << 8
                    if q:  # 0: the channel is off (no pulses), position unknown
                        out[j] = q / 4.0
        except _PORT_ERRORS as exc:
            raise PortGone(f"port {self.port} went away ({exc})") from None
        return out

    def close(self, *, torque_off: bool = False) -> None:
        if self._ser is None:
            return
        try:
            if torque_off:
                # Target 0 stops the pulses: the servo goes limp.
                self._ser.write(b"".join(set_target(ch.id, 0) for ch in self.channels))
                self._ser.flush()
            self._ser.close()
        except _PORT_ERRORS:
            pass
        self._ser = None
