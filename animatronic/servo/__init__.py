"""Servo buses: Dynamixel (Protocol 2.0 and 1.0), Pololu Maestro, and the virtual Dynamixel bus ``sim``.

:func:`open_bus` turns a ``--port`` value into a :class:`~animatronic.servo.bus.ServoBus`:

``sim``
    a virtual Dynamixel bus (:mod:`animatronic.servo.sim`) with one servo per channel
    (the channel's model, XL330-M288 by default), served from its own process on a
    pseudo-terminal; the real SDK drives it.
``maestro:PATH``
    a Pololu Maestro on PATH (:mod:`animatronic.servo.maestro`).
``PATH`` or ``dynamixel:PATH``
    Dynamixel servos on a serial port (:mod:`animatronic.servo.dynamixel`).
"""

from __future__ import annotations

from collections.abc import Sequence

from animatronic.servo.bus import EXIT_FAULT, BusError, PortGone, ServoBus, ServoChannel, ServoErrors, ServoInfo, Units

__all__ = [
    "open_bus", "make_bus", "parse_port", "port_units", "BusError", "PortGone", "ServoBus", "ServoChannel", "ServoErrors",
    "ServoInfo", "EXIT_FAULT",
]


def parse_port(spec: str) -> tuple[str, str]:
    """``"sim"`` → ``("sim", "")``; ``"maestro:/dev/ttyACM0"`` → ``("maestro", "/dev/ttyACM0")``;
    a bare path → ``("dynamixel", path)``."""
    if spec == "sim":
        return "sim", ""
    for kind in ("maestro", "dynamixel"):
        if spec.startswith(kind + ":"):
            return kind, spec[len(kind) + 1 :]
    return "dynamixel", spec


def port_units(spec: str) -> Units:
    """What a bus on ``spec`` takes: ``"us"`` for a Maestro, else Dynamixel ``"ticks"``."""
    return "us" if parse_port(spec)[0] == "maestro" else "ticks"


def make_bus(spec: str, *, baud: int = 1_000_000, channels: Sequence[ServoChannel] = ()) -> ServoBus:
    """The bus a ``--port`` value names, not yet opened (``sim``: one virtual servo per
    channel, of the channel's model and protocol, powered up at its rest)."""
    kind, path = parse_port(spec)
    if kind == "sim":
        from animatronic.servo.simbus import SimBus

        return SimBus.for_channels(channels, baud=baud)
    if kind == "maestro":
        from animatronic.servo.maestro import MaestroBus

        return MaestroBus(path)
    from animatronic.servo.dynamixel import DynamixelBus

    return DynamixelBus(path, baud)


def open_bus(spec: str, *, baud: int = 1_000_000, channels: Sequence[ServoChannel] = ()) -> ServoBus:
    """Make and open the bus a ``--port`` value names (see the module docstring).

    ``channels`` tells ``sim`` which servos to put on the virtual bus (one per channel,
    powered up at the channel's zero). Raises :class:`BusError`.
    """
    bus = make_bus(spec, baud=baud, channels=channels)
    bus.open()
    return bus
