"""Rigs: the strings of a robot and the controls that pull them.

A rig names its strings (travel in mm, stiffness k in N/mm, maximum force and speed) and
its *controls*: named gestures such as ``jaw`` 0..1 or ``nod`` −1..1, each mapped to string
pulls by a mixing table. Built-in rigs live in ``animatronic/rigs/*.rig`` in the same text
format that users write for their own robots.

String tension follows the paper's spring model ``K Z = ΔF`` (eq. 5): with K diagonal,
the tension change of string *s* is ``k_s × pull_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from animatronic.errors import UserError
from animatronic.fileio import read_user_text
from animatronic.validate import Reader, parse_toml

__all__ = ["StringSpec", "Control", "Rig", "load_rig", "builtin_rigs", "RIG_FORMAT"]

RIG_FORMAT = "animatronic-rig/1"


@dataclass(frozen=True)
class StringSpec:
    """One string of a rig.

    Attributes
    ----------
    id : str
        Short name, ``"a"`` .. ``"i"`` for the head.
    travel_mm : float
        Largest pull from the slack rest pose.
    stiffness_n_per_mm : float
        Spring constant k of what the string pulls (paper eq. 5).
    max_force_n : float
        Tension the string, knot and servo may carry.
    max_speed_mm_s : float
        Fastest pull the figure should see.
    preload_n : float
        Tension at zero pull.
    """

    id: str
    travel_mm: float
    stiffness_n_per_mm: float
    max_force_n: float
    max_speed_mm_s: float
    preload_n: float = 0.0
    description: str = ""


@dataclass(frozen=True)
class Control:
    """A named gesture mapped to string pulls.

    A value ``v`` pulls string ``s`` by ``positive[s] * v`` when ``v > 0`` and by
    ``negative[s] * (-v)`` when ``v < 0`` (mm per control unit).
    """

    name: str
    lo: float
    hi: float
    positive: dict[str, float] = field(default_factory=dict)
    negative: dict[str, float] = field(default_factory=dict)
    rest: float = 0.0
    description: str = ""

    @property
    def strings(self) -> list[str]:
        """Strings this control pulls, in mixing-table order."""
        return list(dict.fromkeys([*self.positive, *self.negative]))


@dataclass(frozen=True)
class Rig:
    """A robot: its strings and controls."""

    name: str
    strings: dict[str, StringSpec]
    controls: dict[str, Control]
    description: str = ""
    source: str = ""

    @property
    def string_ids(self) -> list[str]:
        return list(self.strings)

    def tension(self, pulls: np.ndarray) -> np.ndarray:
        """String tension in N for pulls in mm (paper eq. 5, K diagonal).

        Parameters
        ----------
        pulls : np.ndarray, shape=(..., n_strings)

        Returns
        -------
        np.ndarray, shape=(..., n_strings)
        """
        k = np.array([s.stiffness_n_per_mm for s in self.strings.values()])
        f0 = np.array([s.preload_n for s in self.strings.values()])
        out: np.ndarray = f0 + k * np.asarray(pulls, dtype=float)
        return out

    def travel(self) -> np.ndarray:
        """Travel of every string in mm, shape=(n_strings,)."""
        return np.array([s.travel_mm for s in self.strings.values()])


def builtin_rigs() -> list[str]:
    """Names of the rigs that ship with the package."""
    return sorted(p.name[: -len(".rig")] for p in resources.files("animatronic.rigs").iterdir() if p.name.endswith(".rig"))


def load_rig(spec: str, *, base: Path | None = None) -> Rig:
    """Load a rig by built-in name (``"head"``) or by path (relative to ``base``).

    Raises
    ------
    UserError
        Unknown name, missing file, or a rig file that does not validate.
    """
    looks_like_path = spec.endswith(".rig") or "/" in spec or "\\" in spec
    if not looks_like_path:
        names = builtin_rigs()
        if spec not in names:
            import difflib

            hint = difflib.get_close_matches(spec, names, n=1)
            msg = f"unknown rig {spec!r}; " + (f"did you mean {hint[0]!r}?" if hint else f"built-in rigs: {', '.join(names)}")
            msg += " (or give the path of a .rig file)"
            raise UserError(msg)
        text = resources.files("animatronic.rigs").joinpath(f"{spec}.rig").read_text(encoding="utf-8")
        return parse_rig(text, file=f"<built-in rig {spec}>", source=spec)
    path = Path(spec)
    if base is not None and not path.is_absolute():
        path = base / path
    return parse_rig(read_user_text(path, what="rig file"), file=path, source=spec)


_STRING_KEYS = ["description", "travel_mm", "stiffness_n_per_mm", "max_force_n", "max_speed_mm_s", "preload_n"]
_CONTROL_KEYS = ["description", "range", "rest", "positive", "negative"]


def parse_rig(text: str, *, file: str | Path, source: str = "") -> Rig:
    """Parse and validate the text of a rig file."""
    data = parse_toml(text, file=file)
    r = Reader(data, file=file, text=text)
    r.check_keys((), data, ["format", "name", "description", "strings", "controls"], required=["format", "strings"])
    fmt = data["format"]
    if fmt != RIG_FORMAT:
        raise r.error(("format",), f"expected format = {RIG_FORMAT!r}, got {fmt!r}")
    name = r.string(("name",), data.get("name", source or Path(str(file)).stem))
    strings: dict[str, StringSpec] = {}
    stable = r.table(("strings",), data["strings"])
    if not stable:
        raise r.error(("strings",), "a rig needs at least one string")
    from animatronic.limits import MAX_RIG_CONTROLS, MAX_RIG_STRINGS

    if len(stable) > MAX_RIG_STRINGS:
        raise r.error(("strings",), f"{len(stable)} strings; a rig has at most {MAX_RIG_STRINGS}")
    if len(r.table(("controls",), data.get("controls", {}))) > MAX_RIG_CONTROLS:
        raise r.error(("controls",), f"{len(data['controls'])} controls; a rig has at most {MAX_RIG_CONTROLS}")
    for sid, raw in stable.items():
        p = ("strings", sid)
        t = r.table(p, raw)
        r.check_keys(p, t, _STRING_KEYS, required=["travel_mm", "stiffness_n_per_mm", "max_force_n", "max_speed_mm_s"])
        strings[sid] = StringSpec(
            id=sid,
            travel_mm=r.number(p + ("travel_mm",), t["travel_mm"], lo=0, lo_open=True),
            stiffness_n_per_mm=r.number(p + ("stiffness_n_per_mm",), t["stiffness_n_per_mm"], lo=0),
            max_force_n=r.number(p + ("max_force_n",), t["max_force_n"], lo=0, lo_open=True),
            max_speed_mm_s=r.number(p + ("max_speed_mm_s",), t["max_speed_mm_s"], lo=0, lo_open=True),
            preload_n=r.number(p + ("preload_n",), t.get("preload_n", 0.0), lo=0),
            description=r.string(p + ("description",), t.get("description", "")),
        )
    controls: dict[str, Control] = {}
    for cname, raw in r.table(("controls",), data.get("controls", {})).items():
        p = ("controls", cname)
        t = r.table(p, raw)
        r.check_keys(p, t, _CONTROL_KEYS, required=["range"])
        rng = r.array(p + ("range",), t["range"])
        if len(rng) != 2:
            raise r.error(p + ("range",), "expected [min, max]")
        lo = r.number(p + ("range", 0), rng[0])
        hi = r.number(p + ("range", 1), rng[1])
        if not lo < hi:
            raise r.error(p + ("range",), f"min {lo:g} must be below max {hi:g}")
        mixes: dict[str, dict[str, float]] = {}
        for side in ("positive", "negative"):
            mt = r.table(p + (side,), t.get(side, {}))
            mix: dict[str, float] = {}
            for s, v in mt.items():
                r.string(p + (side, s), s, choices=strings, what="string")
                mix[s] = r.number(p + (side, s), v)
            mixes[side] = mix
        if mixes["negative"] and lo >= 0:
            raise r.error(p + ("negative",), f"control range {lo:g}..{hi:g} has no negative side")
        rest = r.number(p + ("rest",), t.get("rest", min(max(0.0, lo), hi)), lo=lo, hi=hi)
        controls[cname] = Control(
            name=cname, lo=lo, hi=hi, positive=mixes["positive"], negative=mixes["negative"], rest=rest,
            description=r.string(p + ("description",), t.get("description", "")),
        )
    return Rig(name=name, strings=strings, controls=controls, description=str(data.get("description", "")), source=source)
