"""The servo-bus interface shared by Dynamixel, Maestro and the virtual bus.

A bus is opened, configured for its channels, sent one frame at a time (a value per
channel, in the bus's own units: Dynamixel ticks or Maestro microseconds), read back when
it can, and closed. The player only ever talks to this interface.

The servo layer takes numbers, not shows: a :class:`ServoChannel` says per column of a
frame which servo it is, its limits and rest in bus units, and (Dynamixel) its protocol
and model. Whoever knows the show builds them (``animatronic.playback.servo_channels``).

Errors
------
:class:`BusError` is a hardware or port problem worth one clear line and exit status 1:
the port cannot be opened, or (:class:`PortGone`) it disappeared mid-show. A servo that
does not answer is not an error: it is reported through :meth:`ServoBus.poll` events and
counted in :attr:`ServoBus.errors`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

__all__ = ["BusError", "PortGone", "ServoInfo", "ServoErrors", "ServoBus", "ServoChannel", "Units", "EXIT_FAULT"]

#: What :meth:`ServoBus.send` takes: Dynamixel ticks or Maestro microseconds.
Units = Literal["ticks", "us"]

#: Exit status when the hardware fails (the port vanished, a strict start found a servo missing).
EXIT_FAULT = 1


class BusError(Exception):
    """A port or hardware problem; the message says what and what to do."""


class PortGone(BusError):
    """The port went away while in use (USB unplugged, adapter reset, virtual bus closed)."""


@dataclass(frozen=True)
class ServoChannel:
    """One column of a frame, as the servo layer needs it: numbers in bus units.

    Attributes
    ----------
    id : int
        Servo id (Maestro: channel number).
    name : str
        What messages call it (the string it pulls: ``"e"``).
    min, max : float
        Position limits in bus units (ticks or µs); Dynamixel servos get them as their
        position limits.
    rest : float
        The rest pose (zero pull) in bus units; a virtual servo powers up there.
    protocol : {1, 2}
        Dynamixel protocol the servo speaks (1.0: AX, MX with 1.0 firmware).
    model : str or None
        The model expected at that id (``"AX-12A"``); ``None``: whatever answers.
    """

    id: int
    name: str = ""
    min: float = 0.0
    max: float = 4095.0
    rest: float = 2048.0
    protocol: int = 2
    model: str | None = None

    def label(self) -> str:
        """``"servo 5 (string e)"`` for messages."""
        return f"servo {self.id}" + (f" (string {self.name})" if self.name else "")


@dataclass(frozen=True)
class ServoInfo:
    """What a scan finds about one servo."""

    id: int
    model: int
    model_name: str
    firmware: int | None = None
    position: int | None = None
    torque: bool | None = None
    extra: dict[str, int] = field(default_factory=dict)


@dataclass
class ServoErrors:
    """Per-servo trouble seen during a show."""

    timeouts: int = 0
    corrupt: int = 0
    hardware: int = 0
    missing_since: float | None = None

    @property
    def total(self) -> int:
        return self.timeouts + self.corrupt + self.hardware


class ServoBus(ABC):
    """One servo bus.

    Life cycle: :meth:`open` → :meth:`configure` → :meth:`send` (many times, from one
    thread) with :meth:`poll` between frames when there is time → :meth:`close`.
    None of these methods may be called from two threads at once.

    Attributes
    ----------
    units : {"ticks", "us"}
        What :meth:`send` takes (see :func:`animatronic.render.to_units`).
    port : str
        Where the bus is, for messages.
    channels : list of ServoChannel
        As given to :meth:`configure`, one per column of a frame.
    active : np.ndarray of bool, shape=(n_channels,)
        Channels that answered at start (a missing servo is left out of every frame).
    errors : dict of int to ServoErrors
        Keyed by servo id (Maestro: channel number).
    """

    kind: ClassVar[str] = "bus"
    units: ClassVar[Units] = "ticks"
    #: Whether :meth:`poll` reads anything back (and so can notice a lost servo).
    can_monitor: ClassVar[bool] = False

    def __init__(self, port: str) -> None:
        self.port = port
        self.channels: list[ServoChannel] = []
        self.active = np.zeros(0, dtype=bool)
        self.errors: dict[int, ServoErrors] = {}

    def describe(self) -> str:
        return f"{self.kind} on {self.port}"

    @abstractmethod
    def open(self) -> None:
        """Open the port; raises :class:`BusError` with a clear message."""

    def scan(self) -> list[ServoInfo]:
        """Every servo that answers, with what can be read about it."""
        return []

    @abstractmethod
    def configure(self, channels: Sequence[ServoChannel], *, speeds: np.ndarray | None = None, watchdog_ms: float = 0.0) -> list[int]:
        """Prepare the servos of ``channels`` for a show.

        Parameters
        ----------
        channels : sequence of ServoChannel
            One per frame column; ``id`` is the servo id (Maestro: channel).
        speeds : np.ndarray, shape=(n_channels,), optional
            Speed limit per channel in bus units per second (set on the device where it
            has a profile; ``inf`` or ``None``: no limit).
        watchdog_ms : float
            Bus Watchdog: a servo stops by itself when no packet came for this long
            (0 = off; only servos that have one).

        Returns
        -------
        list of int
            Ids that did not answer; they are left out (:attr:`active`).
        """

    def present(self) -> np.ndarray:
        """Present position per channel in bus units, ``nan`` where unknown."""
        return np.full(len(self.channels), np.nan)

    @abstractmethod
    def send(self, values: np.ndarray) -> None:
        """Send one frame: ``values`` shape (n_channels,), bus units, already clamped.

        Raises :class:`PortGone` if the port went away.
        """

    def poll(self, now: float, deadline: float | None = None) -> list[str]:
        """Read back what the bus can (between frames), done by monotonic ``deadline``;
        returns messages worth showing once, e.g. a servo that stopped answering."""
        return []

    @abstractmethod
    def close(self, *, torque_off: bool = False) -> None:
        """Leave the servos as configured (watchdog off; torque off if asked) and close.

        Never raises: a port that is gone is simply closed.
        """

    def id_name(self, dxl_id: int) -> str:
        """``"servo 5 (string e)"`` for messages."""
        for ch in self.channels:
            if ch.id == dxl_id:
                return ch.label()
        return f"servo {dxl_id}"
