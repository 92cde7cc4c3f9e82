"""A made-up figure for ``servos calibrate --port sim``: a string on every virtual servo.

Each string is slack where its servo powers up (the channel's zero), goes taut a little
way on (alternately toward larger and smaller positions, so the direction has to be
found), and binds a little beyond the rig's travel for it; pushed further, the servo
stalls and, after a while, shuts down with an Overload error as a real one would.
"""

from __future__ import annotations

from collections.abc import Sequence

from animatronic.rig import Rig
from animatronic.servo.sim import SimString
from animatronic.show.model import Channel

__all__ = ["virtual_figure"]


def virtual_figure(channels: Sequence[Channel], rig: Rig, *, overload_s: float = 2.0) -> dict[int, SimString]:
    """``{servo id: SimString}`` for the channels' servos (see the module docstring)."""
    out = {}
    for j, ch in enumerate(channels):
        d = 1 if j % 2 == 0 else -1
        start = int(round(ch.zero))
        taut = start + d * (90 + 15 * j)
        spec = rig.strings.get(ch.string)
        travel = (spec.travel_mm if spec is not None else 5.0) * ch.ticks_per_mm_eff()
        bind = taut + d * int(round(travel + 60 + 10 * j))
        out[ch.id] = SimString(max(0, min(4095, taut)), max(0, min(4095, bind)), overload_s)
    return out
