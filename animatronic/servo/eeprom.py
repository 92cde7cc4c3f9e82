"""Safe EEPROM changes on a Dynamixel bus: a servo's id and its baud rate.

Both follow the same steps: find the servo (and refuse what cannot work: an id out of
range or already taken, a rate the servos cannot run at), turn its torque off (EEPROM is
writable only then), write, and check by ping that the servo answers as it now should;
then its torque is put back as it was. Bad input raises :class:`UserError` (exit 2); a
servo that refuses or does not answer as expected raises :class:`BusError` (exit 1).

``protocol=1`` does the same for Protocol 1.0 servos (AX-12A, AX-18A, MX with 1.0
firmware): their own Baud Rate values (2 Mbps / (value + 1)), their error bits, and no
broadcast ping (the other servos on the bus are not listed).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from animatronic.errors import UserError
from animatronic.servo import controltable as ct
from animatronic.servo.bus import BusError
from animatronic.servo.dynamixel import DynamixelBus, error_text

__all__ = ["check_id", "change_id", "change_baud", "Changed", "ACCESS_ERROR"]

#: Status error number of a refused write (EEPROM with torque on, a read-only item).
ACCESS_ERROR = 7
#: A servo applies a new baud rate right after its status packet; give it a moment.
_SETTLE_S = 0.02


@dataclass(frozen=True)
class Changed:
    """What was done (``"servo 3 (XL330-M288) is now id 7; ..."``) and, for a baud change,
    the other servos found at the old rate (id → model)."""

    message: str
    others: dict[int, int]


def check_id(value: int | str, what: str) -> int:
    """A Dynamixel id 0..252 (253 and up are reserved, 254 is broadcast), or UserError."""
    try:
        i = int(value)
    except (TypeError, ValueError):
        raise UserError(f"{what}: expected a servo id 0..252, got {value!r}") from None
    if not 0 <= i <= 252:
        raise UserError(f"{what}: servo ids are 0..252 (253 and up are reserved, 254 is broadcast), got {i}")
    return i


def _found_text(found: dict[int, tuple[int, int]]) -> str:
    return ", ".join(map(str, sorted(found))) if found else "none"


def _not_found(bus: DynamixelBus, dxl_id: int, protocol: int, found: dict[int, tuple[int, int]] | None = None) -> UserError:
    """No servo at ``dxl_id``: say what does answer (2.0) or how to find out (1.0)."""
    where = f"no servo answers at id {dxl_id} on {bus.port} at {bus.baud} baud"
    if protocol == 1:
        return UserError(f"{where} in Protocol 1.0 (list them with: animatronic servos scan --protocol 1 --port {bus.port})")
    found = bus.ping_all() if found is None else found
    hint = "" if found else "; AX/MX servos speak Protocol 1.0: add --protocol 1"
    return UserError(f"{where} (ids found: {_found_text(found)}){hint}")


def _torque_off(bus: DynamixelBus, dxl_id: int) -> bool:
    """Torque off; returns whether it was on."""
    was = bus.read(dxl_id, "torque_enable")
    if was:
        bus.write(dxl_id, "torque_enable", 0)
    return bool(was)


def _write_eeprom(bus: DynamixelBus, dxl_id: int, name: str, value: int, what: str, protocol: int = 2) -> int:
    """Write an EEPROM item; returns the error number (-1: no status came back)."""
    err = bus.write(dxl_id, name, value, tries=1)
    if protocol == 1:
        # 1.0 error bits: an alarm (overload, overheating...) does not undo the write.
        if err > 0 and err & ct.REFUSED_1:
            locked = " (is its EEPROM locked? Lock (47) = 1 holds until the power is cycled)" if err & 0x08 else ""
            raise BusError(f"servo {dxl_id} refused the {what} ({error_text(err, 1)}){locked}; nothing changed")
        return err
    if err == ACCESS_ERROR:
        raise BusError(
            f"servo {dxl_id} refused the {what} (access error: its torque is still on, so its EEPROM is locked; "
            f"is another program driving it?); nothing changed"
        )
    if err > 0:
        raise BusError(f"servo {dxl_id} refused the {what} ({error_text(err)}); nothing changed")
    return err


def change_id(bus: DynamixelBus, old: int, new: int, *, protocol: int = 2) -> Changed:
    """Give the servo at id ``old`` (speaking ``protocol``) the id ``new``.

    Raises
    ------
    UserError
        ``old`` or ``new`` out of range or equal, no servo at ``old``, ``new`` taken.
    BusError
        The servo refused (Access Error) or does not answer at ``new`` afterwards.
    """
    old, new = check_id(old, "OLD"), check_id(new, "NEW")
    if old == new:
        raise UserError(f"the servo already has id {old}")
    # Unicast pings answer in milliseconds; a broadcast ping waits ~0.8 s for 253 ids,
    # so it is only sent to list what is there when the servo is not.
    model = bus.ping(old, tries=3, protocol=protocol)
    if model is None:
        raise _not_found(bus, old, protocol)
    # A servo of either protocol at the new id would collide (one id, one channel); the
    # other protocol is asked once.
    other = 3 - protocol
    taken = bus.ping(new, tries=3, protocol=protocol) or bus.ping(new, protocol=other)
    if taken is not None:
        raise UserError(f"id {new} is taken on {bus.port} (a {ct.model_name(taken)} answers there); choose a free id")
    torque = _torque_off(bus, old)
    # The status packet comes from the old id, before the new one takes effect; a servo
    # that answers from the new id instead looks like silence here: the pings decide.
    _write_eeprom(bus, old, "id", new, f"new id {new}", protocol)
    at_new = bus.ping(new, tries=3, protocol=protocol)
    at_old = bus.ping(old, protocol=protocol)
    if at_new != model or at_old is not None:
        raise BusError(
            f"after writing id {new}, servo {old} {'still answers at ' + str(old) if at_old is not None else 'does not answer'}"
            f"{'' if at_new is None else f' and id {new} answers'}; run 'animatronic servos scan --port {bus.port}"
            f"{' --protocol 1' if protocol == 1 else ''}'"
        )
    if torque:
        bus.write(new, "torque_enable", 1)
    return Changed(f"servo {old} ({ct.model_name(model)}) is now id {new}; it answers at {new} and not at {old}", {})


def change_baud(bus: DynamixelBus, dxl_id: int, baud: int, *, protocol: int = 2) -> Changed:
    """Set the baud rate of the servo at ``dxl_id`` (speaking ``protocol``) to ``baud`` and
    switch the adapter to it.

    Raises
    ------
    UserError
        Id out of range, no servo at that id, a rate the servos cannot run at.
    BusError
        The servo refused, or does not answer at the new rate.
    """
    dxl_id = check_id(dxl_id, "--id")
    try:
        code = ct.baud_code(baud, protocol)
    except ValueError as exc:
        raise UserError(f"BAUD: {exc}") from None
    if baud not in ct.BAUD_CODES.values():
        # An AX/MX also runs at 500000, 400000, 250000, 200000 or 19200, but a show's bus
        # (and --baud) runs at the X series' rates: one bus, one rate for both kinds.
        shared = [b for b in ct.BAUD_CODES_1.values() if b in ct.BAUD_CODES.values()]
        raise UserError(f"BAUD: {baud} is not a rate a show's bus can run at; Protocol 1.0 servos share these "
                        f"with the X series: {', '.join(map(str, sorted(shared)))}")
    old_baud = bus.baud
    if protocol == 1:
        model_1 = bus.ping(dxl_id, tries=3, protocol=1)
        if model_1 is None:
            raise _not_found(bus, dxl_id, 1)
        model, others = model_1, {}
    else:
        found = bus.ping_all()
        if dxl_id not in found:
            raise _not_found(bus, dxl_id, 2, found)
        model = found[dxl_id][0]
        others = {i: m for i, (m, _) in found.items() if i != dxl_id}
    if baud == old_baud:
        return Changed(f"servo {dxl_id} already runs at {baud} baud; nothing changed", others)
    torque = _torque_off(bus, dxl_id)
    _write_eeprom(bus, dxl_id, "baud_rate", code, f"baud rate {baud}", protocol)
    time.sleep(_SETTLE_S)
    bus.set_line_baud(baud)
    if bus.ping(dxl_id, tries=3, protocol=protocol) != model:
        bus.set_line_baud(old_baud)
        back = bus.ping(dxl_id, tries=3, protocol=protocol) is not None
        where = f"it still answers at {old_baud} baud" if back else f"it answers at neither {baud} nor {old_baud} baud"
        raise BusError(f"servo {dxl_id} does not answer at {baud} baud after the change; {where}")
    if torque:
        bus.write(dxl_id, "torque_enable", 1)
    return Changed(f"servo {dxl_id} ({ct.model_name(model)}) now runs at {baud} baud and answers there", others)
