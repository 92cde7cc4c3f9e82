"""What each Dynamixel servo on a bus is doing, read with one Fast Sync Read per refresh.

One read of the control table from Torque Enable (64) to Present Temperature (146) gives,
per servo, torque, hardware error status, goal, moving, present current (or load), present
position, input voltage and temperature: 83 bytes. Where every servo has it (X-series,
firmware 45 and later) it is a Fast Sync Read, one status packet for all of them; else a
Sync Read, one status packet each. A servo that does not answer becomes a row that says
so; it never stops the others.

Protocol 1.0 has no Sync Read: each 1.0 servo gets one READ. An AX/MX table gives the same
facts from Torque Enable (24) to Moving (46), 23 bytes, with Present Load (% of the maximum
torque) for the current, and its hardware errors in the error bits of the status packet;
an X-series servo set to Protocol 1.0 keeps its X-series table and block.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from animatronic.servo import controltable as ct

__all__ = ["ServoStatus", "BLOCK", "BLOCK_1", "read_status", "status_table", "decode_status"]

_FIRST = ct.item("torque_enable")
_LAST = ct.item("present_temperature")
#: ``(address, length)`` of the block read per servo.
BLOCK = (_FIRST.address, _LAST.end - _FIRST.address)
_AX = ct.table(12)
#: The block of a Protocol 1.0 table (AX, MX): Torque Enable (24) to Moving (46).
BLOCK_1 = (_AX.item("torque_enable").address, _AX.item("moving").end - _AX.item("torque_enable").address)


@dataclass(frozen=True)
class ServoStatus:
    """One servo's state (``answered=False``: every value is ``None``)."""

    id: int
    model: int | None
    answered: bool
    torque: bool | None = None
    hardware_error: int | None = None
    goal: int | None = None
    moving: bool | None = None
    current: int | None = None
    present: int | None = None
    voltage: float | None = None
    temperature: int | None = None

    @property
    def model_name(self) -> str:
        return "" if self.model is None else ct.model_name(self.model)

    def current_text(self) -> str:
        """``"412 mA"`` or ``"12.5 %"`` (XL430 load)."""
        if self.current is None:
            return ""
        value, unit = ct.current_reading(self.model, self.current)
        return f"{value:.1f} %" if unit == "%" else f"{value:.0f} {unit}".rstrip()

    def error_text(self) -> str:
        if not self.answered:
            return "no answer"
        names = ct.hardware_errors(self.hardware_error or 0)
        return ", ".join(names) if names else "ok"

    @property
    def ok(self) -> bool:
        return self.answered and not self.hardware_error


def decode_status(dxl_id: int, model: int | None, data: bytes, *, error_bits: int = 0) -> ServoStatus:
    """A :class:`ServoStatus` from the bytes of the model's block: :data:`BLOCK` (an
    X-series table) or :data:`BLOCK_1` (a Protocol 1.0 table, whose hardware errors are the
    ``error_bits`` of its status packet)."""
    tab = ct.table(model if model is not None else ct.DEFAULT_MODEL)
    x = tab.has("hardware_error_status")
    base = (BLOCK if x else BLOCK_1)[0]

    def get(name: str) -> int:
        it = tab.item(name) if tab.has(name) else ct.item(name)
        return int.from_bytes(data[it.address - base : it.end - base], "little", signed=it.signed)

    if not x:
        return ServoStatus(
            id=dxl_id, model=model, answered=True, torque=bool(get("torque_enable")),
            hardware_error=error_bits & ct.HARDWARE_BITS_1, goal=get("goal_position"), moving=bool(get("moving")),
            current=get("present_load"), present=get("present_position"),
            voltage=get("present_voltage") / 10.0, temperature=get("present_temperature"),
        )
    return ServoStatus(
        id=dxl_id, model=model, answered=True, torque=bool(get("torque_enable")),
        hardware_error=get("hardware_error_status"), goal=get("goal_position"), moving=bool(get("moving")),
        current=get("present_current"), present=get("present_position"),
        voltage=get("present_input_voltage") / 10.0, temperature=get("present_temperature"),
    )


def read_status(bus, ids: Sequence[int], models: Mapping[int, int] | None = None) -> list[ServoStatus]:
    """What ``ids`` on a :class:`DynamixelBus` are doing: one (Fast) Sync Read of
    :data:`BLOCK` from the Protocol 2.0 servos, one READ from each 1.0 servo (the protocol
    each answered a ping in).

    ``models`` (id → model number, from a ping) chooses the block and the unit of the
    current column. Raises :class:`~animatronic.servo.bus.PortGone` only when the port
    itself is gone.
    """
    models = models or {}
    two = [i for i in ids if bus.protocols.get(i, 2) == 2]
    got: dict[int, tuple[bytes, int]] = {}
    if two:
        data2, _ = bus.sync_read(two, *BLOCK, fast=bus.supports_fast_read(two))
        got.update({i: (d, 0) for i, d in data2.items() if len(d) >= BLOCK[1]})
    for i in ids:
        if i in two:
            continue
        x = ct.table(models.get(i, ct.DEFAULT_MODEL)).has("hardware_error_status")
        address, length = BLOCK if x else BLOCK_1
        data, err = bus.read_with_error(i, address, length)
        if data is not None:
            got[i] = (data, err)
    out = []
    for i in ids:
        if i not in got:
            out.append(ServoStatus(id=i, model=models.get(i), answered=False))
        else:
            data, err = got[i]
            out.append(decode_status(i, models.get(i), data, error_bits=err))
    return out


def status_table(rows: Sequence[ServoStatus], *, title: str | None = None):
    """A rich Table of :func:`read_status` rows; a servo that did not answer is a red row."""
    from rich.table import Table
    from rich.text import Text

    t = Table(title=title, title_justify="left")
    for col in ("id", "model", "torque", "goal", "present", "moving", "load/current", "volts", "°C", "hardware error"):
        t.add_column(col, justify="left" if col in ("model", "hardware error") else "right")
    for r in rows:
        if not r.answered:
            t.add_row(str(r.id), r.model_name, "", "", "", "", "", "", "", Text("no answer", style="bold red"))
            continue
        err = Text(r.error_text(), style="bold red" if r.hardware_error else "green")
        t.add_row(
            str(r.id), r.model_name, "on" if r.torque else "off", str(r.goal), str(r.present),
            "yes" if r.moving else "", r.current_text(), f"{r.voltage:.1f}", str(r.temperature), err,
        )
    return t
