"""The show file's schema of generator parameters: every kind, its parameters, their
defaults, types and ranges.

A generated track stores ``[tracks.generator]`` with ``kind`` and any parameters that
differ from the defaults. They are checked here when the show is loaded (with the line
of the bad key); :mod:`animatronic.audio.generators` holds the code that turns features
into values and looks its parameters up here, so a parameter is declared once.

To add a parameter: add a :class:`Param` to its kind below, then use ``p["name"]`` in
the generator function.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

__all__ = [
    "Param", "GeneratorSchema", "GENERATOR_SCHEMAS", "MOUTH_CLASSES", "DEFAULT_OPENNESS",
    "MOUTH_SOURCES", "check_params", "params_table",
]

#: The mouth classes, in the order of their codes (see :mod:`animatronic.audio.mouth`).
MOUTH_CLASSES: tuple[str, ...] = ("rest", "closed", "fricative", "narrow", "mid", "open", "round")

#: Jaw opening (0..1) of each mouth class; a show may override any of them.
DEFAULT_OPENNESS: dict[str, float] = {
    "rest": 0.0,
    "closed": 0.0,
    "fricative": 0.15,
    "narrow": 0.3,
    "mid": 0.6,
    "open": 1.0,
    "round": 0.45,
}

#: Where mouth classes come from, besides the path of a label file.
MOUTH_SOURCES: tuple[str, ...] = ("features", "pocketsphinx", "transcript")

ParamKind = Literal["number", "int", "string", "table", "source"]


@dataclass(frozen=True)
class Param:
    """One generator parameter.

    ``kind``: ``number`` (a float), ``int``, ``string``, ``table`` (a table of numbers
    whose keys are those of the default, each within ``lo..hi``), ``source`` (one of
    :data:`MOUTH_SOURCES` or the path of a label file, relative to the show).
    """

    name: str
    default: Any
    kind: ParamKind = "number"
    lo: float | None = None
    hi: float | None = None
    help: str = ""


@dataclass(frozen=True)
class GeneratorSchema:
    """A generator kind: what it drives (for docs), its parameters, its output range."""

    kind: str
    help: str
    params: tuple[Param, ...]
    #: Value range of the output, in control units.
    lo: float = -1.0
    hi: float = 1.0

    def defaults(self) -> dict[str, Any]:
        return {p.name: (dict(p.default) if isinstance(p.default, dict) else p.default) for p in self.params}

    def param(self, name: str) -> Param | None:
        for p in self.params:
            if p.name == name:
                return p
        return None


def _lead(ms: float) -> Param:
    return Param("lead_ms", ms, lo=-1000.0, hi=2000.0, help="motion comes this much earlier than the sound (ms)")


def _seed(s: int) -> Param:
    return Param("seed", s, kind="int", lo=0, hi=2**31 - 1, help="random choices (same seed, same motion)")


GENERATOR_SCHEMAS: dict[str, GeneratorSchema] = {
    "jaw": GeneratorSchema(
        "jaw", "mouth opening from the voice: per mouth class × loudness", (
            Param("phonemes", "features", kind="source", help="features | transcript (the [audio] transcript, aligned) | pocketsphinx | path of a Rhubarb TSV / Audacity label file"),
            _lead(80.0),
            Param("attack_ms", 15.0, lo=0.0, hi=1000.0, help="time constant of opening (ms)"),
            Param("release_ms", 30.0, lo=0.0, hi=1000.0, help="time constant of closing (ms)"),
            Param("min_closed_ms", 30.0, lo=0.0, hi=500.0, help="every lip closure lasts at least this long (ms)"),
            Param("envelope", 0.5, lo=0.0, hi=1.0, help="how much loudness scales the opening (0 none .. 1 fully)"),
            Param("f1_blend", 0.5, lo=0.0, hi=1.0, help="vowels: class opening (0) .. F1-like estimate (1)"),
            Param("model_blend", 1.0, lo=0.0, hi=1.0, help="features mode: the rules above (0) .. the learned opening from the voice (1)"),
            Param("phone_blend", 0.5, lo=0.0, hi=1.0, help="phones (transcript, pocketsphinx, label file): their class opening (0) .. the learned opening from the voice (1)"),
            Param("max_speed", 35.0, lo=0.0, hi=1000.0, help="fastest change in control units per second (0: no limit)"),
            Param("openness", dict(DEFAULT_OPENNESS), kind="table", lo=0.0, hi=1.0, help="jaw opening of each mouth class"),
        ), lo=0.0, hi=1.0,
    ),
    "nod": GeneratorSchema(
        "nod", "forward nods on stressed syllables", (
            _lead(150.0),
            Param("amount", 0.25, lo=0.0, hi=1.0, help="size of the strongest nod"),
            Param("threshold", 0.75, lo=0.0, hi=1.0, help="stress (0..1) a syllable needs for a nod"),
            Param("min_gap_ms", 1500.0, lo=0.0, hi=10000.0, help="at most one nod this often (ms)"),
            Param("rise_ms", 150.0, lo=10.0, hi=2000.0, help="time to the bottom of a nod (ms)"),
            Param("fall_ms", 450.0, lo=10.0, hi=5000.0, help="time back up (ms)"),
        ), lo=0.0, hi=1.0,
    ),
    "brow": GeneratorSchema(
        "brow", "brow raised on pitch peaks and loud emphasis", (
            _lead(100.0),
            Param("amount", 0.5, lo=0.0, hi=1.0, help="height of a raise"),
            Param("pitch_st", 4.0, lo=0.1, hi=24.0, help="semitones above the local median pitch that count as a peak"),
            Param("emphasis", 0.97, lo=0.01, hi=1.0, help="syllable stress (0..1) that counts as loud emphasis"),
            Param("min_gap_ms", 2000.0, lo=0.0, hi=20000.0, help="at most one raise this often (ms)"),
            Param("hold_ms", 250.0, lo=0.0, hi=5000.0, help="the brow stays up this long (ms)"),
            Param("rise_ms", 120.0, lo=10.0, hi=2000.0, help="time to raise (ms)"),
            Param("fall_ms", 500.0, lo=10.0, hi=5000.0, help="time to come down (ms)"),
        ), lo=0.0, hi=1.0,
    ),
    "tilt": GeneratorSchema(
        "tilt", "head tilt at phrase ends; larger for a rising (question) pitch", (
            _lead(200.0),
            Param("amount", 0.25, lo=0.0, hi=1.0, help="largest tilt of a statement"),
            Param("question_gain", 2.0, lo=0.0, hi=10.0, help="questions tilt this many times more"),
            Param("move_ms", 600.0, lo=0.0, hi=10000.0, help="how long a tilt takes (ms)"),
            Param("hold_ms", 300.0, lo=0.0, hi=10000.0, help="the tilt lasts this long into the next phrase (ms)"),
            _seed(1),
        ),
    ),
    "turn": GeneratorSchema(
        "turn", "slow, small turns to a new heading at phrase boundaries", (
            _lead(300.0),
            Param("amount", 0.2, lo=0.0, hi=1.0, help="largest heading either way"),
            Param("move_ms", 900.0, lo=0.0, hi=20000.0, help="how long a turn takes (ms)"),
            _seed(2),
        ),
    ),
    "breath": GeneratorSchema(
        "breath", "idle breathing in long pauses", (
            _lead(0.0),
            Param("amount", 0.3, lo=0.0, hi=1.0, help="depth of a breath"),
            Param("period_s", 3.5, lo=0.5, hi=30.0, help="one breath every this many seconds"),
            Param("min_pause_ms", 700.0, lo=0.0, hi=60000.0, help="breathe only in pauses at least this long (ms)"),
            Param("fade_ms", 400.0, lo=0.0, hi=10000.0, help="fade in and out at the pause's ends (ms)"),
        ), lo=0.0, hi=1.0,
    ),
}


def _did_you_mean(word: str, choices: list[str]) -> str:
    hint = difflib.get_close_matches(word, choices, n=1, cutoff=0.5)
    return f"; did you mean {hint[0]!r}?" if hint else f"; expected one of: {', '.join(choices)}"


Fail = Callable[[tuple[str | int, ...], str], Exception]


def check_params(kind: Any, params: Mapping[str, Any], *, fail: Fail, folder: Path | None = None) -> dict[str, Any]:
    """Check a generator's kind and parameters; return them with the defaults filled in.

    Numbers come back as floats (``int`` parameters as ints), so ``150`` and ``150.0``
    are the same parameter.

    Parameters
    ----------
    kind : str
    params : mapping
        The parameters as given (without ``kind``).
    fail : callable
        ``fail(path, message)`` builds the exception to raise; ``path`` is relative to
        the generator table (``("kind",)``, ``("openness", "opn")``).
    folder : Path, optional
        The show's folder, to check that a label file given as ``phonemes`` exists
        (not checked without one).
    """
    if not isinstance(kind, str):
        raise fail(("kind",), f"expected a string, got {kind!r}")
    spec = GENERATOR_SCHEMAS.get(kind)
    if spec is None:
        raise fail(("kind",), f"unknown generator {kind!r}" + _did_you_mean(kind, list(GENERATOR_SCHEMAS)))
    out = spec.defaults()
    names = [p.name for p in spec.params]
    for name, value in params.items():
        par = spec.param(name)
        if par is None:
            raise fail((name,), f"unknown parameter {name!r} of generator {kind!r}" + _did_you_mean(name, names))
        out[name] = _value(par, value, (name,), fail, folder)
    return out


def _value(par: Param, value: Any, path: tuple[str | int, ...], fail: Fail, folder: Path | None) -> Any:
    if par.kind in ("string", "source"):
        if not isinstance(value, str):
            raise fail(path, f"expected a string, got {value!r}")
        if par.kind == "source" and value not in MOUTH_SOURCES and folder is not None:
            p = Path(value)
            full = p if p.is_absolute() else folder / p
            if not os.path.isfile(full):  # False, not OSError, for a name too long
                raise fail(path, f"expected {', '.join(repr(s) for s in MOUTH_SOURCES)} or a Rhubarb/Audacity label file; {str(full)!r} does not exist")
        return value
    if par.kind == "table":
        if not isinstance(value, Mapping):
            raise fail(path, f"expected a table such as {{ open = 1.0, mid = 0.6 }}, got {value!r}")
        out = dict(par.default)
        for k, v in value.items():
            if k not in out:
                raise fail(path + (k,), f"unknown entry {k!r}" + _did_you_mean(k, list(out)))
            out[k] = _number(par, v, path + (k,), fail)
        return out
    if par.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(path, f"expected an integer, got {value!r}")
        return int(_number(par, value, path, fail))
    return _number(par, value, path, fail)


def _number(par: Param, value: Any, path: tuple[str | int, ...], fail: Fail) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(path, f"expected a number, got {value!r}")
    if par.lo is not None and value < par.lo:
        raise fail(path, f"{value!r} is below the minimum {par.lo:g}")
    if par.hi is not None and value > par.hi:
        raise fail(path, f"{value!r} is above the maximum {par.hi:g}")
    return float(value)


def plain_params(kind: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Parameters in the file's number style: a ``number`` (and the entries of a table)
    as a float, an ``int`` as an integer; unknown kinds and names are left as they are."""
    spec = GENERATOR_SCHEMAS.get(kind)
    out: dict[str, Any] = {}
    for name, v in params.items():
        par = spec.param(name) if spec is not None else None
        if par is not None and par.kind == "number" and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = float(v)
        elif par is not None and par.kind == "int" and isinstance(v, float) and v.is_integer():
            v = int(v)
        elif par is not None and par.kind == "table" and isinstance(v, Mapping):
            v = {k: float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else x for k, x in v.items()}
        out[name] = v
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()) + " }"
    return str(v)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def params_table() -> str:
    """The README's table of generator parameters, generated from the schema."""
    lines = ["| kind | parameter | default | range | meaning |", "| --- | --- | --- | --- | --- |"]
    for spec in GENERATOR_SCHEMAS.values():
        for i, p in enumerate(spec.params):
            rng = "" if p.lo is None or p.hi is None else f"{_num(p.lo)}..{_num(p.hi)}"
            kind = f"`{spec.kind}`: {spec.help}" if i == 0 else ""
            cells = [kind, f"`{p.name}`", f"`{_fmt(p.default)}`", rng, p.help]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"
