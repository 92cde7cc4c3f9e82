"""The virtual bus without a pseudo-terminal: the SDK's port talking straight to a :class:`SimServer`.

:class:`LoopbackPort` is the SDK's ``PortHandler`` with its serial port replaced by
:class:`LoopbackSerial`, which hands every write to the server and serves its replies
once they are due. With a :class:`VirtualClock` nothing waits on the wall clock: a read
that finds nothing moves the clock on to the next reply (or by a small step, so reply
timeouts run out), which makes tests of the whole client path (the SDK,
:class:`~animatronic.servo.dynamixel.DynamixelBus`, set-up, monitor) fast and the same on
a loaded machine as on an idle one. With ``clock=time.monotonic`` it runs in real time.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from dynamixel_sdk import PortHandler

from animatronic.servo.sim.server import Reply, SimServer

__all__ = ["VirtualClock", "LoopbackSerial", "LoopbackPort"]


class VirtualClock:
    """Seconds that pass only when told to (``clock()`` reads it)."""

    def __init__(self, now: float = 0.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now

    def advance(self, dt: float) -> None:
        self.now += max(0.0, dt)


class LoopbackSerial:
    """Enough of ``serial.Serial`` for the SDK: bytes to the server, replies back when due.

    Parameters
    ----------
    server : SimServer
    clock : callable
        Seconds now (a :class:`VirtualClock`, or ``time.monotonic``).
    step_s : float
        How far a read that finds nothing moves a virtual clock when no reply is coming.
    """

    def __init__(self, server: SimServer, clock: Callable[[], float], *, baudrate: int = 1_000_000, step_s: float = 0.0002) -> None:
        self.server = server
        self.clock = clock
        self.step_s = step_s
        self.is_open = True
        self._pending: deque[Reply] = deque()
        self._arrived = bytearray()
        self.baudrate = baudrate

    @property
    def baudrate(self) -> int:
        return self._baud

    @baudrate.setter
    def baudrate(self, value: int) -> None:
        self._baud = int(value)
        self.server.line_baud = self._baud

    def _virtual(self) -> bool:
        return isinstance(self.clock, VirtualClock)

    def _collect(self) -> None:
        now = self.clock()
        while self._pending and self._pending[0].at <= now:
            self._arrived += self._pending.popleft().data

    def write(self, data: bytes | bytearray | list[int]) -> int:
        data = bytes(data)
        self._collect()
        self._pending.extend(self.server.receive(data, self.clock()))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._collect()
        if not self._arrived and self._virtual():
            self.wait(self.step_s)
        out = bytes(self._arrived[:size])
        del self._arrived[:size]
        return out

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for bytes; whether some are there."""
        self._collect()
        if self._arrived:
            return True
        if self._virtual():
            clock = self.clock
            assert isinstance(clock, VirtualClock)
            if self._pending and self._pending[0].at <= clock.now + timeout:
                clock.now = max(clock.now, self._pending[0].at)
            else:
                clock.advance(timeout)
        else:
            end = time.monotonic() + timeout
            while not self._pending or self._pending[0].at > time.monotonic():
                if time.monotonic() >= end:
                    break
                time.sleep(min(0.0002, max(0.0, end - time.monotonic())))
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
        """Nothing is ever held back on the way out: the server read it at write time."""

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.is_open = False


class LoopbackPort(PortHandler):
    """The SDK's ``PortHandler`` on a :class:`SimServer` (name ``loopback``).

    Its timeouts run on ``clock``, so with a :class:`VirtualClock` a servo that does not
    answer costs no wall time at all.
    """

    def __init__(self, server: SimServer, clock: Callable[[], float] | None = None) -> None:
        super().__init__("loopback")
        self.server = server
        self.clock = clock or VirtualClock()

    def getCurrentTime(self) -> float:  # noqa: N802 - SDK name
        return self.clock() * 1000.0

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 - SDK name
        if self.is_open:
            self.closePort()
        self.ser = LoopbackSerial(self.server, self.clock, baudrate=self.baudrate)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def setupCustomPort(self, cflag_baud: int) -> bool:  # noqa: N802 - SDK name
        return self.setupPort(cflag_baud)


class LocalBus:
    """A :class:`SimServer` in this process with the control API of
    :class:`~animatronic.servo.sim.pty.VirtualBus` (``vb.get(1, "goal_position")``,
    ``vb.remove(2)``, ...) and a :class:`LoopbackPort` to reach it."""

    def __init__(self, server: SimServer, clock: Callable[[], float] | None = None) -> None:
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
        return self.server.call(name, args, self.clock())

    def __getattr__(self, name: str) -> object:
        from animatronic.servo.sim.server import CONTROL

        if name in CONTROL:
            return lambda *args: self.call(name, *args)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def close(self) -> None:
        pass
