"""``sim``: a virtual Dynamixel bus that speaks real Protocol 2.0 and 1.0.

Three parts, each usable alone:

:mod:`~animatronic.servo.sim.model`
    :class:`SimServo`, one servo: its model's control table as memory, the instructions,
    motion at the profile speed, a :class:`SimString` on its spool, faults.
:mod:`~animatronic.servo.sim.server`
    :class:`SimServer`, the servos of one bus and the dispatch tables of both protocols:
    bytes in, bytes out, time passed in (each reply with the moment its last byte has
    crossed the wire). Tests of the protocol, the control table and the servo model use
    it directly: no pseudo-terminal, no sleeps.
:mod:`~animatronic.servo.sim.pty`
    :class:`VirtualBus`, the server on a pseudo-terminal in its own process, for the real
    SDK and other clients; its control calls (fault injection, reading memory back) go
    through one whitelisted :meth:`VirtualBus.call`.

What is modelled and what is not is listed in the README ("The virtual bus").
"""

from animatronic.servo.controltable import DEFAULT_MODEL as MODEL_DEFAULT
from animatronic.servo.sim.model import CLEAR_MULTI_TURN, OVERLOAD, SimServo, SimString
from animatronic.servo.sim.pty import VirtualBus, line_rate, make_server
from animatronic.servo.sim.server import CONTROL, Record, Reply, SimServer

__all__ = [
    "SimServo", "SimString", "SimServer", "VirtualBus", "Record", "Reply", "CONTROL", "MODEL_DEFAULT",
    "OVERLOAD", "CLEAR_MULTI_TURN", "line_rate", "make_server",
]
