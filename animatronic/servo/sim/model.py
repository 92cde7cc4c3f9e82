"""One virtual Dynamixel servo: control-table memory, instructions, motion, faults.

A :class:`SimServo` knows nothing of packets or wires: the dispatcher
(:mod:`animatronic.servo.sim.server`) calls :meth:`SimServo.read`, :meth:`~SimServo.write`
and the others with the time the instruction reached the servo, and they return the
status error number of Protocol 2.0 (0 = done; the 1.0 dispatcher turns it into 1.0's
error bits). Time is always passed in, so the model is deterministic.

Memory is laid out by the model's control table (:func:`animatronic.servo.controltable.table`):
EEPROM locked while torque is on (X-series) or by Lock (Protocol 1.0), read-only items,
position limits, Bus Watchdog, Indirect Address/Data (each Indirect Data byte reads and
writes the byte its Indirect Address names), REG WRITE/ACTION, CLEAR of the multi-turn
count, reboot and factory reset.

A servo may pull a :class:`SimString`: slack on one side of its taut point, loaded
(Present Current rising) past it, and unable to move beyond the point where the figure
binds; held there against a goal further on it stalls at full current and, after
``overload_s``, shuts down with an Overload hardware error (torque off, the alert bit in
every status packet) until it is rebooted, as a real X-series servo does.
"""

from __future__ import annotations

from dataclasses import dataclass

from animatronic.servo import controltable as ct
from animatronic.servo.protocol import ERR

__all__ = ["SimServo", "SimString", "OVERLOAD", "CLEAR_MULTI_TURN"]

#: Hardware Error Status bit of an overload (and the Shutdown bit that turns torque off for it).
OVERLOAD = 0x20
_WATCHDOG_FIRED = 0xFF  # Bus Watchdog reads -1 after it stopped the servo
#: CLEAR parameters that reset the multi-turn count (``01 44 58 4C 22``: 1, "DXL\"").
CLEAR_MULTI_TURN = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])
#: Speed unit of Moving Speed on Protocol 1.0 servos (rev/min).
_RPM_PER_UNIT_1 = 0.111


@dataclass
class SimString:
    """A string on a virtual servo's spool.

    Attributes
    ----------
    taut : int
        Position (ticks) where the string is just taut: on the far side of ``bind`` it
        is slack and the servo turns freely.
    bind : int
        Position where the figure binds: the servo cannot turn past it.
    overload_s : float
        Seconds of stalling against the bind before the Overload shutdown.
    """

    taut: int
    bind: int
    overload_s: float = 1.0

    @property
    def direction(self) -> int:
        """+1 when pulling means larger positions."""
        return 1 if self.bind >= self.taut else -1


class SimServo:
    """One virtual servo.

    Parameters
    ----------
    dxl_id : int
    model : int
        Model number (:data:`animatronic.servo.controltable.MODELS`).
    position : int, optional
        Present (and goal) position at power-up (default: the middle of the range).
    now : float
        Time of power-up (seconds on the caller's clock).
    protocol : {1, 2}, optional
        Protocol Type of an X-series servo (default: what the model speaks).

    Attributes
    ----------
    online : bool
        ``False``: the servo hears nothing (a loose cable).
    hold_torque : bool
        Another master keeps the torque on: Torque Enable = 0 does not stick.
    string : SimString or None
    """

    def __init__(self, dxl_id: int, model: int = ct.DEFAULT_MODEL, position: int | None = None, *,
                 now: float = 0.0, protocol: int | None = None) -> None:
        self.table = ct.table(model)
        self.model = self.table.model
        self.mem = bytearray(self.table.size)
        self.online = True
        self.hold_torque = False
        self.string: SimString | None = None
        if position is None:
            position = 512 if self.model.series == "AX" else 2048
        self._pos = float(position)
        self._last = now
        self._last_comm = now
        self._speed = 0.0  # ticks/s of the current move (time-based profiles)
        self._registered: tuple[int, bytes] | None = None
        self._stall_since: float | None = None
        self._x = self.model.protocol == 2  # an X-series table (whatever protocol it speaks now)
        self.factory_reset(keep_id=False)
        self.set("id", dxl_id)
        if protocol is not None and self.table.has("protocol_type"):
            self.set("protocol_type", protocol)

    # -- memory --------------------------------------------------------------------------

    @property
    def id(self) -> int:
        return self.mem[self.table.item("id").address]

    @property
    def protocol(self) -> int:
        """The protocol it answers in now (Protocol Type of an X-series servo)."""
        return self.get("protocol_type") if self.table.has("protocol_type") else self.model.protocol

    @property
    def baud(self) -> int | None:
        """The bit rate its Baud Rate item selects."""
        return ct.baud_of(self.get("baud_rate"), self.model.protocol)

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time: 2 µs per unit before a status packet."""
        return self.get("return_delay_time") * 2e-6

    @property
    def status_return_level(self) -> int:
        return self.get("status_return_level")

    @property
    def hardware_error(self) -> int:
        return self.get("hardware_error_status") if self._x else 0

    def get(self, name: str) -> int:
        it = self.table.item(name)
        return int.from_bytes(self.mem[it.address : it.end], "little", signed=it.signed)

    def set(self, name: str, value: int) -> None:
        """Poke a value, bypassing access rules (power-up state, tests, the monitor)."""
        it = self.table.item(name)
        v = int(value)
        self.mem[it.address : it.end] = (v & ((1 << 8 * it.size) - 1)).to_bytes(it.size, "little")
        if name == "present_position":
            self._pos = float(v)

    def factory_reset(self, *, keep_id: bool = True, keep_baud: bool = False) -> None:
        """Every item back to its factory value (FACTORY RESET 0xFF; 0x01 keeps the id,
        0x02 the id and the baud rate)."""
        id_at, baud_at = self.table.item("id").address, self.table.item("baud_rate").address
        dxl_id, baud = self.mem[id_at], self.mem[baud_at]
        self.mem[:] = bytes(self.table.size)
        for it in self.table.items:
            self.mem[it.address : it.end] = (it.default & ((1 << 8 * it.size) - 1)).to_bytes(it.size, "little")
        self.set("model_number", self.model.number)
        self.set("firmware_version", self.model.firmware)
        if keep_id:
            self.mem[id_at] = dxl_id
        if keep_baud:
            self.mem[baud_at] = baud
        self._registered = None
        self.set("present_position", round(self._pos))
        self.set("goal_position", round(self._pos))

    def reboot(self) -> None:
        """RAM back to its defaults; EEPROM and the position are kept."""
        end = self.table.eeprom_end
        eeprom = bytes(self.mem[:end])
        self.factory_reset()
        self.mem[:end] = eeprom

    # -- motion ---------------------------------------------------------------------------

    def _rpm_limit(self) -> float:
        m = self.model
        if not self._x:
            return m.no_load_rpm
        vl = self.get("velocity_limit") * ct.RPM_PER_UNIT
        return min(m.no_load_rpm, vl) if vl > 0 else m.no_load_rpm

    def _max_speed(self) -> float:
        """Ticks per second the servo moves at for the current profile."""
        rpm_limit = self._rpm_limit()
        per_rev = self.model.ticks_per_rev
        if not self._x:
            ms = self.get("moving_speed") & 0x3FF
            rpm = rpm_limit if ms == 0 else min(ms * _RPM_PER_UNIT_1, rpm_limit)
            return rpm / 60.0 * per_rev
        if self.get("drive_mode") & 0x04:  # time-based profile: speed fixed when the goal was set
            return self._speed or rpm_limit / 60.0 * per_rev
        pv = self.get("profile_velocity")
        rpm = rpm_limit if pv == 0 else min(pv * ct.RPM_PER_UNIT, rpm_limit)
        return rpm / 60.0 * per_rev

    def _torque(self) -> bool:
        return self.get("torque_enable") == 1

    def update(self, now: float) -> None:
        """Advance the motion model and the watchdog to ``now``."""
        dt = max(0.0, now - self._last)
        self._last = max(self._last, now)
        torque = self._torque()
        if self._x:
            wd = self.get("bus_watchdog") & 0xFF
            if torque and 0 < wd < 128 and now - self._last_comm > wd * 0.020:
                # Bus Watchdog: no packet for too long → stop where it is, refuse goals.
                self.set("bus_watchdog", _WATCHDOG_FIRED)
                self.set("goal_position", round(self._pos))
        vel = 0.0
        st = self.string
        goal = self.get("goal_position")
        arrived = now  # when the horn got where it is now (the motion is integrated lazily)
        if torque:
            target = goal
            if st is not None and st.direction * (goal - st.bind) > 0:
                target = st.bind  # the figure binds: the horn goes no further
            speed = self._max_speed()
            step = speed * dt
            d = target - self._pos
            if abs(d) <= step:
                new = float(target)
                arrived = now - dt + (abs(d) / speed if speed > 0 else 0.0)
            else:
                new = self._pos + (step if d > 0 else -step)
            vel = (new - self._pos) / dt if dt > 0 else 0.0
            self._pos = new
        if st is not None and self._x:
            self._string_load(now, arrived, torque, goal, st)
        p = round(self._pos)
        self.set("present_position", p)
        moving = abs(goal - p) > (self.get("moving_threshold") if self._x else 2)
        self.set("moving", int(moving))
        if self._x:
            self.set("present_velocity", round(vel / self.model.ticks_per_rev * 60.0 / ct.RPM_PER_UNIT))
            self.set("moving_status", int(moving) | (0 if moving else 0x01))
            self.set("realtime_tick", int(now * 1000) % 32768)
        else:
            units = min(1023, round(abs(vel) / self.model.ticks_per_rev * 60.0 / _RPM_PER_UNIT_1))
            self.set("present_speed", units | (0x400 if vel < 0 else 0))

    def _string_load(self, now: float, arrived: float, torque: bool, goal: int, st: SimString) -> None:
        """Present Current from the string's tension; the stall and the Overload shutdown."""
        d = st.direction
        load_item = "present_current" if self.table.has("present_current") else "present_load"
        full = 1000 if load_item == "present_load" else max(1, self.get("current_limit"))  # load in 0.1 %
        stalled = torque and d * (goal - st.bind) > self.get("moving_threshold") and abs(self._pos - st.bind) < 1.0
        if not torque:
            current = 0
        elif stalled:
            current = full
        else:
            stretch = d * (self._pos - st.taut)
            span = max(1, abs(st.bind - st.taut))
            current = round(0.6 * full * min(1.0, stretch / span)) if stretch > 0 else 0
        self.set(load_item, d * current)
        if not stalled:
            self._stall_since = None
            return
        if self._stall_since is None:
            self._stall_since = arrived
        if now - self._stall_since >= st.overload_s and self.get("shutdown") & OVERLOAD:
            self.set("hardware_error_status", self.get("hardware_error_status") | OVERLOAD)
            self.set("torque_enable", 0)
            self._stall_since = None
            self.set(load_item, 0)

    def touch(self, now: float) -> None:
        """A packet for this servo arrived (feeds the Bus Watchdog)."""
        self.update(now)
        self._last_comm = now

    # -- instructions ---------------------------------------------------------------------

    def _resolve(self, address: int, length: int) -> list[int]:
        """The memory address of each byte of ``address .. address + length`` (Indirect
        Data bytes stand for the byte their Indirect Address names)."""
        out = []
        for a in range(address, address + length):
            t = self.table.indirect_target(a, self.mem)
            out.append(a if t is None else t)
        return out

    def read(self, address: int, length: int, now: float) -> tuple[int, bytes]:
        """READ; returns ``(error, data)``."""
        self.update(now)
        if length <= 0 or address + length > self.table.size:
            return ERR["access"], b""
        addrs = self._resolve(address, length)
        if any(a >= self.table.size for a in addrs):
            return ERR["access"], b""
        return 0, bytes(self.mem[a] for a in addrs)

    def write(self, address: int, data: bytes, now: float) -> int:
        """WRITE; returns the status error number (0 = done)."""
        self.update(now)
        addrs = self._resolve(address, len(data))
        if addrs == list(range(address, address + len(data))):
            return self._write_span(address, bytes(data))
        # Through Indirect Data: write the bytes where they point, then check each item touched.
        if any(a >= self.table.size for a in addrs):
            return ERR["access"]
        byte_at = dict(zip(addrs, data))
        items = sorted({it for a in addrs for it in self.table.covering(a, 1)}, key=lambda it: it.address)
        if any(it.access != "RW" for it in items):
            return ERR["access"]
        for it in items:
            span = bytearray(self.mem[it.address : it.end])
            for a in range(it.address, it.end):
                if a in byte_at:
                    span[a - it.address] = byte_at[a]
            err = self._write_span(it.address, bytes(span))
            if err:
                return err
        return 0

    def _span_items(self, address: int, length: int) -> tuple[list[ct.Item], int]:
        """The items a write of ``length`` bytes at ``address`` covers, or an error number.

        A write must start and end on item boundaries and touch only RW items (gaps between
        items are skipped); otherwise the servo answers Access Error or Data Length Error.
        """
        items = self.table.covering(address, length)
        if not items:
            return [], ERR["access"]
        if items[0].address != address or items[-1].end != address + length:
            return [], ERR["data_length"]
        if any(it.access != "RW" for it in items):
            return [], ERR["access"]
        return items, 0

    def _write_span(self, address: int, data: bytes) -> int:
        items, err = self._span_items(address, len(data))
        if err:
            return err
        torque = self._torque()
        if any(it.eeprom for it in items):
            if self._x and torque:
                return ERR["access"]
            if not self._x and self.get("lock"):
                return ERR["access"]
        values = {it.name: int.from_bytes(data[it.address - address : it.end - address], "little", signed=it.signed) for it in items}
        err = self._check(values)
        if err:
            return err
        for it in items:
            self.mem[it.address : it.end] = data[it.address - address : it.end - address]
        if values.get("torque_enable") == 0 and self.hold_torque and torque:
            self.set("torque_enable", 1)  # another master turned it straight back on
        if values.get("torque_enable") == 1 and self.hardware_error:
            self.set("torque_enable", 0)  # after a shutdown only a reboot brings torque back
            return 0
        if values.get("torque_enable") == 1 and not torque:
            # Torque on: hold where the horn is instead of jumping to an old goal.
            self.set("goal_position", round(self._pos))
        if "goal_position" in values and self._x and self.get("drive_mode") & 0x04:
            pv = self.get("profile_velocity")
            self._speed = abs(values["goal_position"] - self._pos) / (pv / 1000.0) if pv else 0.0
        return 0

    def _limits(self) -> tuple[int, int]:
        """Goal positions the servo accepts in its present mode."""
        if not self._x:
            hi = 1023 if self.model.series == "AX" else 4095
            return self.get("cw_angle_limit"), self.get("ccw_angle_limit") or hi
        if self.get("operating_mode") == 3:
            return self.get("min_position_limit"), self.get("max_position_limit")
        return -1_048_575, 1_048_575

    def _check(self, values: dict[str, int]) -> int:
        """Range checks of a write (the error it gets, 0 if none)."""
        if self._x and ("goal_position" in values or "goal_velocity" in values):
            if self.get("bus_watchdog") & 0xFF == _WATCHDOG_FIRED and values.get("bus_watchdog", 1) != 0:
                return ERR["data_range"]
        if "goal_position" in values:
            lo, hi = self._limits()
            if not lo <= values["goal_position"] <= hi:
                return ERR["data_limit"]
        if "bus_watchdog" in values and values["bus_watchdog"] > 127:
            return ERR["data_range"]
        if "id" in values and not 0 <= values["id"] <= 252:
            return ERR["data_range"]
        if "baud_rate" in values and ct.baud_of(values["baud_rate"], self.model.protocol) is None:
            return ERR["data_range"]
        if "protocol_type" in values and values["protocol_type"] not in (1, 2):
            return ERR["data_range"]
        if "status_return_level" in values and values["status_return_level"] > 2:
            return ERR["data_range"]
        return 0

    def register(self, address: int, data: bytes) -> int:
        """REG WRITE: keep the write until ACTION."""
        self._registered = (address, bytes(data))
        self.set("registered_instruction" if self._x else "registered", 1)
        return 0

    def action(self, now: float) -> int:
        """ACTION: carry out the registered write (Result Fail if there is none)."""
        if self._registered is None:
            return ERR["result_fail"]
        address, data = self._registered
        self._registered = None
        self.set("registered_instruction" if self._x else "registered", 0)
        return self.write(address, data, now)

    def clear(self, params: bytes, now: float) -> int:
        """CLEAR: with ``01 44 58 4C 22`` the multi-turn count is reset, so Present Position
        comes back within one turn (0..4095); refused while the horn is moving."""
        self.update(now)
        if not self._x:
            return ERR["instruction"]
        if bytes(params) != CLEAR_MULTI_TURN:
            return ERR["data_range"]
        if self.get("moving"):
            return ERR["result_fail"]
        turn = int(self.model.ticks_per_rev)
        p = round(self._pos) % turn
        self.set("present_position", p)
        self.set("goal_position", p)
        return 0
