"""The show: audio, rig, servo channels and tracks, as plain dataclasses.

Nothing here touches files; :mod:`animatronic.show.file` reads and writes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

__all__ = [
    "EASINGS",
    "Easing",
    "Key",
    "Generator",
    "Track",
    "Channel",
    "Bus",
    "Show",
    "TICKS_PER_TURN",
]

#: Segment easings, applied from a key to the next.
EASINGS: tuple[str, ...] = ("step", "linear", "smooth", "ease-in", "ease-out")
Easing = Literal["step", "linear", "smooth", "ease-in", "ease-out"]

#: Dynamixel X-series: 4096 positions per turn.
TICKS_PER_TURN = 4096


@dataclass
class Key:
    """One keyframe: at time ``t`` (s) the track has value ``v``; ``ease`` shapes the
    segment from this key to the next."""

    t: float
    v: float
    ease: Easing = "smooth"


@dataclass
class Generator:
    """A track's audio-derived part: the generator's name and its parameters.

    The values are re-derived from the audio whenever the show is rendered; only the
    parameters are stored.
    """

    kind: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class Track:
    """A curve that drives one rig control or one raw string.

    The track's value is ``gain × (generated + keyframes)``: a generator's output with the
    keyframes as an additive layer on top (either may be absent).
    """

    name: str
    control: str | None = None
    string: str | None = None
    keys: list[Key] = field(default_factory=list)
    generator: Generator | None = None
    gain: float = 1.0
    mute: bool = False

    @property
    def target(self) -> str:
        """``"jaw"`` for a control track, ``"string e"`` for a raw-string track."""
        return self.control if self.control is not None else f"string {self.string}"

    def key_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keyframes as arrays ``(t, v, ease_code)`` with ``ease_code`` an index into
        :data:`EASINGS`."""
        n = len(self.keys)
        t = np.fromiter((k.t for k in self.keys), float, n)
        v = np.fromiter((k.v for k in self.keys), float, n)
        e = np.fromiter((EASINGS.index(k.ease) for k in self.keys), np.int8, n)
        return t, v, e

    def last_key_time(self) -> float:
        return self.keys[-1].t if self.keys else 0.0


@dataclass
class Channel:
    """How one string's servo turns millimetres of pull into its own units.

    ``pull = spool radius × angle``, so for a Dynamixel X-series servo
    ``ticks = zero + direction × pull_mm / (2π r) × 4096``; for a hobby (PWM) servo
    ``µs = zero_us + direction × pull_mm × us_per_mm``.
    """

    string: str
    id: int
    zero: float = 2048.0
    direction: int = 1
    spool_radius_mm: float = 10.0
    ticks_per_mm: float | None = None
    zero_us: float = 1500.0
    us_per_mm: float | None = None
    min: float = 0.0
    max: float = 4095.0
    min_us: float = 500.0
    max_us: float = 2500.0
    max_speed_mm_s: float | None = None

    #: µs per degree of a typical hobby servo (1000 µs for 90°) when ``us_per_mm`` is unset.
    US_PER_DEG = 1000.0 / 90.0

    def ticks_per_mm_eff(self) -> float:
        if self.ticks_per_mm is not None:
            return self.ticks_per_mm
        return TICKS_PER_TURN / (2.0 * math.pi * self.spool_radius_mm)

    def us_per_mm_eff(self) -> float:
        if self.us_per_mm is not None:
            return self.us_per_mm
        return math.degrees(1.0 / self.spool_radius_mm) * self.US_PER_DEG

    def deg_per_mm(self) -> float:
        if self.ticks_per_mm is not None:
            return self.ticks_per_mm * 360.0 / TICKS_PER_TURN
        return math.degrees(1.0 / self.spool_radius_mm)


@dataclass
class Bus:
    """Where ``play`` sends frames by default."""

    port: str = "sim"
    baud: int = 1_000_000
    lead_ms: float = 0.0


@dataclass
class Show:
    """A whole show.

    Attributes
    ----------
    audio : str or None
        Path of the audio file, relative to the show file's folder.
    audio_sha256 : str or None
        Content hash recorded when the audio was chosen; a mismatch is a warning.
    rig : str
        Built-in rig name (``"head"``) or path of a rig file relative to the show.
    rate : float
        Frame rate in Hz.
    duration : float or None
        Explicit length in seconds; by default the audio's length, or the last keyframe.
    channels : dict
        One :class:`Channel` per string, keyed by string id.
    tracks : list of Track
    path : Path or None
        Where the show was loaded from (not saved in the file).
    """

    rig: str = "head"
    rate: float = 100.0
    audio: str | None = None
    audio_sha256: str | None = None
    title: str = ""
    duration: float | None = None
    bus: Bus = field(default_factory=Bus)
    channels: dict[str, Channel] = field(default_factory=dict)
    tracks: list[Track] = field(default_factory=list)
    path: Path | None = field(default=None, compare=False, repr=False)

    @property
    def folder(self) -> Path:
        return self.path.parent if self.path is not None else Path(".")

    def audio_path(self) -> Path | None:
        """Absolute-ish path of the audio file (relative paths resolve from the show)."""
        if self.audio is None:
            return None
        p = Path(self.audio)
        return p if p.is_absolute() else self.folder / p

    def track(self, name: str) -> Track:
        for t in self.tracks:
            if t.name == name:
                return t
        raise KeyError(name)

    def last_key_time(self) -> float:
        return max((t.last_key_time() for t in self.tracks), default=0.0)
