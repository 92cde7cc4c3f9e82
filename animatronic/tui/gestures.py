"""Gestures: named bits of motion inserted at the playhead as keyframes.

A gesture moves one or more targets (rig controls such as ``nod``, or raw strings written
``"string e"``) with keyframes whose times are relative to the insertion point and whose
values are offsets on the curve already there (they start and end at 0, so the motion
joins smoothly). The paper's head does six built-in ones — nod (yes), shake (no), tilt
(confusion), glare (anger, the brow), talk and breathe. Users save their own from a time
span of a show into ``*.gesture`` files (TOML) and reuse them across shows.

User gestures live in ``$ANIMATRONIC_GESTURES`` if set, else
``$XDG_CONFIG_HOME/animatronic/gestures`` (``~/.config/animatronic/gestures``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from animatronic.curves import sample_keys
from animatronic.errors import UserError
from animatronic.fileio import atomic_write_text, read_user_text
from animatronic.rig import Rig
from animatronic.show.file import read_easing
from animatronic.show.model import EASINGS, Easing, Handles, Key, Show
from animatronic.tui.edits import span_base
from animatronic.validate import Reader, parse_toml

__all__ = [
    "GESTURE_FORMAT",
    "Gesture",
    "builtin_gestures",
    "gesture_dir",
    "load_gesture",
    "load_user_gestures",
    "save_gesture",
    "gesture_library",
    "capture_gesture",
    "CLIPBOARD",
    "save_clipboard",
    "load_clipboard",
]

GESTURE_FORMAT = "animatronic-gesture/1"


@dataclass
class Gesture:
    """A named motion.

    Attributes
    ----------
    name : str
    parts : dict of str to list of Key
        Per target (``"nod"``, ``"string e"``): keys with times from 0 (s, relative to the
        insertion point) and values that are offsets on the existing curve (from the
        straight line between its values at the gesture's start and end).
    description : str
    builtin : bool
    path : Path or None
        The gesture file it came from.
    """

    name: str
    parts: dict[str, list[Key]]
    description: str = ""
    builtin: bool = False
    path: Path | None = field(default=None, compare=False)
    #: Values are the keys' own values, not offsets on the curve (the clipboard).
    absolute: bool = False

    @property
    def duration(self) -> float:
        return max((ks[-1].t for ks in self.parts.values() if ks), default=0.0)

    def usable(self, rig: Rig) -> bool:
        """True when the rig has every control and string the gesture moves."""
        for target in self.parts:
            if target.startswith("string "):
                if target[7:] not in rig.strings:
                    return False
            elif target not in rig.controls:
                return False
        return True


def _keys(rows: Sequence[tuple[float, float]], ease: Easing = "smooth") -> list[Key]:
    return [Key(t, v, ease) for t, v in rows]


def builtin_gestures() -> list[Gesture]:
    """The head's built-in gestures (control names of the built-in ``head`` rig)."""
    return [
        Gesture("nod", {"nod": _keys([(0, 0), (0.25, 0.5), (0.5, -0.15), (0.75, 0.4), (1.0, 0)])},
                "yes: the head dips forward twice", builtin=True),
        Gesture("shake", {"turn": _keys([(0, 0), (0.25, -0.45), (0.55, 0.45), (0.85, -0.35), (1.1, 0.25), (1.4, 0)])},
                "no: turn left and right", builtin=True),
        Gesture("tilt", {"tilt": _keys([(0, 0), (0.4, 0.5), (1.4, 0.5), (1.9, 0)])},
                "confusion: the head leans to one side and comes back", builtin=True),
        Gesture("glare", {"brow": _keys([(0, 0), (0.3, 0.9), (1.5, 0.9), (2.0, 0)]),
                          "nod": _keys([(0, 0), (0.3, 0.15), (1.5, 0.15), (2.0, 0)])},
                "anger: the forehead contracts and the head lowers a little", builtin=True),
        Gesture("talk", {"jaw": _keys([(0, 0), (0.1, 0.7), (0.2, 0.15), (0.32, 0.6), (0.44, 0.1), (0.58, 0.8),
                                       (0.7, 0.2), (0.84, 0.5), (0.96, 0.1), (1.2, 0)])},
                "five syllables of jaw motion", builtin=True),
        Gesture("breathe", {"breath": _keys([(0, 0), (1.6, 0.6), (4.0, 0)])},
                "one slow breath", builtin=True),
    ]


def gesture_dir() -> Path:
    """Folder of the user's gesture files (it may not exist yet)."""
    env = os.environ.get("ANIMATRONIC_GESTURES")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "animatronic" / "gestures"


def load_gesture(path: str | os.PathLike[str]) -> Gesture:
    """Read and validate a ``*.gesture`` file.

    Raises
    ------
    UserError
        Unreadable file or invalid content, naming the file, line and key.
    """
    p = Path(path)
    text = read_user_text(p, what="gesture file")  # regular files only, one-line errors
    data = parse_toml(text, file=p)
    r = Reader(data, file=p, text=text)
    r.check_keys((), data, ["format", "name", "description", "values", "parts"], required=["format", "name", "parts"])
    values = r.string(("values",), data.get("values", "offsets"), choices=("offsets", "absolute"), what="values")
    if data["format"] != GESTURE_FORMAT:
        raise r.error(("format",), f"expected {GESTURE_FORMAT!r}, got {data['format']!r}")
    name = r.string(("name",), data["name"]).strip()
    if not name:
        raise r.error(("name",), "gesture name is empty")
    parts: dict[str, list[Key]] = {}
    for target, raw in r.table(("parts",), data["parts"]).items():
        kp = ("parts", target)
        prev = -1.0
        keys = []
        for j, k in enumerate(r.array(kp, raw)):
            if not isinstance(k, list) or not 2 <= len(k) <= 4:
                raise r.error(kp + (j,), f"expected [time, value] or [time, value, easing], got {k!r}")
            t = r.number(kp + (j,), k[0], lo=0)
            if t <= prev:
                raise r.error(kp + (j,), f"time {t:g} s is not after the previous key")
            prev = t
            v = r.number(kp + (j,), k[1])
            keys.append(Key(t, v, *read_easing(r, kp + (j,), k)))
        if not keys:
            raise r.error(kp, "a part needs at least one key")
        parts[target] = keys
    if not parts:
        raise r.error(("parts",), "a gesture needs at least one part")
    return Gesture(name, parts, r.string(("description",), data.get("description", "")), path=p, absolute=values == "absolute")


def load_user_gestures(folder: Path | None = None) -> tuple[list[Gesture], list[UserError]]:
    """Every ``*.gesture`` file in the user's folder; broken files are returned as errors."""
    folder = folder or gesture_dir()
    out: list[Gesture] = []
    errors: list[UserError] = []
    if not os.path.isdir(folder):  # also a folder name too long (OSError from Path.is_dir)
        return out, errors
    for p in sorted(folder.glob("*.gesture")):
        try:
            out.append(load_gesture(p))
        except UserError as exc:
            errors.append(exc)
    return out, errors


def dumps_gesture(g: Gesture) -> str:
    """The text of a gesture file (tomlkit): one key per line, like a show's keyframes."""
    import tomlkit

    from animatronic.show.writer import keys_array

    doc = tomlkit.document()
    doc["format"] = GESTURE_FORMAT
    doc["name"] = g.name
    doc["description"] = g.description
    if g.absolute:
        doc["values"] = "absolute"
    doc.add(tomlkit.nl())
    what = "value" if g.absolute else "offset"
    doc.add(tomlkit.comment(f'Per control (or "string X"): [time s from the insertion point, {what}, easing].'))
    parts = tomlkit.table()
    for target, keys in g.parts.items():
        parts[target] = keys_array([[float(k.t), float(k.v), k.ease] + ([[float(h) for h in k.handles]] if k.handles else [])
                                    for k in keys])
    doc["parts"] = parts
    return tomlkit.dumps(doc)


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_-]+", "-", name.strip()).strip("-").lower()
    return s or "gesture"


def save_gesture(g: Gesture, folder: Path | None = None, *, overwrite: bool = False) -> Path:
    """Write a gesture atomically to ``folder/<name>.gesture``; returns the path.

    Raises
    ------
    UserError
        A gesture file of that name exists (unless ``overwrite``), or it cannot be written.
    """
    folder = folder or gesture_dir()
    path = folder / f"{_slug(g.name)}.gesture"
    if os.path.exists(path) and not overwrite:
        raise UserError(f"a gesture file named {path.name!r} already exists", file=path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, dumps_gesture(g))
    except OSError as exc:
        raise UserError(f"cannot write gesture file: {exc.strerror or exc}", file=path) from None
    g.path = path
    return path


def gesture_library(rig: Rig, folder: Path | None = None) -> tuple[list[Gesture], list[UserError]]:
    """Built-in and user gestures that this rig can perform.

    The built-in ones come first, always in the same order, so that saving a gesture of
    your own never changes which one a key (``g enter``) inserts; the clipboard is last.
    """
    user, errors = load_user_gestures(folder)
    user.sort(key=lambda g: (g.name == CLIPBOARD, g.name.lower()))
    return [g for g in [*builtin_gestures(), *user] if g.usable(rig)], errors


#: Name (and file stem) of the clipboard: copied keys, shared by every show and session.
CLIPBOARD = "clipboard"


def save_clipboard(target: str, keys: Sequence[Key], folder: Path | None = None) -> Path:
    """Put copied keys (times from 0, their own values) in the gesture library's clipboard."""
    g = Gesture(CLIPBOARD, {target: list(keys)}, "keys copied with ctrl+c (ctrl+v pastes them)", absolute=True)
    return save_gesture(g, folder, overwrite=True)


def load_clipboard(folder: Path | None = None) -> Gesture | None:
    """The clipboard of the gesture library, or None (also when it cannot be read)."""
    path = (folder or gesture_dir()) / f"{CLIPBOARD}.gesture"
    try:
        return load_gesture(path) if os.path.exists(path) else None
    except UserError:
        return None


def capture_gesture(
    show: Show, rig: Rig, t0: float, t1: float, name: str, *, tracks: Sequence[int] | None = None,
    description: str = "",
) -> Gesture:
    """Make a gesture from the keyframes of a show between ``t0`` and ``t1``.

    Every keyframe track (or those in ``tracks``) with keys inside the span contributes a
    part for its target; tracks on the same target add up. Values are stored as offsets
    from the straight line joining the curve's values at ``t0`` and ``t1`` (so every part
    starts and ends at 0), times relative to ``t0``: inserting the gesture at ``t0`` of
    the same curve puts back the same keys.

    Raises
    ------
    UserError
        Empty span or no keyframes in it.
    """
    if not t1 > t0:
        raise UserError(f"the span {t0:.3f}–{t1:.3f} s is empty: set an in point before the out point")
    idx = range(len(show.tracks)) if tracks is None else tracks
    by_target: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]]] = {}
    for i in idx:
        tr = show.tracks[i]
        tk, vk, ek = tr.key_arrays()
        inside = (tk >= t0 - 1e-9) & (tk <= t1 + 1e-9)
        if not inside.any():
            continue
        by_target.setdefault(tr.target, []).append((tk, vk, ek, inside, tr.key_handles()))
    if not by_target:
        raise UserError(f"no keyframes between {t0:.3f} and {t1:.3f} s to make a gesture from")
    parts: dict[str, list[Key]] = {}
    for target, items in by_target.items():
        times = np.unique(np.round(np.concatenate([[t0, t1], *(tk[m] for tk, _, _, m, _ in items)]), 3))
        times = times[(times >= t0 - 1e-9) & (times <= t1 + 1e-9)]
        total = np.zeros_like(times)
        ease: dict[float, tuple[Easing, Handles | None]] = {}
        for tk, vk, ek, m, hk in items:
            total += sample_keys(tk, vk, ek, times, hk) - span_base(tk, vk, ek, t0, t1, times, hk)
            for j in np.flatnonzero(m):
                h: Handles | None = None
                if hk is not None and not np.isnan(hk[j, 0]):
                    x1, y1, x2, y2 = (float(x) for x in hk[j])
                    h = (x1, y1, x2, y2)
                ease.setdefault(float(np.round(tk[j], 3)), (EASINGS[int(ek[j])], h))
        parts[target] = [
            Key(round(float(t - t0), 3), round(float(v), 4) + 0.0, *ease.get(float(t), ("smooth", None)))
            for t, v in zip(times, total)
        ]
    return Gesture(name.strip(), parts, description)


def parts_summary(g: Gesture) -> str:
    """``"nod, brow · 2.0 s"`` for lists."""
    return f"{', '.join(g.parts)} · {g.duration:.1f} s"
