"""The show file's schema, declared once on the model's dataclass fields.

Every key of a show file is a field of a dataclass in :mod:`animatronic.show.model` whose
``metadata["toml"]`` is a :class:`Spec`: its type, default (the field's own default),
range, whether it is required, when it is written, and one line of help. From that one
declaration come

- loading: :func:`read_fields` checks unknown keys ("did you mean"), types and ranges and
  names the file, line and key path (through :class:`~animatronic.validate.Reader`);
- dumping: :func:`dump_fields` gives the plain data in file order and number style
  (a ``number`` is always written as a float, an ``int`` as an integer);
- the editor's limits (:func:`key_range`, :func:`output_range`, :func:`limits`);
- the README's table of keys (:func:`keys_table`; a test checks the README has it).

Structure that is more than a scalar (the bus table, the channel tables, the track array,
keyframes, the generator table) is declared here too, with the kinds ``table``,
``tables``, ``array``, ``keys`` and ``generator``; :mod:`animatronic.show.file` reads
those, and the rules that join fields (``min < max``, one of ``control``/``string``).

To add a key, add a field with :func:`key` to the model; nothing else needs to change.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import MISSING, dataclass
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from animatronic.rig import Rig
    from animatronic.show.model import Track
    from animatronic.validate import KeyPath, Reader

__all__ = [
    "Spec", "key", "specs", "read_fields", "dump_fields", "read_scalar",
    "key_range", "output_range", "limits", "keys_table", "SCALAR_KINDS",
]

Kind = Literal["number", "int", "string", "bool", "sha256", "table", "tables", "array", "keys", "generator"]
Write = Literal["always", "set", "changed"]

#: Kinds that :func:`read_fields` reads itself; the others are structure.
SCALAR_KINDS = frozenset({"number", "int", "string", "bool", "sha256"})


@dataclass(frozen=True)
class Spec:
    """How one model field appears in the show file.

    Attributes
    ----------
    kind : str
        ``number`` (int or float in the file, a float in the model, written as a float),
        ``int``, ``string``, ``bool``, ``sha256`` (64 hex digits), or structure:
        ``table`` (one sub-table, ``record``), ``tables`` (a table of sub-tables keyed by
        name), ``array`` (an array of tables), ``keys``, ``generator``.
    help : str
        One line for the README's table of keys.
    key : str or None
        The TOML key; by default the field's name.
    table : str or None
        The sub-table the key lives in (``"audio"`` for ``[audio] path``).
    required : bool
    lo, hi : float or None
        Allowed range (inclusive; ``lo_open`` makes the minimum exclusive).
    choices : tuple of str, or None
        Allowed strings.
    choices_from : str or None
        ``"controls"`` or ``"strings"``: allowed strings come from the show's rig.
    write : str
        When :func:`dump_fields` writes the key: ``always``, ``set`` (not None or ""),
        ``changed`` (set and different from the default).
    record : type or None
        The dataclass of a ``table``/``tables``/``array`` field.
    unit : str
        For the README (``"ms"``, ``"Hz"``).
    """

    kind: Kind
    help: str
    key: str | None = None
    table: str | None = None
    required: bool = False
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] | None = None
    choices_from: Literal["controls", "strings"] | None = None
    write: Write = "changed"
    record: type | None = None
    unit: str = ""


def key(default: Any = MISSING, *, kind: Kind, help: str, **spec: Any) -> Any:
    """A dataclass field that is a key of the show file (see :class:`Spec`)."""
    meta = {"toml": Spec(kind=kind, help=help, **spec)}
    if isinstance(default, (list, dict)):
        empty = default

        def factory() -> Any:
            return type(empty)(empty)

        return dataclasses.field(default_factory=factory, metadata=meta)
    if isinstance(default, type):  # a record class: a fresh instance per object
        return dataclasses.field(default_factory=default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclass(frozen=True)
class FieldSpec:
    """A model field with its :class:`Spec` and default, as the schema sees it."""

    attr: str
    key: str
    spec: Spec
    default: Any

    @property
    def kind(self) -> Kind:
        return self.spec.kind

    @property
    def path(self) -> tuple[str, ...]:
        return (self.spec.table, self.key) if self.spec.table else (self.key,)


_SPECS: dict[type, tuple[FieldSpec, ...]] = {}


def specs(cls: type) -> tuple[FieldSpec, ...]:
    """The file keys of a model class, in file order."""
    hit = _SPECS.get(cls)
    if hit is None:
        out = []
        for f in dataclasses.fields(cls):
            s = f.metadata.get("toml")
            if s is None:
                continue
            if f.default is not MISSING:
                d = f.default
            elif f.default_factory is not MISSING:
                d = f.default_factory()
            else:
                d = MISSING
            out.append(FieldSpec(f.name, s.key or f.name, s, d))
        hit = _SPECS[cls] = tuple(out)
    return hit


def _choices(spec: Spec, rig: Rig | None) -> list[str] | None:
    if spec.choices is not None:
        return list(spec.choices)
    if spec.choices_from is not None and rig is not None:
        return list(getattr(rig, spec.choices_from))
    return None


def read_scalar(r: Reader, path: KeyPath, value: Any, spec: Spec, *, rig: Rig | None = None) -> Any:
    """One scalar value checked against its spec (raises the Reader's UserError)."""
    k = spec.kind
    if k == "number":
        return r.number(path, value, lo=spec.lo, hi=spec.hi, lo_open=spec.lo_open)
    if k == "int":
        v = int(r.number(path, value, lo=spec.lo, hi=spec.hi, lo_open=spec.lo_open, integer=True))
        if spec.choices is not None and str(v) not in spec.choices:
            raise r.error(path, f"expected {' or '.join(spec.choices)}, got {value!r}")
        return v
    if k == "string":
        what = {"controls": "control", "strings": "string"}.get(spec.choices_from or "", "value")
        return r.string(path, value, choices=_choices(spec, rig), what=what)
    if k == "bool":
        return r.boolean(path, value)
    if k == "sha256":
        h = r.string(path, value)
        if len(h) != 64 or any(c not in "0123456789abcdef" for c in h.lower()):
            raise r.error(path, "expected 64 hexadecimal digits")
        return h.lower()
    raise ValueError(f"{k} is not a scalar kind")


def allowed_keys(cls: type) -> tuple[list[str], dict[str, list[FieldSpec]]]:
    """Top keys of a record (sub-table names included) and the keys of each sub-table."""
    top: list[str] = []
    subs: dict[str, list[FieldSpec]] = {}
    for fs in specs(cls):
        if fs.spec.table is None:
            top.append(fs.key)
        else:
            if fs.spec.table not in subs:
                top.append(fs.spec.table)
            subs.setdefault(fs.spec.table, []).append(fs)
    return top, subs


def read_fields(
    r: Reader, path: KeyPath, table: Mapping[str, Any], cls: type, *, rig: Rig | None = None, extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Check a table's keys against ``cls`` and read its scalar fields.

    Returns the model attributes found (``{attr: value}``); absent keys are left out, so
    the dataclass's defaults apply. Structural fields (tables, keys, generator) are left
    to the caller. ``extra`` are more allowed keys (``format``).
    """
    top, subs = allowed_keys(cls)
    r.check_keys(path, table, [*extra, *top], required=[fs.key for fs in specs(cls) if fs.spec.required and fs.spec.table is None])
    out: dict[str, Any] = {}
    for fs in specs(cls):
        if fs.spec.table is not None or fs.kind not in SCALAR_KINDS or fs.key not in table:
            continue
        out[fs.attr] = read_scalar(r, path + (fs.key,), table[fs.key], fs.spec, rig=rig)
    for name, group in subs.items():
        if name not in table:
            continue
        sp = path + (name,)
        t = r.table(sp, table[name])
        r.check_keys(sp, t, [fs.key for fs in group], required=[fs.key for fs in group if fs.spec.required])
        for fs in group:
            if fs.key in t:
                out[fs.attr] = read_scalar(r, sp + (fs.key,), t[fs.key], fs.spec, rig=rig)
    return out


def _written(fs: FieldSpec, v: Any, like: Mapping[str, Any] | None) -> bool:
    if v is None:
        return False
    if like is not None:
        # Editing a file: keep the keys it has; add a key only for a value that is not
        # the default (a file that leaves defaults out keeps leaving them out).
        return fs.key in like or bool(v != fs.default)
    w = fs.spec.write
    if w == "always":
        return True
    if w == "set":
        return bool(v != "")
    return bool(v != fs.default)


def plain(kind: Kind, v: Any) -> Any:
    """A model value in the file's number style (``number`` → float, ``int`` → int)."""
    if kind == "number":
        return float(v)
    if kind == "int":
        return int(v)
    if kind == "bool":
        return bool(v)
    return v


Structure = Callable[[FieldSpec, Any, Any], Any]


def dump_fields(obj: Any, *, structure: Structure | None = None, like: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The file data of one record: scalars first (in declaration order), then sub-tables.

    Parameters
    ----------
    obj : a model dataclass
    structure : callable, optional
        ``structure(fs, value, like)`` gives the data of a structural field (or None to
        leave it out); ``like`` is the field's data in the file being edited, if any.
    like : mapping, optional
        The record's data in the file being edited: keys it has are kept, defaults it
        leaves out stay out. Without it, each key's ``write`` rule decides.
    """
    scalars: dict[str, Any] = {}
    tables: dict[str, Any] = {}
    for fs in specs(type(obj)):
        v = getattr(obj, fs.attr)
        if fs.kind in SCALAR_KINDS:
            where = like if like is None or fs.spec.table is None else _sub(like, fs.spec.table)
            if not _written(fs, v, where):
                continue
            if fs.spec.table is None:
                scalars[fs.key] = plain(fs.kind, v)
            else:
                tables.setdefault(fs.spec.table, {})[fs.key] = plain(fs.kind, v)
            continue
        sub = None if like is None else like.get(fs.key)
        if like is not None and fs.key not in like and (v == fs.default or v is None):
            continue
        data = structure(fs, v, sub) if structure is not None else None
        if data is None:
            continue
        if fs.kind == "keys":
            scalars[fs.key] = data
        else:
            tables[fs.key] = data
    # A sub-table without its required key (``[audio]`` without ``path``) is not written.
    for name in [n for n in tables if any(fs.spec.table == n for fs in specs(type(obj)))]:
        need = [fs.key for fs in specs(type(obj)) if fs.spec.table == name and fs.spec.required]
        if any(k not in tables[name] for k in need):
            del tables[name]
    return {**scalars, **tables}


def _sub(like: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    v = like.get(name)
    return v if isinstance(v, Mapping) else {}


# -- limits the editor and the loader share ------------------------------------------------


def output_range(track: Track, rig: Rig) -> tuple[float, float]:
    """The range a track's output lives in: its control's range, or a raw string's
    travel in mm."""
    if track.control is not None:
        c = rig.controls[track.control]
        return c.lo, c.hi
    assert track.string is not None
    return 0.0, rig.strings[track.string].travel_mm


def key_range(track: Track, rig: Rig) -> tuple[float, float]:
    """Allowed keyframe values of a track, as the loader checks them.

    On a generated track the keys are an offset layer on the generator, so they may go as
    far below zero as above.
    """
    lo, hi = output_range(track, rig)
    if track.generator is not None:
        return -(hi - lo), hi - lo
    return lo, hi


def limits(cls: type, attr: str) -> tuple[float, float]:
    """``(lo, hi)`` of a numeric field (``-inf``/``inf`` where open), for input widgets."""
    for fs in specs(cls):
        if fs.attr == attr:
            lo = -math.inf if fs.spec.lo is None else fs.spec.lo
            hi = math.inf if fs.spec.hi is None else fs.spec.hi
            return lo, hi
    raise KeyError(f"{cls.__name__} has no file key {attr!r}")


# -- documentation -----------------------------------------------------------------------------


def _fmt_default(fs: FieldSpec) -> str:
    d = fs.default
    if fs.kind in ("table", "tables", "array", "keys", "generator") or d is MISSING:
        return "required" if fs.spec.required else "—"
    if d is None:
        return "—"
    if isinstance(d, bool):
        return "`true`" if d else "`false`"
    if isinstance(d, str):
        return f'`"{d}"`' if d else '`""`'
    if fs.kind == "number":
        return f"`{float(d)!r}`"
    return f"`{d}`"


def _fmt_range(fs: FieldSpec) -> str:
    s = fs.spec
    if s.choices is not None:
        return " or ".join(f"`{c}`" for c in s.choices)
    if s.choices_from is not None:
        return f"a rig {s.choices_from[:-1]}"
    if s.lo is None and s.hi is None:
        return ""
    lo = "" if s.lo is None else f"{'>' if s.lo_open else '≥'} {s.lo:g}"
    hi = "" if s.hi is None else f"≤ {s.hi:g}"
    if lo and hi and not s.lo_open:
        return f"{s.lo:g}..{s.hi:g}"
    return ", ".join(x for x in (lo, hi) if x)


def _row(fs: FieldSpec, prefix: str) -> tuple[str, str, str, str, str]:
    name = f"{fs.spec.table}.{fs.key}" if fs.spec.table else fs.key
    unit = f" ({fs.spec.unit})" if fs.spec.unit else ""
    return (f"`{prefix}{name}`", fs.kind, _fmt_default(fs), _fmt_range(fs), fs.spec.help + unit)


def _rows(cls: type, prefix: str) -> list[tuple[str, str, str, str, str]]:
    """Rows of a record's keys; nested records follow their table's row."""
    out = []
    for fs in specs(cls):
        rec = fs.spec.record
        if fs.kind == "table" and rec is not None:
            out.append((f"`[{prefix}{fs.key}]`", "table", "—", "", fs.spec.help))
            out += _rows(rec, f"{prefix}{fs.key}.")
        elif fs.kind == "tables" and rec is not None:
            out.append((f"`[{prefix}{fs.key}.X]`", "tables", "—", "X: a rig string", fs.spec.help))
            out += _rows(rec, f"{prefix}{fs.key}.X.")
        elif fs.kind == "array" and rec is not None:
            out.append((f"`[[{prefix}{fs.key}]]`", "array", "—", "", fs.spec.help))
            out += _rows(rec, f"{prefix}{fs.key}[].")
        else:
            out.append(_row(fs, prefix))
    return out


def keys_table() -> str:
    """The README's table of every show-file key, generated from the schema."""
    from animatronic.show.model import Show

    rows = [("`format`", "string", "required", '`"animatronic-show/1"`', "file format and version"), *_rows(Show, "")]
    head = "| key | type | default | allowed | meaning |\n| --- | --- | --- | --- | --- |\n"
    return head + "".join("| " + " | ".join(c.replace("|", "\\|") for c in r) + " |\n" for r in rows)
