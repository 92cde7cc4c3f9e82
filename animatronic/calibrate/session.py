"""One string's servo during calibration: jog, read, sweep, and put it back to rest.

Every method talks to the bus and may take milliseconds (a sweep takes seconds), so the
calibrate screen calls them from its one bus thread, never from the UI thread.

While a string is calibrated its servo is in position mode with its position limits
opened to 0..4095 (EEPROM, so with torque off for the moment of the write), a gentle
Profile Velocity for jogging, no Bus Watchdog, and torque on, holding where it was found.
:meth:`StringSession.finish` sends it to rest (the new zero, or where it was found when
the string is left as it was), writes the position limits it should keep (the new ones,
or the old ones), and leaves torque as configured.

Its deadlines and pauses run on an injected :class:`~animatronic.playback.clock.Timer`:
the monotonic clock on a real bus, the bus's own clock on the in-process virtual bus
(``SimBus(loopback=True)``), where a sweep takes no wall time and goes the same on a
loaded machine.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from animatronic.playback.clock import MONOTONIC, Timer
from animatronic.servo.bus import BusError
from animatronic.servo.dynamixel import DynamixelBus, error_text, ticks_s_to_profile_velocity
from animatronic.servo.monitor import ServoStatus, read_status
from animatronic.show.model import Channel

__all__ = ["StringSession", "ServoMissing", "ServoLost", "SweepResult", "JOG_TICKS_S", "TOLERANCE"]

#: Jogging speed: about 20 rev/min, slow enough to stop before the figure binds.
JOG_TICKS_S = 1400.0
#: How close (ticks) a sweep has to come to each end to count as reached.
TOLERANCE = 12
_TICK_MAX = 4095
#: Status reads in a row without an answer before the servo counts as lost.
_MISSES = 3
#: Attempts per write before the servo counts as lost.
_WRITE_TRIES = 4


class ServoMissing(BusError):
    """The string's servo does not answer at its id."""


class ServoLost(BusError):
    """The servo stopped answering during the calibration."""


@dataclass(frozen=True)
class SweepResult:
    """How a sweep zero → max → zero went."""

    ok: bool
    message: str
    reached: int | None = None
    back: int | None = None


class StringSession:
    """Calibrate the servo of one channel on a Dynamixel bus.

    Parameters
    ----------
    bus : DynamixelBus
        Open (not configured for a show).
    channel : Channel
        The string's channel as the show has it.
    torque_off_at_end : bool
        Leave the servo's torque off after :meth:`finish` (default: on, holding rest).
    timer : Timer
        "Now" and waiting (default ``time.monotonic``; the bus's clock on a loopback bus).
    """

    def __init__(self, bus: DynamixelBus, channel: Channel, *, torque_off_at_end: bool = False,
                 timer: Timer = MONOTONIC) -> None:
        self.bus = bus
        self.timer = timer
        self.channel = channel
        self.id = channel.id
        self.torque_off_at_end = torque_off_at_end
        self.model: int | None = None
        self.found: dict[str, int] = {}
        self.goal = 0
        self.current_limit = 0
        self._misses = 0
        self._touched = False

    # -- start --------------------------------------------------------------------------

    def begin(self) -> ServoStatus:
        """Find the servo, note how it was, and get it ready to jog (torque on where it is).

        Raises :class:`ServoMissing` when it does not answer.
        """
        bus, i = self.bus, self.id
        self.model = bus.ping(i, tries=3)
        if self.model is None:
            raise ServoMissing(f"servo {i} did not answer on {bus.port} at {bus.baud} baud")
        for name in ("torque_enable", "operating_mode", "min_position_limit", "max_position_limit", "present_position", "current_limit"):
            v = bus.read(i, name)
            if v is None:
                raise ServoMissing(f"servo {i} answered a ping but not a read of {name}")
            self.found[name] = v
        self.current_limit = self.found["current_limit"]
        self._touched = True
        eeprom = {"operating_mode": 3, "min_position_limit": 0, "max_position_limit": _TICK_MAX}
        self._set_eeprom({k: v for k, v in eeprom.items() if self.found[k] != v})
        here = self.found["present_position"]
        self._steps([("bus_watchdog", 0), ("profile_acceleration", 0), ("goal_position", here),
                     ("profile_velocity", ticks_s_to_profile_velocity(JOG_TICKS_S)), ("torque_enable", 1)])
        self.goal = here
        return self.status()

    def _steps(self, steps: list[tuple[str, int]]) -> None:
        for name, value in steps:
            # A status packet can come late on a busy USB bus or machine: retry before
            # calling the servo lost.
            err = self.bus.write(self.id, name, value, tries=_WRITE_TRIES)
            if err == -1:
                raise ServoLost(f"servo {self.id} stopped answering (writing {name})")
            if err:
                raise BusError(f"servo {self.id}: cannot set {name} = {value} ({error_text(err)})")

    def _set_eeprom(self, values: dict[str, int]) -> None:
        """EEPROM items need torque off for the moment of the write."""
        if not values:
            return
        torque = self.bus.read(self.id, "torque_enable")
        self._steps([("torque_enable", 0), *values.items()])
        if torque:
            self._steps([("goal_position", self._present()), ("torque_enable", 1)])

    def _pause(self, seconds: float) -> None:
        self.timer.sleep_until(self.timer.now() + seconds, spin=0.0)

    def _present(self) -> int:
        v = self.bus.read(self.id, "present_position")
        if v is None:
            raise ServoLost(f"servo {self.id} stopped answering")
        return v

    # -- while jogging --------------------------------------------------------------------

    def status(self) -> ServoStatus:
        """One read of the servo's state; raises :class:`ServoLost` after a few misses."""
        st = read_status(self.bus, [self.id], {self.id: self.model or 0})[0]
        if st.answered:
            self._misses = 0
        else:
            self._misses += 1
            if self._misses >= _MISSES:
                raise ServoLost(f"servo {self.id} stopped answering")
        return st

    def goto(self, tick: int) -> int:
        """Move toward ``tick`` (clamped to 0..4095); returns the goal set."""
        tick = max(0, min(_TICK_MAX, int(tick)))
        self._steps([("goal_position", tick)])
        self.goal = tick
        return tick

    def jog(self, delta: int) -> int:
        return self.goto(self.goal + delta)

    def recover(self) -> ServoStatus:
        """After a hardware error (an overload against the bind): reboot the servo, which
        clears it, and hold where it stands again."""
        self.bus.reboot(self.id)
        deadline = self.timer.now() + 2.0
        while self.bus.ping(self.id, tries=2) is None:  # a real servo takes a moment to boot
            if self.timer.now() > deadline:
                raise ServoLost(f"servo {self.id} did not come back after a reboot")
            self._pause(0.05)
        here = self._present()
        self._steps([("profile_velocity", ticks_s_to_profile_velocity(JOG_TICKS_S)), ("goal_position", here), ("torque_enable", 1)])
        self.goal = here
        return self.status()

    # -- sweep ----------------------------------------------------------------------------

    def _travel(self, target: int, seconds: float, on_status: Callable[[ServoStatus], None], cancel: threading.Event) -> tuple[ServoStatus, str]:
        """Go to ``target``; returns the last status and why it stopped: "reached",
        "cancelled", "hardware" or "stalled"."""
        self.goto(target)
        deadline = self.timer.now() + seconds
        while True:
            st = self.status()
            on_status(st)
            if st.answered:
                if st.hardware_error:
                    return st, "hardware"
                if st.present is not None and abs(st.present - target) <= TOLERANCE:  # (answered: it is read)
                    return self._settle(st, on_status), "reached"
            if cancel.is_set():
                return st, "cancelled"
            if self.timer.now() > deadline:
                return st, "stalled"
            self._pause(0.03)

    def _settle(self, st: ServoStatus, on_status: Callable[[ServoStatus], None], seconds: float = 0.3) -> ServoStatus:
        """Wait (a little) until the horn stops moving, so the position reported is final."""
        deadline = self.timer.now() + seconds
        while self.timer.now() < deadline:
            self._pause(0.03)
            nxt = self.status()
            if not nxt.answered:
                break
            on_status(nxt)
            if nxt.present == st.present:
                return nxt
            st = nxt
        return st

    def sweep(self, zero: int, max_pull: int, *, leg_s: float = 1.5, on_status: Callable[[ServoStatus], None] = lambda s: None,
              cancel: threading.Event | None = None) -> SweepResult:
        """Go to ``zero`` (jog speed), then to ``max_pull`` and back, each leg in ``leg_s``."""
        cancel = cancel or threading.Event()
        speed = abs(max_pull - zero) / max(leg_s, 0.05)
        margin = 2.0 * leg_s + 1.0
        try:
            st, why = self._travel(zero, margin, on_status, cancel)
            if why == "reached":
                self._steps([("profile_velocity", ticks_s_to_profile_velocity(speed))])
                st, why = self._travel(max_pull, margin, on_status, cancel)
                reached = st.present
                if why == "reached":
                    st, why = self._travel(zero, margin, on_status, cancel)
                    if why == "reached":
                        return SweepResult(True, f"swept {zero} → {reached} → {st.present}: both ends reached", reached, st.present)
        finally:
            if not cancel.is_set():
                self._steps([("profile_velocity", ticks_s_to_profile_velocity(JOG_TICKS_S))])
        where = st.present if st.answered else None
        if why == "cancelled":
            return SweepResult(False, "sweep stopped", where)
        if why == "hardware":
            return SweepResult(False, f"the servo shut down at {where} ({st.error_text()}): the figure binds before the max-pull mark", where)
        return SweepResult(False, f"the servo stalled at {where} short of its goal {self.goal}: the figure binds there; mark max pull before it", where)

    # -- end ------------------------------------------------------------------------------

    def rest_position(self, new: Channel | None) -> int:
        """The new zero; or, for a string left as it was, where the servo was found."""
        return int(round(new.zero)) if new is not None else self.found.get("present_position", int(round(self.channel.zero)))

    def finish(self, new: Channel | None, *, wait_s: float = 3.0) -> str:
        """Send the servo to rest, give it the position limits it keeps (``new``'s, or the
        ones it had), and leave torque as configured. Returns what was done."""
        if not self._touched:
            return f"servo {self.id} untouched"
        rest = self.rest_position(new)
        limits = (
            {"min_position_limit": max(0, int(new.min)), "max_position_limit": min(_TICK_MAX, int(new.max))}
            if new is not None
            else {k: self.found[k] for k in ("min_position_limit", "max_position_limit")}
        )
        eeprom = dict(limits)
        if new is None and self.found.get("operating_mode") not in (None, 3):
            eeprom["operating_mode"] = self.found["operating_mode"]
        self._steps([("profile_velocity", ticks_s_to_profile_velocity(JOG_TICKS_S)), ("goal_position", rest)])
        # Wait until the horn has stopped at rest: torque off on the way would drop it short.
        deadline = self.timer.now() + wait_s
        last = None
        while self.timer.now() < deadline:
            here = self.bus.read(self.id, "present_position")
            if here is not None and (here == rest or (abs(here - rest) <= TOLERANCE and here == last)):
                break
            last = here
            self._pause(0.03)
        # Goal Position stays at rest through the EEPROM write (a goal outside the old
        # limits could not be written again).
        self._steps([("torque_enable", 0), *eeprom.items()])
        if not self.torque_off_at_end:
            self._steps([("torque_enable", 1)])
        self._touched = False
        torque = "off" if self.torque_off_at_end else "on"
        return f"servo {self.id} at rest ({rest}), limits {limits['min_position_limit']}..{limits['max_position_limit']}, torque {torque}"
