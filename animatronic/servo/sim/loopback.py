"""The virtual bus without a pseudo-terminal: the SDK's port talking straight to a :class:`SimServer`.

:class:`LoopbackPort` is the SDK's ``PortHandler`` with its serial port replaced by
:class:`LoopbackSerial`, which hands every write to the server and serves each reply once
it is due (:attr:`~animatronic.servo.sim.server.Reply.at`). Time comes from one clock
object with ``now()`` and ``advance(dt)``:

- a :class:`VirtualClock` (or the player's ``FakeTimer``): nothing waits on the wall
  clock; waiting for a reply moves the clock on to it, and a read that finds nothing
  moves it a small step, so a servo that does not answer times out in simulated
  milliseconds. Tests of the whole client path (the SDK, ``DynamixelBus``, set-up,
  monitor, the player core) are then exact, and the same on a loaded machine;
- :data:`REAL_TIME`: the monotonic clock, waiting by sleeping.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Protocol

from dynamixel_sdk import PortHandler

from animatronic.servo.sim.server import Reply, SimServer

__all__ = ["Clock", "VirtualClock", "REAL_TIME", "LoopbackSerial", "LoopbackPort", "LocalBus"]


class Clock(Protocol):
    def now(self) -> float: ...

    def advance(self, dt: float) -> None: ...


class VirtualClock:
    """Seconds that pass only when told to.

    It is also a :class:`~animatronic.playback.clock.Timer` (``now``, ``sleep_until``), so
    code that waits on a timer (the calibrate session, its screen's polls) runs on the
    bus's time. One thread moves it on (the bus's); others may read it.
    """

    def __init__(self, start: float = 0.0) -> None:
        self.t = start

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += max(0.0, dt)

    def sleep_until(self, deadline: float, *, spin: float = 0.0, stop: threading.Event | None = None) -> bool:
        """Move on to ``deadline`` at once; ``False`` (and no move) if ``stop`` is set."""
        if stop is not None and stop.is_set():
            return False
        self.advance(deadline - self.t)
        return True


class _RealTime:
    """The monotonic clock; advancing it is sleeping."""

    virtual = False

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def advance(dt: float) -> None:
        if dt > 0:
            time.sleep(dt)


REAL_TIME = _RealTime()


class LoopbackSerial:
    """Enough of ``serial.Serial`` for the SDK: bytes to the server, replies back when due.

    Parameters
    ----------
    server : SimServer
    clock : Clock
    step_s : float
        How far a read that finds nothing moves a virtual clock.
    """

    def __init__(self, server: SimServer, clock: Clock, *, baudrate: int = 1_000_000, step_s: float = 50e-6) -> None:
        self.server = server
        self.clock = clock
        self.step_s = step_s
        self.is_open = True
        self._pending: deque[Reply] = deque()
        self._arrived = bytearray()
        self._virtual = getattr(clock, "virtual", True)
        self.baudrate = baudrate
        #: Bytes written so far.
        self.written = 0

    @property
    def baudrate(self) -> int:
        return self._baud

    @baudrate.setter
    def baudrate(self, value: int) -> None:
        self._baud = int(value)
        self.server.line_baud = self._baud

    def _collect(self) -> None:
        now = self.clock.now()
        while self._pending and self._pending[0].at <= now:
            self._arrived += self._pending.popleft().data

    def write(self, data: bytes | bytearray | list[int]) -> int:
        data = bytes(data)
        self._collect()
        self.written += len(data)
        self._pending.extend(self.server.receive(data, self.clock.now()))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._collect()
        if not self._arrived and self._virtual:
            self.clock.advance(self.step_s)
            self._collect()
        out = bytes(self._arrived[:size])
        del self._arrived[:size]
        return out

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for bytes; whether some are there."""
        self._collect()
        if self._arrived or timeout <= 0:
            return bool(self._arrived)
        now = self.clock.now()
        due = self._pending[0].at if self._pending else None
        self.clock.advance(min(timeout, due - now) if due is not None and due - now <= timeout else timeout)
        self._collect()
        return bool(self._arrived)

    @property
    def in_waiting(self) -> int:
        self._collect()
        return len(self._arrived)

    def reset_input_buffer(self) -> None:
        """Discard what has arrived (bytes still on the wire arrive later)."""
        self._collect()
        self._arrived.clear()

    def reset_output_buffer(self) -> None:
        """Nothing is held back on the way out: the server read it at write time."""

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.is_open = False


class LoopbackPort(PortHandler):
    """The SDK's ``PortHandler`` on a :class:`SimServer` (name ``loopback``), open at once.

    Its packet timeouts run on ``clock``, with the formula of the SDK (byte time × length +
    2 × ``latency_ms`` + 2 ms), so with a virtual clock a servo that does not answer costs
    no wall time at all.
    """

    def __init__(self, server: SimServer, clock: Clock | None = None, *, baud: int = 1_000_000,
                 latency_ms: float = 2.0, step_s: float = 50e-6, name: str = "loopback") -> None:
        super().__init__(name)
        self.server = server
        self.clock = clock or VirtualClock()
        self.latency_ms = latency_ms
        self.step_s = step_s
        self.baudrate = baud
        self.setupPort(0)

    def getCurrentTime(self) -> float:  # noqa: N802 - SDK name
        return self.clock.now() * 1000.0

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 - SDK name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0

    def setBaudRate(self, baudrate: int) -> bool:  # noqa: N802 - SDK name
        self.baudrate = baudrate
        self.tx_time_per_byte = (1000.0 / baudrate) * 10.0
        if self.ser is not None:
            self.ser.baudrate = baudrate
        return True

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 - SDK name
        self.ser = LoopbackSerial(self.server, self.clock, baudrate=self.baudrate, step_s=self.step_s)
        self.is_open = True
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def closePort(self) -> None:  # noqa: N802 - SDK name
        self.is_open = False

    def wait_readable(self, timeout: float) -> bool:
        """Bytes to read within ``timeout`` s? (The clock moves on while waiting.)"""
        return self.ser.wait(timeout)


class LocalBus:
    """A :class:`SimServer` in this process with the control API of
    :class:`~animatronic.servo.sim.pty.VirtualBus` (``vb.get(1, "goal_position")``,
    ``vb.remove(2)``, ...) and a :class:`LoopbackPort` to reach it."""

    def __init__(self, server: SimServer, clock: Clock | None = None) -> None:
        self.server = server
        self.clock = clock or VirtualClock()
        self.port = "loopback"

    def sdk_port(self) -> LoopbackPort:
        """A new SDK port on this bus (open it with ``openPort()``)."""
        return LoopbackPort(self.server, self.clock)

    @property
    def alive(self) -> bool:
        return True

    def call(self, name: str, *args: object) -> object:
        return self.server.call(name, args, self.clock.now())

    def __getattr__(self, name: str) -> object:
        from animatronic.servo.sim.server import CONTROL

        if name in CONTROL:
            return lambda *args: self.call(name, *args)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def close(self) -> None:
        pass
