"""Reading and writing ``*.show`` files (TOML, ``format = "animatronic-show/1"``).

Loading validates everything against the rig and raises :class:`UserError` naming the
file, line and key path; it never runs code from the file. Saving is atomic and keeps the
user's comments: when the file on disk has comments, the new content is merged into the
existing document with tomlkit, and the result is checked to parse back to exactly the new
content before it replaces the file.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from animatronic.errors import UserError
from animatronic.fileio import atomic_write_text, read_user_text
from animatronic.rig import Rig, load_rig
from animatronic.show.model import EASINGS, Bus, Channel, Generator, Key, Show, Track
from animatronic.validate import KeyPath, Reader, parse_toml

__all__ = ["SHOW_FORMAT", "load_show", "loads_show", "save_show", "dumps_show", "show_to_dict", "show_from_dict"]

SHOW_FORMAT = "animatronic-show/1"

_TOP_KEYS = ["format", "title", "rig", "rate", "duration", "audio", "bus", "channels", "tracks"]
_AUDIO_KEYS = ["path", "sha256"]
_BUS_KEYS = ["port", "baud", "lead_ms"]
_CHANNEL_KEYS = [
    "id", "zero", "direction", "spool_radius_mm", "ticks_per_mm", "zero_us", "us_per_mm",
    "min", "max", "min_us", "max_us", "max_speed_mm_s",
]
_TRACK_KEYS = ["name", "control", "string", "gain", "mute", "keys", "generator"]


# -- loading ---------------------------------------------------------------------------


def load_show(path: str | os.PathLike[str], *, rig: Rig | None = None) -> tuple[Show, Rig]:
    """Load and validate a show file.

    Returns
    -------
    show : Show
    rig : Rig
        The rig the show names, loaded relative to the show's folder.

    Raises
    ------
    UserError
        Missing or unreadable file, bad TOML, or any invalid content.
    """
    p = Path(path)
    return loads_show(read_user_text(p, what="show file"), file=p, rig=rig)


def loads_show(text: str, *, file: str | os.PathLike[str] = "<show>", rig: Rig | None = None) -> tuple[Show, Rig]:
    """Parse and validate the text of a show file (see :func:`load_show`)."""
    data = parse_toml(text, file=file)
    show, rig = show_from_dict(data, file=file, text=text, rig=rig)
    show.path = Path(file) if not str(file).startswith("<") else None
    return show, rig


def show_from_dict(
    data: Mapping[str, Any], *, file: str | os.PathLike[str] = "<show>", text: str = "", rig: Rig | None = None
) -> tuple[Show, Rig]:
    """Validate parsed TOML data and build a :class:`Show` (and load its rig)."""
    r = Reader(data, file=file, text=text)
    if "format" not in data:
        raise r.error((), f'missing format version; the first line should be format = "{SHOW_FORMAT}"')
    fmt = data["format"]
    if fmt != SHOW_FORMAT:
        if isinstance(fmt, str) and fmt.startswith("animatronic-show/"):
            raise r.error(("format",), f"unsupported show format {fmt!r}; this version reads {SHOW_FORMAT!r}")
        raise r.error(("format",), f"expected {SHOW_FORMAT!r}, got {fmt!r}")
    r.check_keys((), data, _TOP_KEYS)

    show = Show()
    show.title = r.string(("title",), data.get("title", ""))
    show.rig = r.string(("rig",), data.get("rig", "head"))
    show.rate = r.number(("rate",), data.get("rate", 100.0), lo=1.0, hi=1000.0)
    if "duration" in data:
        show.duration = r.number(("duration",), data["duration"], lo=0, lo_open=True)

    if "audio" in data:
        at = r.table(("audio",), data["audio"])
        r.check_keys(("audio",), at, _AUDIO_KEYS, required=["path"])
        show.audio = r.string(("audio", "path"), at["path"])
        if "sha256" in at:
            h = r.string(("audio", "sha256"), at["sha256"])
            if len(h) != 64 or any(c not in "0123456789abcdef" for c in h.lower()):
                raise r.error(("audio", "sha256"), "expected 64 hexadecimal digits")
            show.audio_sha256 = h.lower()

    if "bus" in data:
        bt = r.table(("bus",), data["bus"])
        r.check_keys(("bus",), bt, _BUS_KEYS)
        show.bus = Bus(
            port=r.string(("bus", "port"), bt.get("port", "sim")),
            baud=int(r.number(("bus", "baud"), bt.get("baud", 1_000_000), lo=1200, integer=True)),
            lead_ms=r.number(("bus", "lead_ms"), bt.get("lead_ms", 0.0), lo=-1000, hi=1000),
        )

    if rig is None:
        try:
            # Rig paths resolve relative to the show file.
            base = None if str(file).startswith("<") else Path(file).parent
            rig = load_rig(show.rig, base=base)
        except UserError as exc:
            if exc.file is None:
                raise r.error(("rig",), exc.message) from None
            raise

    if "channels" in data:
        ct = r.table(("channels",), data["channels"])
        for sid, raw in ct.items():
            p: KeyPath = ("channels", sid)
            r.string(p, sid, choices=rig.strings, what="string")
            show.channels[sid] = _channel(r, p, sid, raw)
        ids: dict[int, str] = {}
        for sid, ch in show.channels.items():
            if ch.id in ids:
                raise r.error(("channels", sid, "id"), f"bus id {ch.id} is also used by string {ids[ch.id]!r}")
            ids[ch.id] = sid

    names: set[str] = set()
    for i, raw in enumerate(r.array(("tracks",), data.get("tracks", []))):
        tr = _track(r, ("tracks", i), raw, rig)
        if tr.name in names:
            raise r.error(("tracks", i, "name"), f"track name {tr.name!r} is used twice")
        names.add(tr.name)
        show.tracks.append(tr)
    return show, rig


def _channel(r: Reader, p: KeyPath, sid: str, raw: Any) -> Channel:
    t = r.table(p, raw)
    r.check_keys(p, t, _CHANNEL_KEYS, required=["id"])
    ch = Channel(string=sid, id=int(r.number(p + ("id",), t["id"], lo=0, hi=252, integer=True)))
    for key in ("zero", "min", "max"):
        if key in t:
            setattr(ch, key, r.number(p + (key,), t[key]))
    if "direction" in t:
        d = r.number(p + ("direction",), t["direction"], integer=True)
        if d not in (1, -1):
            raise r.error(p + ("direction",), f"expected 1 or -1, got {t['direction']!r}")
        ch.direction = int(d)
    for key in ("spool_radius_mm", "ticks_per_mm", "us_per_mm", "max_speed_mm_s"):
        if key in t:
            setattr(ch, key, r.number(p + (key,), t[key], lo=0, lo_open=True))
    for key in ("zero_us", "min_us", "max_us"):
        if key in t:
            setattr(ch, key, r.number(p + (key,), t[key], lo=0, hi=4000))
    if not ch.min < ch.max:
        raise r.error(p + ("min",), f"min {ch.min:g} must be below max {ch.max:g}")
    if not ch.min <= ch.zero <= ch.max:
        raise r.error(p + ("zero",), f"zero {ch.zero:g} is outside min..max ({ch.min:g}..{ch.max:g})")
    if not ch.min_us < ch.max_us:
        raise r.error(p + ("min_us",), f"min_us {ch.min_us:g} must be below max_us {ch.max_us:g}")
    return ch


def _track(r: Reader, p: KeyPath, raw: Any, rig: Rig) -> Track:
    t = r.table(p, raw)
    r.check_keys(p, t, _TRACK_KEYS, required=["name"])
    name = r.string(p + ("name",), t["name"])
    if not name.strip():
        raise r.error(p + ("name",), "track name is empty")
    tr = Track(name=name)
    if ("control" in t) == ("string" in t):
        raise r.error(p, f"track {name!r} needs exactly one of 'control' or 'string'")
    if "control" in t:
        tr.control = r.string(p + ("control",), t["control"], choices=rig.controls, what="control")
        c = rig.controls[tr.control]
        lo, hi = c.lo, c.hi
    else:
        tr.string = r.string(p + ("string",), t["string"], choices=rig.strings, what="string")
        lo, hi = 0.0, rig.strings[tr.string].travel_mm
    tr.gain = r.number(p + ("gain",), t.get("gain", 1.0))
    tr.mute = r.boolean(p + ("mute",), t.get("mute", False))
    if "generator" in t:
        gp = p + ("generator",)
        gt = r.table(gp, t["generator"])
        if "kind" not in gt:
            raise r.error(gp, "missing required key 'kind'")
        params = {k: _param(r, gp + (k,), v) for k, v in gt.items() if k != "kind"}
        tr.generator = Generator(kind=r.string(gp + ("kind",), gt["kind"]), params=params)
        # Keys on a generated track are an offset layer: they may be negative.
        lo, hi = -(hi - lo), hi - lo
    keys = r.array(p + ("keys",), t.get("keys", []))
    prev = -math.inf
    for j, k in enumerate(keys):
        kp = p + ("keys", j)
        if not isinstance(k, list) or not 2 <= len(k) <= 3:
            raise r.error(kp, f"expected [time, value] or [time, value, easing], got {k!r}")
        kt = r.number(kp, k[0])
        if kt < 0:
            raise r.error(kp, f"keyframe time {kt:g} s is negative")
        if kt <= prev:
            raise r.error(kp, f"keyframe time {kt:g} s is not after the previous key ({prev:g} s); keys must be sorted by time")
        prev = kt
        kv = r.number(kp, k[1])
        if not lo - 1e-9 <= kv <= hi + 1e-9:
            what = f"control {tr.control!r}" if tr.control else f"string {tr.string!r} (travel in mm)"
            raise r.error(kp, f"value {kv:g} is outside the range {lo:g}..{hi:g} of {what}")
        ease = r.string(kp, k[2], choices=EASINGS, what="easing") if len(k) == 3 else "smooth"
        tr.keys.append(Key(kt, kv, ease))  # type: ignore[arg-type]
    return tr


def _param(r: Reader, p: KeyPath, v: Any) -> Any:
    """Generator parameters are plain data: numbers, strings, booleans, arrays, tables."""
    if isinstance(v, (bool, int, str)):
        return v
    if isinstance(v, float):
        return r.number(p, v)
    if isinstance(v, list):
        return [_param(r, p + (i,), x) for i, x in enumerate(v)]
    if isinstance(v, Mapping):
        return {k: _param(r, p + (k,), x) for k, x in v.items()}
    raise r.error(p, f"unsupported value {v!r} (dates and times are not parameters)")


# -- writing ---------------------------------------------------------------------------


def show_to_dict(show: Show) -> dict[str, Any]:
    """The plain data of a show, in file layout (what :func:`tomllib.loads` gives back)."""
    d: dict[str, Any] = {"format": SHOW_FORMAT}
    if show.title:
        d["title"] = show.title
    d["rig"] = show.rig
    d["rate"] = float(show.rate)
    if show.duration is not None:
        d["duration"] = float(show.duration)
    if show.audio is not None:
        d["audio"] = {"path": show.audio}
        if show.audio_sha256:
            d["audio"]["sha256"] = show.audio_sha256
    d["bus"] = {"port": show.bus.port, "baud": int(show.bus.baud), "lead_ms": float(show.bus.lead_ms)}
    if show.channels:
        d["channels"] = {sid: _channel_dict(ch) for sid, ch in show.channels.items()}
    if show.tracks:
        d["tracks"] = [_track_dict(t) for t in show.tracks]
    return d


def _channel_dict(ch: Channel) -> dict[str, Any]:
    default = Channel(string=ch.string, id=ch.id)
    out: dict[str, Any] = {"id": ch.id}
    for key in _CHANNEL_KEYS[1:]:
        v = getattr(ch, key)
        if v is None:
            continue
        if key in ("zero", "direction", "spool_radius_mm", "min", "max") or v != getattr(default, key):
            out[key] = int(v) if key == "direction" else float(v)
    return out


def _track_dict(t: Track) -> dict[str, Any]:
    out: dict[str, Any] = {"name": t.name}
    if t.control is not None:
        out["control"] = t.control
    else:
        out["string"] = t.string
    out["gain"] = float(t.gain)
    out["mute"] = bool(t.mute)
    out["keys"] = [[float(k.t), float(k.v), k.ease] for k in t.keys]
    if t.generator is not None:
        out["generator"] = {"kind": t.generator.kind, **t.generator.params}
    return out


def dumps_show(show: Show) -> str:
    """The canonical text of a show (no comments)."""
    return _emit(show_to_dict(show))


def save_show(show: Show, path: str | os.PathLike[str] | None = None) -> Path:
    """Write ``show`` atomically to ``path`` (default: where it was loaded from).

    If the file already exists and has comments, they are kept: the new content is merged
    into the existing TOML document (tomlkit), and the merge is used only if it parses
    back to exactly the new content.
    """
    target = Path(path) if path is not None else show.path
    if target is None:
        raise ValueError("save_show needs a path for a show that was not loaded from a file")
    data = show_to_dict(show)
    text = _emit(data)
    try:
        old = target.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        old = ""
    if "#" in old:
        merged = _merge_keeping_comments(old, data)
        if merged is not None:
            text = merged
    atomic_write_text(target, text)
    show.path = target
    return target


def _merge_keeping_comments(old: str, data: dict[str, Any]) -> str | None:
    import tomlkit

    try:
        doc = tomlkit.parse(old)
        _merge(doc, data)
        text = tomlkit.dumps(doc)
        if tomllib.loads(text) == data:
            return text
    except Exception:  # noqa: BLE001 - any tomlkit trouble: fall back to the canonical text
        return None
    return None


def _merge(container: Any, new: Mapping[str, Any]) -> None:
    import tomlkit
    from tomlkit.items import AoT, Table

    for k in [k for k in container.keys() if k not in new]:
        del container[k]
    for k, v in new.items():
        if k not in container:
            container[k] = _item(k, v)
            continue
        old = container[k]
        if isinstance(v, Mapping) and isinstance(old, Table):
            _merge(old, v)
        elif isinstance(v, list) and isinstance(old, AoT) and all(isinstance(x, Mapping) for x in v):
            body = old.body
            for i, x in enumerate(v):
                if i < len(body):
                    _merge(body[i], x)
                else:
                    if i and i == len(body):
                        body[-1].add(tomlkit.nl())  # a blank line before the new [[table]]
                    tbl = tomlkit.table()
                    _merge(tbl, x)
                    old.append(tbl)
            while len(old.body) > len(v):
                old.body.pop()
        else:
            plain = old.unwrap() if hasattr(old, "unwrap") else old
            if plain != v or type(plain) is not type(v):
                container[k] = _item(k, v)


def _item(key: str, v: Any) -> Any:
    import tomlkit

    if isinstance(v, list) and v and all(isinstance(x, list) for x in v):
        # Multi-line array, one element per line (keyframes).
        return tomlkit.parse(f"x = {_value(v, multiline=True)}\n")["x"]
    if isinstance(v, Mapping):
        tbl = tomlkit.table()
        for kk, vv in v.items():
            tbl[kk] = _item(kk, vv)
        return tbl
    return tomlkit.item(v)


def _emit(data: Mapping[str, Any]) -> str:
    """Canonical TOML for show data: scalars first, then tables, keyframes one per line.

    (tomli-w would write every number of a nested array on a line of its own; one key per
    line keeps a show readable and its diffs small.)
    """
    lines: list[str] = []
    _emit_table(lines, [], data)
    return "\n".join(lines).rstrip("\n") + "\n"


def _emit_table(lines: list[str], path: list[str], table: Mapping[str, Any]) -> None:
    subs: list[tuple[str, Any]] = []
    for k, v in table.items():
        if isinstance(v, Mapping) and not (path and path[-1] == "generator"):
            subs.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            subs.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v, multiline=k == 'keys')}")
    for k, v in subs:
        sub = path + [k]
        if isinstance(v, list):
            for x in v:
                lines.append("")
                lines.append(f"[[{'.'.join(_key(p) for p in sub)}]]")
                _emit_table(lines, sub, x)
        else:
            # Tables whose only content is sub-tables need no header of their own.
            if any(not isinstance(x, Mapping) for x in v.values()) or not v:
                lines.append("")
                lines.append(f"[{'.'.join(_key(p) for p in sub)}]")
            _emit_table(lines, sub, v)


def _key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return json.dumps(k)


def _value(v: Any, *, multiline: bool = False) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write non-finite number {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        if multiline and v:
            return "[\n" + "".join(f"  {_value(x)},\n" for x in v) + "]"
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    raise TypeError(f"cannot write {type(v).__name__} to a show file")
