"""``SimPort``: the SDK's port over an in-process :class:`~animatronic.servo.sim.SimServer`
on an injected clock (the player's ``FakeTimer``) — the name the player tests use for
:class:`~animatronic.servo.sim.loopback.LoopbackPort`.

    server = SimServer([SimServo(i) for i in range(1, 10)])
    timer = FakeTimer()
    bus = DynamixelBus("sim")
    bus.attach(SimPort(server, timer), now=timer.now)
"""

from __future__ import annotations

from animatronic.servo.sim.loopback import Clock, LoopbackPort
from animatronic.servo.sim.server import SimServer

__all__ = ["SimPort"]


class SimPort(LoopbackPort):
    """An open SDK port whose other end is ``server``, on ``clock`` (``now()``, ``advance(dt)``).

    ``latency_ms`` is the reply latency the bus assumes (its packet timeouts); ``idle_s``
    the simulated time an empty read takes.
    """

    def __init__(self, server: SimServer, clock: Clock, *, baud: int = 1_000_000, latency_ms: float = 2.0, idle_s: float = 50e-6) -> None:
        super().__init__(server, clock, baud=baud, latency_ms=latency_ms, step_s=idle_s, name="simserver")
