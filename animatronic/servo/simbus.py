"""The bus behind ``--port sim``: the real Dynamixel code on a virtual bus of its own."""

from __future__ import annotations

from animatronic.servo.bus import BusError
from animatronic.servo.dynamixel import DynamixelBus
from animatronic.servo.sim import SimString, VirtualBus

__all__ = ["SimBus"]


class SimBus(DynamixelBus):
    """A :class:`DynamixelBus` on its own virtual bus: what ``--port sim`` plays on.

    Parameters
    ----------
    positions : mapping of id to int
        The servos on the virtual bus and their power-up positions.
    baud : int
        The servos' Baud Rate; the virtual bus checks the line rate against it.
    strings : mapping of id to SimString, optional
        Strings on the servos' spools (load past taut, a stall past the bind).

    Attributes
    ----------
    virtual : VirtualBus
        The virtual bus (its recordings, fault injection); ``None`` until opened.
    """

    kind = "sim"

    def __init__(self, positions: dict[int, int], *, baud: int = 1_000_000, strings: dict[int, SimString] | None = None) -> None:
        super().__init__("sim", baud, latency_ms=2.0)
        self.positions = dict(positions)
        self.strings = dict(strings or {})
        self.virtual: VirtualBus | None = None

    def describe(self) -> str:
        return f"virtual Dynamixel bus on {self.port} ({len(self.positions)} XL330 servos)"

    def open(self) -> None:
        try:
            self.virtual = VirtualBus(list(self.positions), positions=self.positions, baud=self.baud, strings=self.strings).start()
        except ValueError as exc:  # a baud rate no servo runs at
            raise BusError(str(exc)) from None
        self.port = self.virtual.port
        super().open()

    def close(self, *, torque_off: bool = False) -> None:
        super().close(torque_off=torque_off)
        if self.virtual is not None:
            self.virtual.close()
