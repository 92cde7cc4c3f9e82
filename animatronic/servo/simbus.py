"""The bus behind ``--port sim``: the real Dynamixel code on a virtual bus of its own."""

from __future__ import annotations

from animatronic.servo.dynamixel import DynamixelBus
from animatronic.servo.sim import VirtualBus

__all__ = ["SimBus"]


class SimBus(DynamixelBus):
    """A :class:`DynamixelBus` on its own virtual bus: what ``--port sim`` plays on.

    Parameters
    ----------
    positions : mapping of id to int
        The servos on the virtual bus and their power-up positions.

    Attributes
    ----------
    virtual : VirtualBus
        The virtual bus (its recordings, fault injection); ``None`` until opened.
    """

    kind = "sim"

    def __init__(self, positions: dict[int, int], *, baud: int = 1_000_000) -> None:
        super().__init__("sim", baud, latency_ms=2.0)
        self.positions = dict(positions)
        self.virtual: VirtualBus | None = None

    def describe(self) -> str:
        return f"virtual Dynamixel bus on {self.port} ({len(self.positions)} XL330 servos)"

    def open(self) -> None:
        self.virtual = VirtualBus(list(self.positions), positions=self.positions).start()
        self.port = self.virtual.port
        super().open()

    def close(self, *, torque_off: bool = False) -> None:
        super().close(torque_off=torque_off)
        if self.virtual is not None:
            self.virtual.close()
