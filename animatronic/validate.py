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
    """Parse TOML text; a syntax error becomes a :class:`UserError` with its line.

    The document is then checked against the limits of :mod:`animatronic.limits`
    (nesting depth, integer size, magnitude of numbers, length of strings), so nothing
    past them reaches the code that reads the values.
    """
    from animatronic.limits import MAX_NESTING

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line = int(m.group(1)) if m else None
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg)
        if "end of document" in msg or (line is not None and _at_end(text, line, m)):
            msg = msg.replace(" (at end of document)", " at the end of the file")
            msg += _unclosed(text)
            line = line or text.count("\n") + (not text.endswith("\n"))
        raise UserError(f"not valid TOML: {msg}", file=file, line=line) from None
    except RecursionError:
        line = _first_line(text, re.compile(r"[\[{]\s*[\[{]\s*[\[{]"))
        raise UserError(f"arrays or tables nested too deeply (the limit is {MAX_NESTING} levels)", file=file, line=line) from None
    except ValueError as exc:
        # Python refuses integers of more than 4300 digits (int_max_str_digits).
        m = re.search(r"(\d+) digits", str(exc))
        line = _first_line(text, re.compile(r"\d{100,}"))
        what = f"a number of {m.group(1)} digits" if m else "a number"
        raise UserError(f"{what} is too long (the limit is {_limit_digits()} digits)", file=file, line=line) from None
    check_limits(Reader(data, file=file, text=text), data)
    return data


def _limit_digits() -> int:
    from animatronic.limits import MAX_INT_DIGITS

    return MAX_INT_DIGITS


def _first_line(text: str, pattern: re.Pattern[str]) -> int | None:
    m = pattern.search(text)
    return text.count("\n", 0, m.start()) + 1 if m else None


def _at_end(text: str, line: int, m: re.Match[str] | None) -> bool:
    """The parser's error is at the end of the text (nothing but blanks after it)."""
    lines = text.splitlines()
    return line >= len(lines) or not "".join(lines[line:]).strip()


def _unclosed(text: str) -> str:
    """Say which array or inline table is still open at the end of ``text``."""
    stack: list[tuple[str, int]] = []
    quote: str | None = None
    line = 1
    i = 0
    n = len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            if quote in ('"', "'"):
                quote = None
        elif quote is not None:
            if quote in ('"""', "'''") and text.startswith(quote, i):
                quote = None
                i += 3
                continue
            if c == "\\" and quote.startswith('"'):
                i += 2
                continue
            if len(quote) == 1 and c == quote:
                quote = None
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif text.startswith('"""', i) or text.startswith("'''", i):
            quote = text[i:i + 3]
            i += 3
            continue
        elif c in "\"'":
            quote = c
        elif c in "[{":
            # A table header [x] / [[x]] at the start of a line closes on its own line.
            stack.append((c, line))
        elif c in "]}" and stack:
            stack.pop()
        i += 1
    if quote is not None and len(quote) == 3:
        return f"; the multi-line string opened at line {_line_of_last(text, quote)} is never closed"
    if stack:
        c, at = stack[-1]
        return f"; the {'array' if c == '[' else 'inline table'} opened at line {at} is never closed"
    return ""


def _line_of_last(text: str, quote: str) -> int:
    return text.count("\n", 0, text.rfind(quote)) + 1


def check_limits(r: "Reader", data: Mapping[str, Any]) -> None:
    """Refuse values past :mod:`animatronic.limits`: nesting deeper than ``MAX_NESTING``,
    numbers larger than ``MAX_NUMBER`` (or with more than ``MAX_INT_DIGITS`` digits),
    strings longer than ``MAX_STRING_CHARS``. Iterative, so depth cannot overflow it."""
    from animatronic.limits import MAX_NESTING, MAX_NUMBER, MAX_STRING_CHARS

    # Only containers carry their key path; a leaf's path is made when it fails.
    todo: list[tuple[KeyPath, Any]] = [((), data)]
    while todo:
        path, v = todo.pop()
        if len(path) > MAX_NESTING:
            raise r.error(path, f"nested too deeply (the limit is {MAX_NESTING} levels)")
        items = v.items() if isinstance(v, Mapping) else enumerate(v)
        for k, x in items:
            t = type(x)
            if t is float:
                if abs(x) > MAX_NUMBER and math.isfinite(x):
                    raise r.error(path + (k,), f"number {x!r} is larger than the limit {MAX_NUMBER:g}")
            elif t is int:
                if abs(x) > MAX_NUMBER:
                    raise r.error(path + (k,), f"number {_short_int(x)} is larger than the limit {MAX_NUMBER:g}")
            elif t is str:
                if len(x) > MAX_STRING_CHARS:
                    raise r.error(path + (k,), f"string of {len(x)} characters is longer than the limit of {MAX_STRING_CHARS}")
            elif isinstance(x, (Mapping, list)):
                todo.append((path + (k,), x))
            if type(k) is str and len(k) > MAX_STRING_CHARS:
                raise r.error(path, f"a key of {len(k)} characters is longer than the limit of {MAX_STRING_CHARS}")


def _short_int(v: int) -> str:
    s = str(v)
    return s if len(s) <= 20 else f"{s[:8]}…({len(s)} digits)"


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
