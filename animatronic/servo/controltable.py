"""The Dynamixel X-series control table (XL330, XL430, XM430), Protocol 2.0.

One table of :class:`Item` rows (address, size, area, access, default) serves both the
real bus (named addresses instead of magic numbers) and the virtual bus (a servo's memory
is a ``bytearray`` laid out by this table). Addresses and sizes follow the ROBOTIS
e-Manual pages of the XL330-M288-T, XL430-W250-T and XM430-W350-T; the defaults are the
factory values where the e-Manual gives them.

Items below address 64 live in EEPROM: a servo accepts writes to them only while its
torque is off (Torque Enable = 0), otherwise it answers with an Access Error (7).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "Item", "Model", "ITEMS", "BY_NAME", "MODELS", "TABLE_SIZE", "EEPROM_END",
    "item", "model_name", "BAUD_CODES", "baud_code", "TICKS_PER_REV", "RPM_PER_UNIT",
    "HARDWARE_ERRORS", "hardware_errors", "current_reading",
]

Area = Literal["eeprom", "ram"]
Access = Literal["R", "RW"]

#: First RAM address; everything below is EEPROM.
EEPROM_END = 64
#: Bytes of memory the virtual servo keeps (covers indirect data 21–28 of the XM430).
TABLE_SIZE = 662
TICKS_PER_REV = 4096
#: Velocity unit of Profile Velocity, Velocity Limit, Present Velocity (rev/min).
RPM_PER_UNIT = 0.229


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
        Factory value (per model values live in :attr:`Model.defaults`).
    signed : bool
        Two's-complement value (positions, velocities, currents, offsets).
    """

    name: str
    address: int
    size: int
    access: Access
    default: int = 0
    signed: bool = False

    @property
    def area(self) -> Area:
        return "eeprom" if self.address < EEPROM_END else "ram"

    @property
    def end(self) -> int:
        return self.address + self.size


def _items() -> tuple[Item, ...]:
    rows = [
        # EEPROM
        Item("model_number", 0, 2, "R"),
        Item("model_information", 2, 4, "R"),
        Item("firmware_version", 6, 1, "R"),
        Item("id", 7, 1, "RW", 1),
        Item("baud_rate", 8, 1, "RW", 1),
        Item("return_delay_time", 9, 1, "RW", 250),
        Item("drive_mode", 10, 1, "RW", 0),
        Item("operating_mode", 11, 1, "RW", 3),
        Item("secondary_id", 12, 1, "RW", 255),
        Item("protocol_type", 13, 1, "RW", 2),
        Item("homing_offset", 20, 4, "RW", 0, signed=True),
        Item("moving_threshold", 24, 4, "RW", 10),
        Item("temperature_limit", 31, 1, "RW", 70),
        Item("max_voltage_limit", 32, 2, "RW", 70),
        Item("min_voltage_limit", 34, 2, "RW", 35),
        Item("pwm_limit", 36, 2, "RW", 885),
        Item("current_limit", 38, 2, "RW", 1750),
        Item("velocity_limit", 44, 4, "RW", 445),
        Item("max_position_limit", 48, 4, "RW", 4095),
        Item("min_position_limit", 52, 4, "RW", 0),
        Item("startup_configuration", 60, 1, "RW", 0),
        Item("pwm_slope", 62, 1, "RW", 140),
        Item("shutdown", 63, 1, "RW", 52),
        # RAM
        Item("torque_enable", 64, 1, "RW", 0),
        Item("led", 65, 1, "RW", 0),
        Item("status_return_level", 68, 1, "RW", 2),
        Item("registered_instruction", 69, 1, "R", 0),
        Item("hardware_error_status", 70, 1, "R", 0),
        Item("velocity_i_gain", 76, 2, "RW", 1600),
        Item("velocity_p_gain", 78, 2, "RW", 180),
        Item("position_d_gain", 80, 2, "RW", 0),
        Item("position_i_gain", 82, 2, "RW", 0),
        Item("position_p_gain", 84, 2, "RW", 400),
        Item("feedforward_2nd_gain", 88, 2, "RW", 0),
        Item("feedforward_1st_gain", 90, 2, "RW", 0),
        Item("bus_watchdog", 98, 1, "RW", 0),
        Item("goal_pwm", 100, 2, "RW", 885, signed=True),
        Item("goal_current", 102, 2, "RW", 1750, signed=True),
        Item("goal_velocity", 104, 4, "RW", 0, signed=True),
        Item("profile_acceleration", 108, 4, "RW", 0),
        Item("profile_velocity", 112, 4, "RW", 0),
        Item("goal_position", 116, 4, "RW", 0, signed=True),
        Item("realtime_tick", 120, 2, "R", 0),
        Item("moving", 122, 1, "R", 0),
        Item("moving_status", 123, 1, "R", 0),
        Item("present_pwm", 124, 2, "R", 0, signed=True),
        Item("present_current", 126, 2, "R", 0, signed=True),
        Item("present_velocity", 128, 4, "R", 0, signed=True),
        Item("present_position", 132, 4, "R", 0, signed=True),
        Item("velocity_trajectory", 136, 4, "R", 0, signed=True),
        Item("position_trajectory", 140, 4, "R", 0, signed=True),
        Item("present_input_voltage", 144, 2, "R", 50),
        Item("present_temperature", 146, 1, "R", 30),
        Item("backup_ready", 147, 1, "R", 0),
    ]
    # Indirect addresses 1–20 (2 bytes each) and their data bytes, then 21–28 (XM430).
    rows += [Item(f"indirect_address_{i + 1}", 168 + 2 * i, 2, "RW", 224 + i) for i in range(20)]
    rows += [Item(f"indirect_data_{i + 1}", 208 + i, 1, "RW", 0) for i in range(20)]
    rows += [Item(f"indirect_address_{i + 21}", 578 + 2 * i, 2, "RW", 634 + i) for i in range(8)]
    rows += [Item(f"indirect_data_{i + 21}", 634 + i, 1, "RW", 0) for i in range(8)]
    return tuple(rows)


ITEMS: tuple[Item, ...] = _items()
BY_NAME: dict[str, Item] = {it.name: it for it in ITEMS}


def item(name: str) -> Item:
    """The control-table entry called ``name`` (``KeyError`` names the valid ones)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"no control-table item {name!r}") from None


@dataclass(frozen=True)
class Model:
    """A servo model: its number, firmware and the defaults that differ from :data:`ITEMS`.

    ``no_load_rpm`` is the speed the virtual servo moves at when Profile Velocity is 0.
    """

    number: int
    name: str
    firmware: int
    no_load_rpm: float
    defaults: dict[str, int]


MODELS: dict[int, Model] = {
    m.number: m
    for m in (
        Model(1200, "XL330-M288", 46, 103.0, {}),
        Model(1190, "XL330-M077", 46, 383.0, {}),
        Model(1060, "XL430-W250", 45, 57.0, {
            "temperature_limit": 72, "max_voltage_limit": 140, "min_voltage_limit": 60,
            "velocity_limit": 265, "position_p_gain": 640, "velocity_i_gain": 1000,
            "velocity_p_gain": 100, "present_input_voltage": 111,
        }),
        Model(1020, "XM430-W350", 45, 46.0, {
            "temperature_limit": 80, "max_voltage_limit": 160, "min_voltage_limit": 95,
            "current_limit": 1193, "goal_current": 1193, "velocity_limit": 200,
            "position_p_gain": 800, "velocity_i_gain": 1920, "velocity_p_gain": 100,
            "present_input_voltage": 120,
        }),
        Model(1030, "XM430-W210", 45, 77.0, {
            "temperature_limit": 80, "max_voltage_limit": 160, "min_voltage_limit": 95,
            "current_limit": 1193, "goal_current": 1193, "velocity_limit": 330,
            "position_p_gain": 800, "velocity_i_gain": 1920, "velocity_p_gain": 100,
            "present_input_voltage": 120,
        }),
    )
}
MODEL_BY_NAME: dict[str, Model] = {m.name.lower(): m for m in MODELS.values()}


def model_name(number: int) -> str:
    """``"XL330-M288"`` for 1200; ``"model 1234"`` for numbers this table does not know."""
    m = MODELS.get(number)
    return m.name if m else f"model {number}"


#: Baud Rate item values (address 8) and the bit rates they select.
BAUD_CODES: dict[int, int] = {0: 9600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}


def baud_code(baud: int) -> int:
    """The Baud Rate item value for a bit rate (``ValueError`` if a servo cannot do it)."""
    for code, rate in BAUD_CODES.items():
        if rate == baud:
            return code
    raise ValueError(f"Dynamixel X-series servos cannot run at {baud} baud; choose one of {', '.join(map(str, BAUD_CODES.values()))}")


#: Hardware Error Status bits (address 70) and what they mean.
HARDWARE_ERRORS: dict[int, str] = {
    0x01: "input voltage", 0x04: "overheating", 0x08: "motor encoder", 0x10: "electrical shock", 0x20: "overload",
}


def hardware_errors(bits: int) -> list[str]:
    """``["overload"]`` for Hardware Error Status 0x20; ``[]`` when all is well."""
    return [name for bit, name in HARDWARE_ERRORS.items() if bits & bit]


def current_reading(model: int | None, raw: int) -> tuple[float, str]:
    """Present Current (126) in its model's unit: mA (XL330 1 mA, XM430 2.69 mA per unit)
    or, on the XL430 that has no current sensor, Present Load in % (0.1 % per unit)."""
    m = MODELS.get(model or -1)
    if m is None:
        return float(raw), ""
    if m.name.startswith("XL430"):
        return raw * 0.1, "%"
    if m.name.startswith("XM430"):
        return raw * 2.69, "mA"
    return float(raw), "mA"
