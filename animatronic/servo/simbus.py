"""The bus behind ``--port sim``: the real Dynamixel code on a virtual bus of its own."""

from __future__ import annotations

from collections.abc import Sequence

from animatronic.servo import controltable as ct
from animatronic.servo.bus import BusError, ServoChannel
from animatronic.servo.dynamixel import DynamixelBus
from animatronic.servo.sim import SimString, VirtualBus, make_server
from animatronic.servo.sim.loopback import LocalBus, VirtualClock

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
    models : mapping of id to model number, optional
        Default: XL330-M288 for every servo.
    protocols : mapping of id to {1, 2}, optional
        Protocol Type of X-series servos that speak 1.0.
    loopback : bool
        Serve the bus in this process through the SDK's port on a :class:`VirtualClock`
        (no pseudo-terminal, no waiting: tests) instead of on a pseudo-terminal.

    Attributes
    ----------
    virtual : VirtualBus or LocalBus
        The virtual bus (its recordings, fault injection); ``None`` until opened.
    clock : VirtualClock or None
        With ``loopback``: the bus's time (advance it to let the servos move).
    """

    kind = "sim"

    def __init__(self, positions: dict[int, int], *, baud: int = 1_000_000, strings: dict[int, SimString] | None = None,
                 models: dict[int, int] | None = None, protocols: dict[int, int] | None = None,
                 loopback: bool = False) -> None:
        super().__init__("sim", baud, latency_ms=2.0)
        self.loopback = loopback
        self.clock: VirtualClock | None = None
        self.positions = dict(positions)
        self.strings = dict(strings or {})
        self.sim_models = {i: (models or {}).get(i, ct.DEFAULT_MODEL) for i in self.positions}
        self.sim_protocols = dict(protocols or {})
        self.virtual: VirtualBus | LocalBus | None = None

    @classmethod
    def for_channels(cls, channels: Sequence[ServoChannel], *, baud: int = 1_000_000) -> "SimBus":
        """One virtual servo per channel, at its rest, of its model (or an XL330-M288; an
        AX-12A for a Protocol 1.0 channel that names none)."""
        models, protocols = {}, {}
        for ch in channels:
            m = ct.MODEL_BY_NAME.get((ch.model or "").lower())
            if m is None:
                m = ct.MODELS[12 if ch.protocol == 1 else ct.DEFAULT_MODEL]
            models[ch.id] = m.number
            if ch.protocol != m.protocol:
                protocols[ch.id] = ch.protocol
        return cls({ch.id: int(round(ch.rest)) for ch in channels}, baud=baud, models=models, protocols=protocols)

    def describe(self) -> str:
        names = sorted({ct.model_name(m) for m in self.sim_models.values()})
        kinds = "" if names == [ct.model_name(ct.DEFAULT_MODEL)] else f": {', '.join(names)}"
        return f"virtual Dynamixel bus on {self.port} ({len(self.positions)} servos{kinds})"

    def _config(self) -> dict:
        return {"servos": self.sim_models, "positions": self.positions, "protocols": self.sim_protocols,
                "baud": self.baud, "strings": {i: (s.taut, s.bind, s.overload_s) for i, s in self.strings.items()}}

    def open(self) -> None:
        if self.loopback:
            self.clock = VirtualClock()
            local = LocalBus(make_server(self._config(), now=0.0), self.clock)
            self.virtual = local
            self.port = "loopback"
            self.attach(local.sdk_port(), now=self.clock.now)
            return
        try:
            self.virtual = VirtualBus(self.sim_models, positions=self.positions, protocols=self.sim_protocols,
                                      baud=self.baud, strings=self.strings).start()
        except ValueError as exc:  # a baud rate no servo runs at
            raise BusError(str(exc)) from None
        self.port = self.virtual.port
        super().open()

    def close(self, *, torque_off: bool = False) -> None:
        super().close(torque_off=torque_off)
        if self.virtual is not None:
            self.virtual.close()
