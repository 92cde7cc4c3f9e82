"""The one TOML writer: tomlkit, for show files and gesture files.

Two ways to write:

- :func:`dumps` builds a fresh document in the canonical layout (scalars first, then
  tables; keyframe arrays one key per line, ``tomlkit.array().multiline(True)``);
- :func:`update` edits the user's own text so that it holds new data, keeping
  everything else: comments, blank lines, key order, and number style (a value written
  ``2048.0`` stays a float, ``150`` stays an integer while it is a whole number; new
  ``number`` values are floats).

tomlkit parses a 1.4 MB show (one hour, 32 000 keys) in about 3 s, so :func:`update`
works per top-level part of the file: the head (everything before the first
``[[tracks]]``) and one part per track. A track whose data did not change keeps its
text byte for byte and is not parsed by tomlkit; only the head and the changed tracks
are. Each rewritten part is checked to parse back (tomllib) to exactly its new data.
Where the file does not split that way (inline tracks, tables after the tracks), the
whole document is parsed and merged instead.

Rows of keys are tomlkit array items made without tomlkit's general grouping
(:class:`_Row`), ten times faster for the 32 000 rows of a 1-hour show.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import tomlkit
from tomlkit.items import AoT, Array, Float, InlineTable, Integer, Item, String, StringType, Table, Trivia, Whitespace

__all__ = ["dumps", "dumps_parts", "dumps_track", "update", "merge", "value_item", "keys_array", "split_tracks", "NotWritable"]

#: Mappings under these keys are written as inline tables (``openness = { ... }``).
_INLINE_UNDER = ("generator",)


class NotWritable(ValueError):
    """A value that TOML cannot hold (NaN, infinity)."""


def _float(v: float) -> Float:
    if not math.isfinite(v):
        raise NotWritable(f"cannot write non-finite number {v!r}")
    return Float(v, Trivia(), repr(float(v)))


_STRINGS: dict[str, Item] = {}


def _string(s: str) -> Item:
    """Short strings (easings) are shared items: an item's text never changes."""
    hit = _STRINGS.get(s)
    if hit is None:
        hit = tomlkit.item(s)
        if len(_STRINGS) < 64 and len(s) < 16:
            _STRINGS[s] = hit
    return hit


def value_item(v: Any, *, inline: bool = False) -> Item:
    """A tomlkit item for a plain value; lists of lists are one element per line."""
    if isinstance(v, bool):
        return tomlkit.item(v)
    if isinstance(v, float):
        return _float(v)
    if isinstance(v, int):
        return tomlkit.item(v)
    if isinstance(v, str):
        return tomlkit.item(v)
    if isinstance(v, Mapping):
        t = tomlkit.inline_table() if inline else tomlkit.table()
        for k, x in v.items():
            t[k] = value_item(x, inline=True)
        return t
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (list, tuple)) for x in v):
            return keys_array(v)
        return _inline_array(v)
    raise TypeError(f"cannot write {type(v).__name__} to a show file")


def _inline_array(v: Sequence[Any]) -> Array:
    items: list[Item] = []
    for i, x in enumerate(v):
        if i:
            items.append(Whitespace(", "))
        items.append(_string(x) if isinstance(x, str) else value_item(x, inline=True))
    return Array(items, Trivia())


class _Row(Array):
    """One keyframe row ``[t, v, "easing"]`` as a tomlkit array item.

    A 1-hour show has 32 000 of them; tomlkit's general ``Array`` (grouping whitespace
    and commas, a ``Float`` item per number) takes ~25 µs a row, this ~2 µs. Its text is
    what tomlkit writes for the same values (``Float`` renders ``repr``; strings through
    tomlkit's own ``String``); a test compares the two. Rows are only ever written, never
    edited in place: an edit builds a new row.
    """

    def __init__(self, values: list[Any], text: str) -> None:
        Item.__init__(self, Trivia())
        list.__init__(self, values)
        self._index_map = {}
        self._value = []
        self._multiline = False
        self._text = text

    def as_string(self) -> str:
        return self._text

    def unwrap(self) -> list[Any]:
        return list(self)


_TEXTS: dict[str, str] = {}


def _row(r: Sequence[Any]) -> Array:
    parts = []
    for x in r:
        tx = type(x)
        if tx is float:
            if x - x != 0.0:  # NaN or infinity
                raise NotWritable(f"cannot write non-finite number {x!r}")
            parts.append(repr(x))
        elif tx is str:
            text = _TEXTS.get(x)
            if text is None:
                text = _string(x).as_string()
                if len(_TEXTS) < 64:
                    _TEXTS[x] = text
            parts.append(text)
        elif tx is int:
            parts.append(str(x))
        else:
            return _inline_array(r)
    return _Row(list(r), "[" + ", ".join(parts) + "]")


def keys_array(rows: Sequence[Sequence[Any]]) -> Array:
    """A multi-line array with one inline array per line (keyframes)."""
    return Array([_row(r) for r in rows], Trivia(), multiline=True)


def _fill(container: Any, data: Mapping[str, Any], *, parent: str = "") -> None:
    """Add ``data`` to an empty tomlkit container in the canonical layout."""
    for k, v in data.items():
        if isinstance(v, Mapping):
            if parent in _INLINE_UNDER:
                container[k] = value_item(v, inline=True)
                continue
            super_table = bool(v) and all(isinstance(x, Mapping) for x in v.values())
            t = tomlkit.table(is_super_table=super_table or None)
            _fill(t, v, parent=k)
            container.append(k, t)
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            aot = tomlkit.aot()
            for x in v:
                t = tomlkit.table()
                _fill(t, x, parent=k)
                aot.append(t)
            container.append(k, aot)
        else:
            container.append(k, value_item(v))


def _dumps_one(data: Mapping[str, Any]) -> str:
    doc = tomlkit.document()
    _fill(doc, data)
    return tomlkit.dumps(doc)


def dumps_parts(head: Mapping[str, Any], tracks: Sequence[str]) -> str:
    """The head's text followed by the already written ``[[tracks]]`` parts."""
    text = _dumps_one(head) if head else ""
    for part in tracks:
        text += ("\n" if text else "") + part
    return text


def dumps_track(track: Mapping[str, Any], key: str = "tracks") -> str:
    """The text of one ``[[tracks]]`` part (starts with its header, ends with a newline)."""
    return _dumps_one({key: [track]})


def dumps(data: Mapping[str, Any], *, array_key: str = "tracks") -> str:
    """A fresh document for ``data`` in the canonical layout."""
    head = {k: v for k, v in data.items() if k != array_key}
    return dumps_parts(head, [dumps_track(t, array_key) for t in data.get(array_key, [])])


# -- keeping the user's text ---------------------------------------------------------------


def _plain(item: Any) -> Any:
    return item.unwrap() if hasattr(item, "unwrap") else item


def _styled(v: Any, old: Any) -> Item:
    """A new value in the style of the item it replaces: a whole number stays an integer
    where the file had one."""
    if isinstance(old, Integer) and isinstance(v, float) and v.is_integer() and not isinstance(old, bool):
        return tomlkit.item(int(v))
    return value_item(v, inline=isinstance(old, InlineTable))


def merge(container: Any, new: Mapping[str, Any], *, parent: str = "") -> None:
    """Change a parsed tomlkit container in place so that it holds ``new``.

    Items whose value did not change are not touched (their text, comments and number
    style stay); changed values take the style of the item they replace; new keys are
    added in the canonical layout; keys not in ``new`` are removed.
    """
    for k in [k for k in container.keys() if k not in new]:
        del container[k]
    for k, v in new.items():
        if k not in container:
            if isinstance(v, Mapping) and parent not in _INLINE_UNDER:
                t = tomlkit.table()
                _fill(t, v, parent=k)
                container[k] = t
            elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
                tmp = tomlkit.document()
                _fill(tmp, {k: v})
                container[k] = tmp[k]
            else:
                container[k] = value_item(v, inline=parent in _INLINE_UNDER)
            continue
        old = container[k]
        if isinstance(v, Mapping) and isinstance(old, (Table, InlineTable)):
            merge(old, v, parent=k)
        elif isinstance(v, list) and isinstance(old, AoT) and all(isinstance(x, Mapping) for x in v):
            body = old.body
            for i, x in enumerate(v):
                if i < len(body):
                    merge(body[i], x, parent=k)
                else:
                    t = tomlkit.table()
                    _fill(t, x, parent=k)
                    old.append(t)
            while len(old.body) > len(v):
                old.body.pop()
        elif isinstance(v, list) and isinstance(old, Array) and v and all(isinstance(x, list) for x in v):
            if _plain(old) != v:
                container[k] = _merge_rows(old, v)
        else:
            if _plain(old) != v or isinstance(_plain(old), bool) != isinstance(v, bool):
                container[k] = _styled(v, old)


def _merge_rows(old: Array, rows: list[list[Any]]) -> Array:
    """A multi-line array of ``rows`` that reuses the old rows that are unchanged, with
    the comments written after them."""
    groups = getattr(old, "_value", None)  # tomlkit's (indent, value, comma, comment) groups
    if not groups:
        return keys_array(rows)
    olds = [(g.value, g.comment) for g in groups if g.value is not None and _plain(g.value) is not None and not _is_null(g.value)]
    before = [tuple(map(_key_of, _plain(x))) if isinstance(_plain(x), list) else (_plain(x),) for x, _ in olds]
    after = [tuple(map(_key_of, r)) for r in rows]
    sm = difflib.SequenceMatcher(None, before, after, autojunk=False)
    reuse: dict[int, int] = {}
    for a, b, n in sm.get_matching_blocks():
        for j in range(n):
            reuse[b + j] = a + j
    items: list[Item] = []
    for j, r in enumerate(rows):
        i = reuse.get(j)
        if i is None:
            items.append(_row(r))
        else:
            value, comment = olds[i]
            items.append(value)
            if comment is not None:
                items.append(comment)
    return Array(items, old.trivia, multiline=True)


def _key_of(x: Any) -> Any:
    return (type(x) is str, x)


def _is_null(v: Any) -> bool:
    return type(v).__name__ == "Null"


_HEADER = re.compile(r"^\[\[\s*tracks\s*\]\]\s*(#.*)?$")


def split_tracks(text: str, key: str = "tracks") -> tuple[str, list[str]] | None:
    """The head of a file and its ``[[tracks]]`` parts, or None where the file has no
    such top-level parts. Comment lines just above a header belong to its part."""
    header = _HEADER if key == "tracks" else re.compile(r"^\[\[\s*" + re.escape(key) + r"\s*\]\]\s*(#.*)?$")
    lines = text.splitlines(keepends=True)
    starts: list[int] = []
    for n, line in enumerate(lines):
        if header.match(line):
            s = n
            while s > 0 and lines[s - 1].lstrip().startswith("#") and (not starts or s - 1 > starts[-1]):
                s -= 1
            starts.append(s)
    if not starts:
        return None
    # Only tracks (and their sub-tables) may live among the tracks: otherwise the file
    # does not split this way.
    sub = re.compile(r"^\[\s*" + re.escape(key) + r"\s*\.")
    for line in lines[starts[0] :]:
        if line.startswith("[") and not header.match(line) and not sub.match(line):
            return None
    head = "".join(lines[: starts[0]])
    parts = ["".join(lines[a:b]) for a, b in zip(starts, [*starts[1:], len(lines)])]
    return head, parts


def _parse(text: str) -> tomlkit.TOMLDocument | None:
    try:
        return tomlkit.parse(text)
    except Exception:  # noqa: BLE001 - tomlkit's own errors: the caller falls back
        return None


def _update_part(text: str, data: Mapping[str, Any]) -> str | None:
    """``text`` (a complete TOML document) changed to hold ``data``; None if that fails."""
    doc = _parse(text)
    if doc is None:
        return None
    try:
        merge(doc, data)
        out = tomlkit.dumps(doc)
    except NotWritable:
        raise  # nothing may be written
    except Exception:  # noqa: BLE001 - tomlkit could not make this edit: the caller falls back
        return None
    return out if tomllib.loads(out) == data else None


Shape = Callable[[Mapping[str, Any] | None], Mapping[str, Any]]


def update(
    old_text: str, shape: Shape | Mapping[str, Any], *, array_key: str = "tracks", name_key: str = "name",
    old_data: Mapping[str, Any] | None = None,
) -> str:
    """``old_text`` changed to hold new data, keeping comments, layout and number style.

    Parameters
    ----------
    old_text : str
        The file as it is.
    shape : callable or mapping
        The new data, or ``shape(old_data)`` giving it from the file's current data
        (``None`` when that cannot be read), so that the caller can leave out defaults
        the user's file does not spell out.
    old_data : mapping, optional
        What ``tomllib.loads(old_text)`` gives, if the caller has it (it saves parsing
        the file again: a third of a second on a 1-hour show).

    Falls back to a fresh document (:func:`dumps`) only if the old text cannot be kept
    (every rewritten part is checked to parse back to its data).

    Raises
    ------
    ValueError
        The data holds something TOML cannot write (a NaN).
    """
    if callable(shape):
        make = shape
    else:
        fixed = shape

        def make(old: Mapping[str, Any] | None) -> Mapping[str, Any]:
            return fixed

    split = split_tracks(old_text, array_key)
    if split is not None:
        text = _update_split(split, make, array_key, name_key, old_data)
        if text is not None:
            return text
    if old_data is None:
        try:
            old_data = tomllib.loads(old_text)
        except tomllib.TOMLDecodeError:
            old_data = None
    data = make(old_data)
    if old_data is not None:
        text = _update_part(old_text, data)
        if text is not None:
            return text
    return dumps(data, array_key=array_key)


def _update_split(
    split: tuple[str, list[str]], make: Shape, array_key: str, name_key: str, known: Mapping[str, Any] | None
) -> str | None:
    head_text, parts = split
    entries = known.get(array_key) if known is not None else None
    if known is not None and isinstance(entries, list) and len(entries) == len(parts):
        # The file's data is known: each part holds one track (split_tracks checked that
        # nothing else lives among them), in order.
        old_head = {k: v for k, v in known.items() if k != array_key}
        olds = [{array_key: [e]} for e in entries]
    else:
        try:
            old_head = tomllib.loads(head_text)
            olds = [tomllib.loads(p) for p in parts]
        except tomllib.TOMLDecodeError:
            return None
    by_name: dict[Any, int] = {}
    for i, o in enumerate(olds):
        entries = o.get(array_key)
        if set(o) != {array_key} or not isinstance(entries, list) or len(entries) != 1:
            return None  # something else lives among the tracks: merge the whole document
        name = entries[0].get(name_key)
        if name in by_name:
            return None
        by_name[name] = i
    if array_key in old_head:
        return None
    data = make({**old_head, array_key: [o[array_key][0] for o in olds]})
    head_data = {k: v for k, v in data.items() if k != array_key}
    head: str | None = head_text
    if old_head != head_data:
        head = _update_part(head_text, head_data) if head_text.strip() else _dumps_one(head_data)
    if head is None:
        return None
    # (text, index of the old part it is, unchanged; None when new or rewritten)
    out_parts: list[tuple[str, int | None]] = []
    for x in data.get(array_key, []):
        at = by_name.get(x.get(name_key)) if isinstance(x, Mapping) else None
        part: str | None
        if at is not None and olds[at][array_key][0] == x:
            out_parts.append((parts[at], at))
            continue
        if at is not None:
            if "#" not in parts[at] and parts[at].rstrip("\n") == dumps_track(olds[at][array_key][0], array_key).rstrip("\n"):
                # Our own layout and no comments: nothing to keep but the layout, which a
                # fresh part has too (and it is much faster than parsing with tomlkit).
                part = dumps_track(x, array_key) + parts[at][len(parts[at].rstrip("\n")) + 1 :]
            else:
                part = _update_part(parts[at], {array_key: [x]})
            if part is None:
                return None
        else:
            part = dumps_track(x, array_key)
        out_parts.append((part, None))
    if head is head_text and [i for _, i in out_parts] == list(range(len(parts))):
        return head_text + "".join(parts)  # nothing changed: the very same text
    text = head
    prev: int | None = -1 if head is head_text else None
    for piece, j in out_parts:
        # Parts that followed each other in the old file stay as they were; elsewhere a
        # blank line separates them.
        if text and not (j is not None and prev is not None and j == prev + 1):
            text = text.rstrip("\n") + "\n\n"
        text += piece
        prev = j
    return text.rstrip("\n") + "\n" if text else text
