"""Reading untrusted TOML data with clear messages.

A :class:`Reader` wraps one parsed TOML document and the file it came from. Its getters
check types and ranges and raise :class:`~animatronic.errors.UserError` naming the file,
the line (found by a light scan of the text) and the key path such as
``tracks[2].keys[5]``. Unknown keys are errors with a "did you mean" hint, so a typo never
silently drops the user's setting.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from animatronic.errors import UserError

__all__ = ["Reader", "parse_toml", "KeyPath"]

KeyPath = tuple[str | int, ...]

_MISSING = object()


def format_path(path: KeyPath) -> str:
    """``("tracks", 2, "keys", 5)`` → ``"tracks[2].keys[5]"``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + part
    return out or "(top level)"


def parse_toml(text: str, *, file: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse TOML text; a syntax error becomes a :class:`UserError` with its line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line = int(m.group(1)) if m else None
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg)
        raise UserError(f"not valid TOML: {msg}", file=file, line=line) from None


class Reader:
    """Typed, path-aware access to a parsed TOML document.

    Parameters
    ----------
    data : dict
        The parsed document (from :func:`tomllib.loads`).
    file : str or Path
        File name for messages.
    text : str, optional
        The document's text, used to find line numbers for key paths.
    """

    def __init__(self, data: Mapping[str, Any], *, file: str | os.PathLike[str], text: str = "") -> None:
        self.data = data
        self.file = str(file)
        self._lines = text.splitlines()

    # -- errors -----------------------------------------------------------------------

    def error(self, path: KeyPath, message: str) -> UserError:
        """Build a :class:`UserError` for ``path`` (not raised, so callers can ``raise``)."""
        return UserError(message, file=self.file, where=format_path(path), line=self.line_of(path))

    def line_of(self, path: KeyPath) -> int | None:
        """Best-effort 1-based line of a key path, by scanning table headers and keys."""
        if not self._lines:
            return None
        lines = self._lines
        start, end = 0, len(lines)
        table: list[str] = []
        found: int | None = None
        i = 0
        parts = list(path)
        while i < len(parts):
            part = parts[i]
            if isinstance(part, int):
                i += 1
                continue
            nxt = parts[i + 1] if i + 1 < len(parts) else None
            table_name = ".".join(table + [part])
            if isinstance(nxt, int):
                # Array of tables ``[[name]]`` or an inline array ``name = [``.
                hdr = re.compile(r"^\s*\[\[\s*" + re.escape(table_name) + r"\s*\]\]")
                hits = [n for n in range(start, end) if hdr.match(lines[n])]
                if hits:
                    if nxt < len(hits):
                        start = hits[nxt]
                        found = start + 1
                        later = [n for n in range(start + 1, end) if re.match(r"^\s*\[\[\s*" + re.escape(table_name) + r"\s*\]\]", lines[n])]
                        end = later[0] if later else end
                    table = table + [part]
                    i += 2
                    continue
                key = self._find_key(part, start, end)
                if key is None:
                    return found
                found = key + 1
                # Elements of a multi-line array: one element per line is our format.
                elem = 0
                for n in range(key + 1, end):
                    s = lines[n].strip()
                    if s.startswith("]"):
                        break
                    if s and not s.startswith("#"):
                        if elem == nxt:
                            found = n + 1
                            break
                        elem += 1
                return found
            hdr = re.compile(r"^\s*\[\s*" + re.escape(table_name) + r"\s*\]")
            hits = [n for n in range(start, end) if hdr.match(lines[n])]
            if hits:
                start = hits[0]
                found = start + 1
                later = [n for n in range(start + 1, len(lines)) if re.match(r"^\s*\[", lines[n])]
                end = min(end, later[0]) if later else end
                table = table + [part]
            elif any(re.match(r"^\s*\[+\s*" + re.escape(table_name) + r"\.", lines[n]) for n in range(start, end)):
                # Only dotted sub-table headers (``[channels.a]``): descend without a line.
                table = table + [part]
            else:
                key = self._find_key(part, start, end)
                if key is None:
                    return found
                found = key + 1
                start = key
            i += 1
        return found

    def _find_key(self, key: str, start: int, end: int) -> int | None:
        pat = re.compile(r"^\s*(" + re.escape(key) + r'|"' + re.escape(key) + r'")\s*=')
        for n in range(start, end):
            if pat.match(self._lines[n]):
                return n
            if n > start and re.match(r"^\s*\[", self._lines[n]):
                break
        return None

    # -- getters ------------------------------------------------------------------------

    def table(self, path: KeyPath, value: Any = _MISSING) -> Mapping[str, Any]:
        v = self._resolve(path) if value is _MISSING else value
        if not isinstance(v, Mapping):
            raise self.error(path, f"expected a table, got {_typename(v)}")
        return v

    def check_keys(
        self, path: KeyPath, table: Mapping[str, Any], allowed: Iterable[str], *, required: Iterable[str] = ()
    ) -> None:
        """Reject unknown keys (with a suggestion) and report missing required ones."""
        allowed = list(allowed)
        for key in table:
            if key not in allowed:
                hint = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
                msg = f"unknown key {key!r}"
                msg += f"; did you mean {hint[0]!r}?" if hint else f"; expected one of: {', '.join(allowed)}"
                raise self.error(path + (key,), msg)
        for key in required:
            if key not in table:
                raise self.error(path, f"missing required key {key!r}")

    def _resolve(self, path: KeyPath) -> Any:
        v: Any = self.data
        for part in path:
            v = v[part]
        return v

    def number(
        self,
        path: KeyPath,
        value: Any,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        integer: bool = False,
    ) -> float:
        """A finite number (int or float; bools are refused) within [lo, hi]."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            want = "an integer" if integer else "a number"
            raise self.error(path, f"expected {want}, got {_typename(value)} {_show(value)}")
        if integer and not isinstance(value, int):
            if not float(value).is_integer():
                raise self.error(path, f"expected an integer, got {value!r}")
        if not math.isfinite(value):
            raise self.error(path, f"expected a finite number, got {value!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise self.error(path, f"{value!r} is {'not above' if lo_open else 'below'} the minimum {lo:g}")
        if hi is not None and value > hi:
            raise self.error(path, f"{value!r} is above the maximum {hi:g}")
        return int(value) if integer else float(value)

    def string(self, path: KeyPath, value: Any, *, choices: Iterable[str] | None = None, what: str = "value") -> str:
        if not isinstance(value, str):
            raise self.error(path, f"expected a string, got {_typename(value)} {_show(value)}")
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                hint = difflib.get_close_matches(value, choices, n=1, cutoff=0.5)
                msg = f"unknown {what} {value!r}"
                msg += f"; did you mean {hint[0]!r}?" if hint else f"; expected one of: {', '.join(choices)}"
                raise self.error(path, msg)
        return value

    def boolean(self, path: KeyPath, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.error(path, f"expected true or false, got {_typename(value)} {_show(value)}")
        return value

    def array(self, path: KeyPath, value: Any) -> list[Any]:
        if not isinstance(value, list):
            raise self.error(path, f"expected an array, got {_typename(value)} {_show(value)}")
        return value


#: TOML's types as messages name them (bool before int: a bool is an int in Python).
_TYPENAMES: tuple[tuple[type, str], ...] = (
    (bool, "a boolean"), (int, "an integer"), (float, "a number"), (str, "a string"), (list, "an array"), (Mapping, "a table"),
)


def _typename(v: Any) -> str:
    return next((name for t, name in _TYPENAMES if isinstance(v, t)), type(v).__name__)


def _show(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."
