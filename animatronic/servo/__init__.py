"""Servo buses: Dynamixel Protocol 2.0, Pololu Maestro, and the virtual Dynamixel bus ``sim``.

:func:`open_bus` turns a ``--port`` value into a :class:`~animatronic.servo.bus.ServoBus`:

``sim``
    a virtual Dynamixel bus (:mod:`animatronic.servo.sim`) with one XL330 per channel,
    served from its own process on a pseudo-terminal; the real SDK drives it.
``maestro:PATH``
    a Pololu Maestro on PATH (:mod:`animatronic.servo.maestro`).
``PATH`` or ``dynamixel:PATH``
    Dynamixel servos on a serial port (:mod:`animatronic.servo.dynamixel`).
"""

from __future__ import annotations

from collections.abc import Sequence

from animatronic.servo.bus import EXIT_FAULT, BusError, PortGone, ServoBus, ServoErrors, ServoInfo
from animatronic.show.model import Channel

__all__ = ["open_bus", "make_bus", "parse_port", "BusError", "PortGone", "ServoBus", "ServoErrors", "ServoInfo", "EXIT_FAULT"]


def parse_port(spec: str) -> tuple[str, str]:
    """``"sim"`` → ``("sim", "")``; ``"maestro:/dev/ttyACM0"`` → ``("maestro", "/dev/ttyACM0")``;
    a bare path → ``("dynamixel", path)``."""
    if spec == "sim":
        return "sim", ""
    for kind in ("maestro", "dynamixel"):
        if spec.startswith(kind + ":"):
            return kind, spec[len(kind) + 1 :]
    return "dynamixel", spec


def make_bus(spec: str, *, baud: int = 1_000_000, channels: Sequence[Channel] = ()) -> ServoBus:
    """The bus a ``--port`` value names, not yet opened."""
    kind, path = parse_port(spec)
    if kind == "sim":
        from animatronic.servo.simbus import SimBus

        return SimBus({ch.id: int(round(ch.zero)) for ch in channels}, baud=baud)
    if kind == "maestro":
        from animatronic.servo.maestro import MaestroBus

        return MaestroBus(path)
    from animatronic.servo.dynamixel import DynamixelBus

    return DynamixelBus(path, baud)


def open_bus(spec: str, *, baud: int = 1_000_000, channels: Sequence[Channel] = ()) -> ServoBus:
    """Make and open the bus a ``--port`` value names (see the module docstring).

    ``channels`` tells ``sim`` which servos to put on the virtual bus (one per channel,
    powered up at the channel's zero). Raises :class:`BusError`.
    """
    bus = make_bus(spec, baud=baud, channels=channels)
    bus.open()
    return bus
