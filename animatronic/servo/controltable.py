"""Dynamixel control tables, one per model, from ROBOTIS's own model files.

The addresses and sizes of every Protocol 2.0 model come from the ``*.model`` files that
ROBOTIS ships inside ``dynamixel-sdk`` (``dynamixel_easy_sdk/control_table/``, the tables
of DYNAMIXEL Wizard): one :class:`ControlTable` per model number, read when first asked
for. What those files do not say (access, sign, factory value, how many indirect items
a model has) is added here by item name, from the ROBOTIS e-Manual pages. Protocol 1.0
servos (AX-12A, AX-18A and the MX series with 1.0 firmware) have no model file; their
tables are written out below from the e-Manual.

One table serves both the real bus (named addresses instead of magic numbers) and the
virtual bus (a servo's memory is a ``bytearray`` laid out by its model's table).

X-series EEPROM (addresses below 64) accepts writes only while Torque Enable is 0,
otherwise the servo answers Access Error (7). Protocol 1.0 servos keep EEPROM below 24
and lock it with the Lock item (47) instead.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Literal

__all__ = [
    "Item", "Model", "ControlTable", "IndirectBank", "MODELS", "MODEL_BY_NAME", "table", "item", "model_name",
    "BAUD_CODES", "BAUD_CODES_1", "baud_code", "baud_of", "TICKS_PER_REV", "RPM_PER_UNIT",
    "HARDWARE_ERRORS", "hardware_errors", "current_reading", "EEPROM_END", "DEFAULT_MODEL", "REFUSED_1",
    "HARDWARE_BITS_1",
]

Access = Literal["R", "RW"]
Area = Literal["eeprom", "ram"]

#: First RAM address of an X-series servo; everything below is EEPROM.
EEPROM_END = 64
TICKS_PER_REV = 4096
#: Velocity unit of Profile Velocity, Velocity Limit, Present Velocity (rev/min).
RPM_PER_UNIT = 0.229
#: XL330-M288: what ``--port sim`` puts on the bus.
DEFAULT_MODEL = 1200


@dataclass(frozen=True)
class Item:
    """One control-table entry.

    Attributes
    ----------
    name : str
        Snake-case name, e.g. ``"goal_position"``.
    address : int
    size : int
        Bytes (1, 2 or 4), little-endian.
    access : {"R", "RW"}
    default : int
        Factory value.
    signed : bool
        Two's-complement value (positions, velocities, currents, offsets).
    eeprom : bool
        Lives in EEPROM (kept over a reboot; X-series: writable only with torque off).
    """

    name: str
    address: int
    size: int
    access: Access
    default: int = 0
    signed: bool = False
    eeprom: bool = False

    @property
    def area(self) -> Area:
        return "eeprom" if self.eeprom else "ram"

    @property
    def end(self) -> int:
        return self.address + self.size


@dataclass(frozen=True)
class IndirectBank:
    """``count`` Indirect Address items (2 bytes each) from ``address`` and their
    Indirect Data bytes from ``data``: data byte *i* reads and writes the byte at the
    address held in address item *i*."""

    address: int
    data: int
    count: int


@dataclass(frozen=True)
class Model:
    """A servo model.

    Attributes
    ----------
    number : int
        What PING and address 0 report.
    name : str
    protocol : {1, 2}
        The protocol its firmware speaks out of the box (an X-series servo can be switched
        to 1.0 with Protocol Type, address 13).
    firmware : int
    no_load_rpm : float
        The speed the virtual servo moves at with no speed limit set.
    file : str or None
        ROBOTIS model file (Protocol 2.0 models).
    ticks_per_rev : float
        Position ticks per turn (AX: 1024 ticks over 300°).
    defaults : dict of str to int
        Factory values that differ from the generic ones.
    indirect : int
        Indirect items per bank (e-Manual; 0: none).
    """

    number: int
    name: str
    protocol: int
    firmware: int
    no_load_rpm: float
    file: str | None = None
    ticks_per_rev: float = TICKS_PER_REV
    defaults: dict[str, int] = field(default_factory=dict)
    indirect: int = 0

    @property
    def series(self) -> str:
        """``"X"``, ``"AX"`` or ``"MX"``."""
        return "AX" if self.name.startswith("AX") else "MX" if self.name.startswith("MX") else "X"


_X430 = {"temperature_limit": 72, "max_voltage_limit": 140, "min_voltage_limit": 60, "velocity_limit": 265,
         "position_p_gain": 640, "velocity_i_gain": 1000, "velocity_p_gain": 100, "present_input_voltage": 111}
_XM = {"temperature_limit": 80, "max_voltage_limit": 160, "min_voltage_limit": 95, "current_limit": 1193,
       "goal_current": 1193, "position_p_gain": 800, "velocity_i_gain": 1920, "velocity_p_gain": 100,
       "present_input_voltage": 120}
_AX = {"ccw_angle_limit": 1023, "temperature_limit": 70, "min_voltage_limit": 60, "max_voltage_limit": 140,
       "max_torque": 1023, "torque_limit": 1023, "present_voltage": 110, "punch": 32}
_MX1 = {"ccw_angle_limit": 4095, "temperature_limit": 80, "min_voltage_limit": 60, "max_voltage_limit": 160,
        "max_torque": 1023, "torque_limit": 1023, "present_voltage": 120, "p_gain": 32, "punch": 0}

MODELS: dict[int, Model] = {
    m.number: m
    for m in (
        Model(1200, "XL330-M288", 2, 46, 103.0, "xl330_m288.model", indirect=20),
        Model(1190, "XL330-M077", 2, 46, 383.0, "xl330_m077.model", indirect=20),
        Model(1060, "XL430-W250", 2, 45, 57.0, "xl430_w250.model", defaults=_X430, indirect=28),
        Model(1090, "2XL430-W250", 2, 45, 57.0, "2xl430_w250.model", defaults=_X430, indirect=28),
        Model(1020, "XM430-W350", 2, 45, 46.0, "xm430_w350.model", defaults=dict(_XM, velocity_limit=200), indirect=28),
        Model(1030, "XM430-W210", 2, 45, 77.0, "xm430_w210.model", defaults=dict(_XM, velocity_limit=330), indirect=28),
        Model(1120, "XM540-W270", 2, 45, 30.0, "xm540_w270.model",
              defaults=dict(_XM, current_limit=2047, goal_current=2047, velocity_limit=128), indirect=28),
        Model(1130, "XM540-W150", 2, 45, 53.0, "xm540_w150.model",
              defaults=dict(_XM, current_limit=2047, goal_current=2047, velocity_limit=230), indirect=28),
        Model(12, "AX-12A", 1, 24, 59.0, None, 1024 * 360 / 300, defaults=_AX),
        Model(18, "AX-18A", 1, 41, 97.0, None, 1024 * 360 / 300, defaults=_AX),
        Model(29, "MX-28", 1, 39, 55.0, None, defaults=_MX1),
        Model(310, "MX-64", 1, 39, 63.0, None, defaults=_MX1),
        Model(320, "MX-106", 1, 39, 45.0, None, defaults=_MX1),
    )
}
MODEL_BY_NAME: dict[str, Model] = {m.name.lower(): m for m in MODELS.values()}


# -- what the model files leave out, by item name ------------------------------------------------

_READ_ONLY = {
    "model_number", "model_information", "firmware_version", "registered_instruction", "hardware_error_status",
    "realtime_tick", "moving", "moving_status", "present_pwm", "present_current", "present_load", "present_velocity",
    "present_position", "velocity_trajectory", "position_trajectory", "present_input_voltage", "present_temperature",
    "backup_ready", "present_speed", "present_voltage", "registered",
}
_SIGNED = {
    "homing_offset", "goal_pwm", "goal_current", "goal_velocity", "goal_position", "present_pwm", "present_current",
    "present_load", "present_velocity", "present_position", "velocity_trajectory", "position_trajectory",
}
_DEFAULTS = {
    "id": 1, "baud_rate": 1, "return_delay_time": 250, "operating_mode": 3, "secondary_id": 255, "protocol_type": 2,
    "moving_threshold": 10, "temperature_limit": 70, "max_voltage_limit": 70, "min_voltage_limit": 35,
    "pwm_limit": 885, "current_limit": 1750, "velocity_limit": 445, "max_position_limit": 4095,
    "min_position_limit": 0, "pwm_slope": 140, "shutdown": 52, "status_return_level": 2, "velocity_i_gain": 1600,
    "velocity_p_gain": 180, "position_p_gain": 400, "goal_pwm": 885, "goal_current": 1750,
    "present_input_voltage": 50, "present_temperature": 30, "acceleration_limit": 32767,
}


def _snake(name: str) -> str:
    """``"Secondary(Shadow) ID"`` → ``"secondary_id"``; ``"BUS Watchdog"`` → ``"bus_watchdog"``."""
    name = re.sub(r"\(.*?\)", "", name)
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _model_file_rows(filename: str) -> list[tuple[int, int, str]]:
    """``(address, size, name)`` rows of the ``[control table]`` section of a ROBOTIS model file."""
    text = (resources.files("dynamixel_easy_sdk") / "control_table" / filename).read_text(encoding="utf-8")
    rows, inside = [], False
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("["):
            inside = line == "[control table]"
            continue
        parts = line.split("\t")
        if inside and len(parts) >= 3 and parts[0].isdigit():
            rows.append((int(parts[0]), int(parts[1]), parts[2]))
    return rows


# Protocol 1.0 tables (e-Manual: AX-12A, AX-18A, MX-28/64/106 with Protocol 1.0 firmware).
_P1_COMMON = [
    (0, 2, "model_number"), (2, 1, "firmware_version"), (3, 1, "id"), (4, 1, "baud_rate"),
    (5, 1, "return_delay_time"), (6, 2, "cw_angle_limit"), (8, 2, "ccw_angle_limit"), (11, 1, "temperature_limit"),
    (12, 1, "min_voltage_limit"), (13, 1, "max_voltage_limit"), (14, 2, "max_torque"), (16, 1, "status_return_level"),
    (17, 1, "alarm_led"), (18, 1, "shutdown"), (24, 1, "torque_enable"), (25, 1, "led"),
    (30, 2, "goal_position"), (32, 2, "moving_speed"), (34, 2, "torque_limit"), (36, 2, "present_position"),
    (38, 2, "present_speed"), (40, 2, "present_load"), (42, 1, "present_voltage"), (43, 1, "present_temperature"),
    (44, 1, "registered"), (46, 1, "moving"), (47, 1, "lock"), (48, 2, "punch"),
]
_P1_AX = [(26, 1, "cw_compliance_margin"), (27, 1, "ccw_compliance_margin"), (28, 1, "cw_compliance_slope"),
          (29, 1, "ccw_compliance_slope")]
_P1_MX = [(20, 2, "multi_turn_offset"), (22, 1, "resolution_divider"), (26, 1, "d_gain"), (27, 1, "i_gain"),
          (28, 1, "p_gain"), (50, 2, "realtime_tick"), (73, 1, "goal_acceleration")]
_P1_MX_CURRENT = [(68, 2, "current"), (70, 1, "torque_control_mode_enable"), (71, 2, "goal_torque")]
_P1_DEFAULTS = {"id": 1, "baud_rate": 1, "return_delay_time": 250, "status_return_level": 2, "alarm_led": 36, "shutdown": 36,
                "cw_compliance_margin": 1, "ccw_compliance_margin": 1, "cw_compliance_slope": 32,
                "ccw_compliance_slope": 32, "resolution_divider": 1, "present_temperature": 30}


@dataclass(frozen=True)
class ControlTable:
    """The control table of one model.

    Attributes
    ----------
    model : Model
    items : tuple of Item
        In address order.
    size : int
        Bytes of memory (the end of the last item or indirect data byte).
    eeprom_end : int
    indirect : tuple of IndirectBank
    """

    model: Model
    items: tuple[Item, ...]
    size: int
    eeprom_end: int
    indirect: tuple[IndirectBank, ...] = ()
    by_name: dict[str, Item] = field(default_factory=dict, repr=False, compare=False)

    def item(self, name: str) -> Item:
        """The entry called ``name`` (``KeyError`` saying which model lacks it)."""
        try:
            return self.by_name[name]
        except KeyError:
            raise KeyError(f"{self.model.name} has no control-table item {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self.by_name

    def covering(self, address: int, length: int) -> list[Item]:
        """Items that overlap ``address .. address + length``."""
        end = address + length
        return [it for it in self.items if it.address < end and it.end > address]

    def indirect_target(self, address: int, mem: bytes | bytearray) -> int | None:
        """The address an Indirect Data byte stands for (``None``: not indirect data)."""
        for b in self.indirect:
            i = address - b.data
            if 0 <= i < b.count:
                a = b.address + 2 * i
                return mem[a] | mem[a + 1] << 8
        return None


def _build(model: Model) -> ControlTable:
    if model.protocol == 2:
        rows = [(a, s, _snake(n)) for a, s, n in _model_file_rows(model.file or "")]
        rows = [r for r in rows if not re.fullmatch(r"indirect_(address|data)_(\d+|read|write)", r[2])]
        eeprom_end = EEPROM_END
        banks = []
        if model.indirect:
            banks.append(IndirectBank(168, 224, model.indirect))
            if model.indirect >= 28:  # the second bank of the X430/X540 (e-Manual)
                banks.append(IndirectBank(578, 634, 28))
        defaults = dict(_DEFAULTS)
    else:
        rows = list(_P1_COMMON) + (_P1_AX if model.series == "AX" else _P1_MX)
        if model.name in ("MX-64", "MX-106"):
            rows += _P1_MX_CURRENT
        eeprom_end = 24
        banks = []
        defaults = dict(_P1_DEFAULTS)
    defaults.update(model.defaults)
    items = []
    for a, s, n in sorted(rows):
        items.append(Item(n, a, s, "R" if n in _READ_ONLY else "RW", defaults.get(n, 0),
                          signed=model.protocol == 2 and n in _SIGNED, eeprom=a < eeprom_end))
    for b in banks:
        for i in range(b.count):
            items.append(Item(f"indirect_address_{_bank_index(banks, b, i)}", b.address + 2 * i, 2, "RW", b.data + i, eeprom=False))
            items.append(Item(f"indirect_data_{_bank_index(banks, b, i)}", b.data + i, 1, "RW", 0, eeprom=False))
    items.sort(key=lambda it: it.address)
    size = max(it.end for it in items)
    return ControlTable(model, tuple(items), size, eeprom_end, tuple(banks), {it.name: it for it in items})


def _bank_index(banks: list[IndirectBank], bank: IndirectBank, i: int) -> int:
    return sum(b.count for b in banks[: banks.index(bank)]) + i + 1


def _unknown_model(number: int) -> Model:
    return Model(number, f"model {number}", 2, 1, 60.0, "xl330_m288.model", indirect=20)


@cache
def table(model: int | Model = DEFAULT_MODEL) -> ControlTable:
    """The control table of a model (number or :class:`Model`); an unknown number gets the
    XL330-M288 layout, which every X-series servo shares below address 147."""
    m = model if isinstance(model, Model) else MODELS.get(model) or _unknown_model(model)
    return _build(m)


def item(name: str, model: int = DEFAULT_MODEL) -> Item:
    """The entry called ``name`` of a model (default: the X-series layout of the XL330)."""
    return table(model).item(name)


def model_name(number: int) -> str:
    """``"XL330-M288"`` for 1200; ``"model 1234"`` for numbers this table does not know."""
    m = MODELS.get(number)
    return m.name if m else f"model {number}"


#: Baud Rate item values (address 8) of X-series servos and the bit rates they select.
BAUD_CODES: dict[int, int] = {0: 9600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}
#: Baud Rate values (address 4) of Protocol 1.0 servos: 2 Mbps / (value + 1), the standard rates they land near.
BAUD_CODES_1: dict[int, int] = {1: 1_000_000, 3: 500_000, 4: 400_000, 7: 250_000, 9: 200_000, 16: 115_200, 34: 57_600, 103: 19_200, 207: 9600}


def baud_code(baud: int, protocol: int = 2) -> int:
    """The Baud Rate item value for a bit rate (``ValueError`` if a servo cannot do it)."""
    codes = BAUD_CODES if protocol == 2 else BAUD_CODES_1
    for code, rate in codes.items():
        if rate == baud:
            return code
    which = "X-series servos" if protocol == 2 else "Protocol 1.0 servos (AX, MX)"
    raise ValueError(f"Dynamixel {which} cannot run at {baud} baud; choose one of {', '.join(map(str, codes.values()))}")


def baud_of(code: int, protocol: int = 2) -> int | None:
    """The bit rate a Baud Rate item value selects (``None``: not a standard rate)."""
    return (BAUD_CODES if protocol == 2 else BAUD_CODES_1).get(code)


#: Hardware Error Status bits (address 70) and what they mean.
HARDWARE_ERRORS: dict[int, str] = {
    0x01: "input voltage", 0x04: "overheating", 0x08: "motor encoder", 0x10: "electrical shock", 0x20: "overload",
}


#: Protocol 1.0 error bits that say an instruction was not done (range, checksum,
#: instruction); the others are alarms (input voltage, angle limit, overheating, overload).
REFUSED_1 = 0x08 | 0x10 | 0x40
#: Protocol 1.0 alarm bits that are hardware errors: the same bits as in 2.0's Hardware
#: Error Status (input voltage 0x01, overheating 0x04, overload 0x20).
HARDWARE_BITS_1 = 0x01 | 0x04 | 0x20


def hardware_errors(bits: int) -> list[str]:
    """``["overload"]`` for Hardware Error Status 0x20; ``[]`` when all is well."""
    return [name for bit, name in HARDWARE_ERRORS.items() if bits & bit]


def current_reading(model: int | None, raw: int) -> tuple[float, str]:
    """Present Current (126) in its model's unit: mA (XL330 1 mA, XM430 2.69 mA per unit)
    or, on the XL430 that has no current sensor, Present Load in % (0.1 % per unit); the
    Present Load (40) of a Protocol 1.0 servo in % (CW negative)."""
    m = MODELS.get(model or -1)
    if m is None:
        return float(raw), ""
    if m.protocol == 1:
        # Present Load (40) of an AX/MX: 0.1 % of the maximum torque, bit 10 the direction (CW).
        load = (raw & 0x3FF) * 0.1
        return (-load if raw & 0x400 else load), "%"
    if "XL430" in m.name:
        return raw * 0.1, "%"
    if m.name.startswith("XM"):
        return raw * 2.69, "mA"
    return float(raw), "mA"
