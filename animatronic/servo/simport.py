"""The virtual bus in this process, on an injected clock: the SDK's port over a SimServer.

:class:`SimPort` is a ``dynamixel_sdk.PortHandler`` whose "wire" is a
:class:`~animatronic.servo.sim.SimServer` called directly: bytes written go to
``server.receive(data, now)``, its answer is read back. Time — the SDK's packet timeouts,
the servos' motion, the bus's deadlines — comes from one injected clock (a
:class:`~animatronic.playback.clock.FakeTimer` in tests), so what happens on the bus is
exact and repeatable: no pseudo-terminal, no process, no sleeping. A read that finds no
bytes lets a little fake time pass (``idle_s``), so the SDK's wait for a servo that does
not answer ends at its packet timeout in simulated milliseconds.

    server = SimServer([SimServo(i) for i in range(1, 10)])
    timer = FakeTimer()
    bus = DynamixelBus("sim")
    bus.attach(SimPort(server, timer), now=timer.now)
"""

from __future__ import annotations

from typing import Protocol

from animatronic.servo.dynamixel import _Port
from animatronic.servo.sim import SimServer

__all__ = ["SimPort"]


class _Clock(Protocol):
    def now(self) -> float: ...

    def advance(self, dt: float) -> None: ...


class _Wire:
    """What the SDK calls ``port.ser``: the server's answers, waiting to be read."""

    def __init__(self, port: "SimPort") -> None:
        self.port = port
        self.buf = bytearray()
        self.written = 0

    @property
    def in_waiting(self) -> int:
        return len(self.buf)

    def write(self, data: bytes | list[int]) -> int:
        data = bytes(data)
        self.written += len(data)
        self.buf += self.port.server.receive(data, self.port.clock.now())
        return len(data)

    def read(self, n: int) -> bytes:
        if not self.buf:
            self.port.clock.advance(self.port.idle_s)
            return b""
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out

    def reset_input_buffer(self) -> None:
        self.buf.clear()

    def close(self) -> None:
        pass


class SimPort(_Port):
    """An open SDK port whose other end is ``server``, on ``clock`` (see the module docstring).

    Parameters
    ----------
    server : SimServer
    clock : object with ``now()`` and ``advance(dt)``
        A :class:`~animatronic.playback.clock.FakeTimer`.
    baud : int
        Line rate (the SDK's byte time for its timeouts; the server checks nothing).
    latency_ms : float
        Reply latency the bus assumes (its packet timeouts).
    idle_s : float
        Simulated time an empty read takes.
    """

    def __init__(self, server: SimServer, clock: _Clock, *, baud: int = 1_000_000, latency_ms: float = 2.0, idle_s: float = 50e-6) -> None:
        super().__init__("simserver", latency_ms)
        self.server = server
        self.clock = clock
        self.idle_s = idle_s
        self.ser = _Wire(self)
        self.is_open = True
        self.setBaudRate(baud)

    def setBaudRate(self, baudrate: int) -> bool:  # noqa: N802 - SDK name
        self.baudrate = baudrate
        self.tx_time_per_byte = (1000.0 / baudrate) * 10.0
        return True

    def closePort(self) -> None:  # noqa: N802 - SDK name
        self.is_open = False

    def getCurrentTime(self) -> float:  # noqa: N802 - SDK name
        return self.clock.now() * 1000.0

    def wait_readable(self, timeout: float) -> bool:
        """Bytes to read within ``timeout`` s? (Lets the fake time pass while waiting.)"""
        if not self.ser.buf and timeout > 0:
            self.clock.advance(timeout)
        return bool(self.ser.buf)
