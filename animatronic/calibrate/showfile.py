"""Write calibrated channels into a show file, touching nothing else.

Through the show writer (tomlkit, :func:`animatronic.show.file.updated_text`): in each
``[channels.X]`` table only ``zero``, ``direction``, ``min`` and ``max`` change (a
missing table is added, before the tracks); every other byte of the file, comments,
layout and number style included, stays as it was. The new text must load as a show
whose channels hold exactly the new values and whose everything else equals the show as
it was loaded, or nothing is written. The write is atomic.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path

from animatronic.errors import UserError
from animatronic.fileio import atomic_write_text, read_user_text
from animatronic.show import Show
from animatronic.show.file import loads_show, show_to_dict, updated_text
from animatronic.show.model import Channel

__all__ = ["CALIBRATED_KEYS", "calibrated_channel", "write_channels", "SLACK_TICKS"]

#: The channel keys the calibration owns.
CALIBRATED_KEYS = ("zero", "direction", "min", "max")
#: Limit on the slack side of zero: a little room to let the string go slack (as ``new``).
SLACK_TICKS = 64
_TICK_MAX = 4095


def calibrated_channel(ch: Channel, zero: int, max_pull: int, *, slack: int = SLACK_TICKS) -> Channel:
    """``ch`` with the marked zero (taut) and max-pull positions.

    The direction is the sign from taut to max pull; the limits run from ``slack`` ticks
    on the slack side of zero to the max-pull mark, within 0..4095.
    """
    if zero == max_pull:
        raise ValueError("the max-pull mark must differ from the taut mark")
    d = 1 if max_pull > zero else -1
    lo, hi = sorted((zero - d * slack, max_pull))
    lo, hi = max(0, lo), min(_TICK_MAX, hi)
    return dataclasses.replace(ch, zero=float(zero), direction=d, min=float(lo), max=float(hi))


def write_channels(show: Show, original_text: str, channels: Mapping[str, Channel], path: str | os.PathLike[str] | None = None) -> Path:
    """Write ``channels`` into the show file ``path`` (default: ``show.path``).

    ``original_text`` is the file's text when the show was loaded: if the file changed on
    disk since (another editor saved it), nothing is written.

    Raises
    ------
    UserError
        The file changed on disk meanwhile, or the edit would not give the expected show.
    """
    target = Path(path) if path is not None else show.path
    if target is None:
        raise ValueError("write_channels needs a path for a show that was not loaded from a file")
    now = read_user_text(target, what="show file")
    values = "; ".join(f"{sid}: zero {c.zero:g}, direction {c.direction:+d}, min {c.min:g}, max {c.max:g}" for sid, c in channels.items())
    if now != original_text:
        raise UserError(f"the show changed on disk during the calibration, so it was not written (marked: {values})", file=target)
    expected = dataclasses.replace(show, channels={**show.channels, **{sid: dataclasses.replace(c, string=sid) for sid, c in channels.items()}})
    text = updated_text(expected, original_text)
    got, _ = loads_show(text, file=target)
    if show_to_dict(got) != show_to_dict(expected):
        raise UserError(f"could not write the calibration without changing other parts of the show (marked: {values})", file=target)
    atomic_write_text(target, text)
    return target
