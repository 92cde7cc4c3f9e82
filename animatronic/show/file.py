"""Reading and writing ``*.show`` files (TOML, ``format = "animatronic-show/1"``).

Loading validates everything against the schema (:mod:`animatronic.show.schema`, the
model's field metadata; generator parameters from :mod:`animatronic.show.generators`)
and the rig, and raises :class:`UserError` naming the file, line and key path; it never
runs code from the file. Writing goes through tomlkit only (:mod:`animatronic.show.writer`):
saving over an existing file keeps its comments, layout and number style, and is atomic.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from animatronic.errors import UserError
from animatronic.fileio import atomic_write_text, read_user_text
from animatronic.limits import MAX_DURATION_S, MAX_KEYS, MAX_TRACKS
from animatronic.rig import Rig, load_rig
from animatronic.show import writer
from animatronic.show.generators import check_params, plain_params
from animatronic.show.model import EASINGS, Bus, Channel, Easing, Generator, Handles, Key, Show, Track, is_easing
from animatronic.show.schema import FieldSpec, dump_fields, key_range, read_fields
from animatronic.validate import KeyPath, Reader, format_path, parse_toml

__all__ = [
    "SHOW_FORMAT", "load_show", "loads_show", "save_show", "dumps_show", "show_to_dict", "show_from_dict",
    "track_to_dict", "TrackTextCache", "located_error", "updated_text", "generator_params",
]

SHOW_FORMAT = "animatronic-show/1"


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
    show.source = (text, data)
    return show, rig


def show_from_dict(
    data: Mapping[str, Any], *, file: str | os.PathLike[str] = "<show>", text: str = "", rig: Rig | None = None
) -> tuple[Show, Rig]:
    """Validate parsed TOML data and build a :class:`Show` (and load its rig)."""
    r = Reader(data, file=file, text=text)
    if "format" not in data:
        raise UserError(f'missing format version; the first line should be format = "{SHOW_FORMAT}"', file=file, line=1)
    fmt = data["format"]
    if fmt != SHOW_FORMAT:
        if isinstance(fmt, str) and fmt.startswith("animatronic-show/"):
            raise r.error(("format",), f"unsupported show format {fmt!r}; this version reads {SHOW_FORMAT!r}")
        raise r.error(("format",), f"expected {SHOW_FORMAT!r}, got {fmt!r}")
    show = Show(**read_fields(r, (), data, Show, extra=("format",)))
    if "bus" in data:
        show.bus = Bus(**read_fields(r, ("bus",), r.table(("bus",), data["bus"]), Bus))
        from animatronic.limits import SERVO_BAUDS

        if show.bus.baud not in SERVO_BAUDS:
            raise r.error(("bus", "baud"), f"servos cannot run at {show.bus.baud} baud; "
                          f"choose one of {', '.join(map(str, SERVO_BAUDS))}")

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

    folder = None if str(file).startswith("<") else Path(file).parent
    names: set[str] = set()
    tracks = r.array(("tracks",), data.get("tracks", []))
    if len(tracks) > MAX_TRACKS:
        raise r.error(("tracks",), f"{len(tracks)} tracks; a show has at most {MAX_TRACKS}")
    for i, raw in enumerate(tracks):
        tr = _track(r, ("tracks", i), raw, rig, folder)
        if tr.name in names:
            raise r.error(("tracks", i, "name"), f"track name {tr.name!r} is used twice")
        names.add(tr.name)
        show.tracks.append(tr)
    return show, rig


def _channel(r: Reader, p: KeyPath, sid: str, raw: Any) -> Channel:
    ch = Channel(string=sid, **read_fields(r, p, r.table(p, raw), Channel))
    if not ch.min < ch.max:
        raise r.error(p + ("min",), f"min {ch.min:g} must be below max {ch.max:g}")
    if not ch.min <= ch.zero <= ch.max:
        raise r.error(p + ("zero",), f"zero {ch.zero:g} is outside min..max ({ch.min:g}..{ch.max:g})")
    if not ch.min_us < ch.max_us:
        raise r.error(p + ("min_us",), f"min_us {ch.min_us:g} must be below max_us {ch.max_us:g}")
    return ch


def _track(r: Reader, p: KeyPath, raw: Any, rig: Rig, folder: Path | None) -> Track:
    t = r.table(p, raw)
    tr = Track(**read_fields(r, p, t, Track, rig=rig))
    if not tr.name.strip():
        raise r.error(p + ("name",), "track name is empty")
    if (tr.control is None) == (tr.string is None):
        raise r.error(p, f"track {tr.name!r} needs exactly one of 'control' or 'string'")
    if "generator" in t:
        tr.generator = _generator(r, p + ("generator",), t["generator"], folder)
    tr.keys = _keys(r, p + ("keys",), t.get("keys", []), tr, rig)
    return tr


def _generator(r: Reader, gp: KeyPath, raw: Any, folder: Path | None) -> Generator:
    gt = r.table(gp, raw)
    if "kind" not in gt:
        raise r.error(gp, "missing required key 'kind'")
    params = {k: v for k, v in gt.items() if k != "kind"}
    check_params(gt["kind"], params, fail=lambda sub, msg: r.error(gp + sub, msg), folder=folder)
    return Generator(kind=gt["kind"], params=plain_params(gt["kind"], params))


def _keys(r: Reader, p: KeyPath, raw: Any, tr: Track, rig: Rig) -> list[Key]:
    lo, hi = key_range(tr, rig)
    out: list[Key] = []
    prev = -math.inf
    keys = r.array(p, raw)
    if len(keys) > MAX_KEYS:
        raise r.error(p, f"{len(keys)} keyframes; a track has at most {MAX_KEYS}")
    for j, k in enumerate(keys):
        kp = p + (j,)
        if not isinstance(k, list) or not 2 <= len(k) <= 4:
            raise r.error(kp, f"expected [time, value] or [time, value, easing] or [time, value, \"bezier\", [x1, y1, x2, y2]], got {k!r}")
        kt = r.number(kp, k[0], hi=MAX_DURATION_S)
        if kt < 0:
            raise r.error(kp, f"keyframe time {kt:g} s is negative")
        if kt <= prev:
            raise r.error(kp, f"keyframe time {kt:g} s is not after the previous key ({prev:g} s); keys must be sorted by time")
        prev = kt
        kv = r.number(kp, k[1])
        if not lo - 1e-9 <= kv <= hi + 1e-9:
            what = f"control {tr.control!r}" if tr.control else f"string {tr.string!r} (travel in mm)"
            raise r.error(kp, f"value {kv:g} is outside the range {lo:g}..{hi:g} of {what}")
        ease, handles = read_easing(r, kp, k)
        out.append(Key(kt, kv, ease, handles))
    for j, (a, b) in enumerate(zip(out[:-1], out[1:])):
        if a.handles is None:
            continue
        # The curve stays inside its control points: keep those inside the range.
        for name, y in (("y1", a.handles[1]), ("y2", a.handles[3])):
            cv = a.v + y * (b.v - a.v)
            if not lo - 1e-9 <= cv <= hi + 1e-9:
                raise r.error(p + (j,), f"bezier handle {name} = {y:g} takes the curve to {cv:g}, outside the range {lo:g}..{hi:g}")
    return out


def generator_params(show: Show, index: int) -> dict[str, Any]:
    """The checked parameters of track ``index``'s generator, defaults filled in.

    The loader checked the file already; this checks again for a show changed in memory
    (``regen --set``, the editor).

    Raises
    ------
    UserError
        Unknown kind or parameter, wrong type, out of range, naming the show file, the
        line and ``tracks[i].generator.<param>``.
    """
    gen = show.tracks[index].generator
    if gen is None:
        raise ValueError(f"track {show.tracks[index].name!r} has no generator")
    base: KeyPath = ("tracks", index, "generator")
    return check_params(gen.kind, gen.params, fail=lambda sub, msg: located_error(show, base + sub, msg), folder=show.folder)


def read_easing(r: Reader, kp: KeyPath, row: list[Any]) -> tuple[Easing, Handles | None]:
    """The easing (``"smooth"`` when left out) and the bezier handles of a key row
    ``[t, v]``, ``[t, v, easing]`` or ``[t, v, "bezier", [x1, y1, x2, y2]]``."""
    ease = r.string(kp, row[2], choices=EASINGS, what="easing") if len(row) >= 3 else "smooth"
    assert is_easing(ease)  # r.string checked it against the choices
    return ease, read_handles(r, kp, row[3] if len(row) == 4 else None, ease)


def read_handles(r: Reader, kp: KeyPath, raw: Any, ease: str) -> Handles | None:
    """``[x1, y1, x2, y2]`` of a bezier key (0 ≤ x ≤ 1), and only of a bezier key."""
    if ease != "bezier":
        if raw is not None:
            raise r.error(kp, f"handles are for the bezier easing only (this key's easing is {ease!r})")
        return None
    if not isinstance(raw, list) or len(raw) != 4:
        raise r.error(kp, f"a bezier key needs its handles: [time, value, \"bezier\", [x1, y1, x2, y2]], got {raw!r}")
    x1, y1, x2, y2 = (r.number(kp, x) for x in raw)
    for name, x in (("x1", x1), ("x2", x2)):
        if not 0.0 <= x <= 1.0:
            raise r.error(kp, f"bezier handle {name} = {x:g} must be within 0..1 (a fraction of the segment's duration)")
    return (x1, y1, x2, y2)


def located_error(show: Show, path: KeyPath, message: str) -> UserError:
    """A UserError about a loaded show, naming its file, the key path and (found by
    reading the file again) the line; for problems found after loading (at render)."""
    line = None
    if show.path is not None:
        try:
            text = read_user_text(show.path, what="show file")
            line = Reader(parse_toml(text, file=show.path), file=show.path, text=text).line_of(path)
        except (OSError, ValueError, UserError):
            line = None
    return UserError(message, file=show.path, where=format_path(path), line=line)


# -- writing ---------------------------------------------------------------------------


def _structure(fs: FieldSpec, v: Any, like: Any) -> Any:
    """File data of the structural fields (see :func:`~animatronic.show.schema.dump_fields`);
    ``like`` is the field's data in the file being edited (or None)."""
    if fs.kind == "table":
        return dump_fields(v, like=like if isinstance(like, Mapping) else None)
    if fs.kind == "tables":
        old = like if isinstance(like, Mapping) else {}
        return {sid: dump_fields(ch, like=_mapping(old.get(sid))) for sid, ch in v.items()} if v or old else None
    if fs.kind == "array":
        old_tracks = {t.get("name"): t for t in like if isinstance(t, Mapping)} if isinstance(like, list) else {}
        return [track_to_dict(t, like=_mapping(old_tracks.get(t.name))) for t in v] if v else None
    if fs.kind == "keys":
        return _keys_data(v, like)
    if fs.kind == "generator":
        return None if v is None else {"kind": v.kind, **plain_params(v.kind, v.params)}
    raise ValueError(f"no writer for {fs.kind}")


def _keys_data(keys: list[Key], like: Any) -> list[list[Any]]:
    """``[t, v, easing]`` per key; where the file writes ``[t, v]`` for the default
    easing (smooth), such keys keep that short form."""
    out: list[list[Any]] = [[float(k.t), float(k.v), k.ease] + ([[float(h) for h in k.handles]] if k.handles else [])
                            for k in keys]
    if not isinstance(like, list) or not like:
        return out
    short = {float(x[0]) for x in like if isinstance(x, list) and len(x) == 2 and isinstance(x[0], (int, float))}
    all_short = len(short) == len(like)
    for row in out:
        if row[2] == "smooth" and (all_short or row[0] in short):
            del row[2]
    return out


def _mapping(v: Any) -> Mapping[str, Any] | None:
    return v if isinstance(v, Mapping) else None


def track_to_dict(track: Track, *, like: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The plain data of one track, in file layout (``like``: see :func:`show_to_dict`)."""
    return dump_fields(track, structure=_structure, like=like)


def show_to_dict(show: Show, *, like: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The plain data of a show, in file layout (what :func:`tomllib.loads` gives back).

    With ``like`` (the data of the file being edited) keys that file has are kept and
    default values it leaves out stay out; tracks are matched by name, channels by
    string.
    """
    return {"format": SHOW_FORMAT, **dump_fields(show, structure=_structure, like=like)}


class TrackTextCache:
    """The text of each track, kept per track object.

    Edits replace the tracks they change (never mutate them; see
    :mod:`animatronic.tui.edits`), so a track object's text never goes stale: after an
    edit only the edited track is written out again. On a 1-hour show that is the
    difference between most of a second and a few ms per write.
    """

    def __init__(self) -> None:
        self._texts: dict[int, tuple[Track, str]] = {}

    def text(self, track: Track) -> str:
        hit = self._texts.get(id(track))
        if hit is not None and hit[0] is track:
            return hit[1]
        text = writer.dumps_track(track_to_dict(track))
        self._texts[id(track)] = (track, text)
        return text

    def dumps(self, show: Show) -> str:
        """Same text as :func:`dumps_show`, the tracks from the cache."""
        texts = [self.text(t) for t in show.tracks]
        live = {id(t) for t in show.tracks}
        if len(self._texts) > 2 * len(live) + 16:
            self._texts = {k: v for k, v in self._texts.items() if k in live}
        return writer.dumps_parts(show_to_dict(replace(show, tracks=[])), texts)


def dumps_show(show: Show) -> str:
    """The canonical text of a show (no comments)."""
    return writer.dumps_parts(show_to_dict(replace(show, tracks=[])), [writer.dumps_track(track_to_dict(t)) for t in show.tracks])


def updated_text(show: Show, old_text: str) -> str:
    """``old_text`` (a show file's text) changed to hold ``show``, keeping its comments,
    layout and number style; only what changed is rewritten."""
    return _updated(show, old_text)[0]


def _updated(show: Show, old_text: str) -> tuple[str, dict[str, Any]]:
    """The new text and its data (what tomllib gives back for it)."""
    if not old_text.strip():
        return dumps_show(show), show_to_dict(show)
    made: list[dict[str, Any]] = []

    def shape(old: Mapping[str, Any] | None) -> dict[str, Any]:
        made.append(show_to_dict(show, like=old))
        return made[-1]

    known = show.source[1] if show.source is not None and show.source[0] == old_text else None
    text = writer.update(old_text, shape, old_data=known)
    return text, made[-1]


def save_show(show: Show, path: str | os.PathLike[str] | None = None) -> Path:
    """Write ``show`` atomically to ``path`` (default: where it was loaded from).

    Over an existing show file the user's text is kept: comments, blank lines, the order
    of keys and the number style (see :func:`animatronic.show.writer.update`); only what
    changed is rewritten.

    Raises
    ------
    ValueError
        A value TOML cannot hold (a NaN); the file is left as it was.
    """
    target = Path(path) if path is not None else show.path
    if target is None:
        raise ValueError("save_show needs a path for a show that was not loaded from a file")
    try:
        old = read_user_text(target, what="show file")
    except UserError:
        old = ""  # none yet (or not a file we can read): a fresh text
    text, data = _updated(show, old)
    atomic_write_text(target, text)
    show.path = target
    show.source = (text, data)
    return target
