"""The show: audio, rig, servo channels and tracks, as plain dataclasses.

Each field that is a key of the show file carries its schema (type, range, default, when
it is written, help) in its metadata, through :func:`animatronic.show.schema.key`: this
is the one place a key is spelled. Nothing here touches files;
:mod:`animatronic.show.file` reads and writes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeGuard, get_args

import numpy as np

from animatronic.limits import MAX_DURATION_S, MAX_LEAD_MS, MAX_RATE_HZ, MIN_RATE_HZ
from animatronic.show.schema import key

__all__ = [
    "EASINGS",
    "Easing",
    "Handles",
    "is_easing",
    "Key",
    "Generator",
    "Track",
    "Channel",
    "Bus",
    "Show",
    "TICKS_PER_TURN",
    "SERVO_MODELS",
]

#: Segment easings, applied from a key to the next (``bezier`` with the key's handles).
Easing = Literal["step", "linear", "smooth", "ease-in", "ease-out", "bezier"]
EASINGS: tuple[Easing, ...] = get_args(Easing)
#: A bezier key's handles ``(x1, y1, x2, y2)`` (see :class:`Key`).
Handles = tuple[float, float, float, float]


def is_easing(name: str) -> TypeGuard[Easing]:
    """Whether ``name`` is one of :data:`EASINGS` (narrows a checked string to :data:`Easing`)."""
    return name in EASINGS


#: Dynamixel X-series: 4096 positions per turn.
TICKS_PER_TURN = 4096
#: Servo models a channel may name, and their positions per turn (AX: 1024 over 300°).
#: The same models as ``animatronic.servo.controltable.MODELS`` (a test keeps them equal).
SERVO_MODELS: dict[str, float] = {
    "XL330-M288": 4096, "XL330-M077": 4096, "XL430-W250": 4096, "2XL430-W250": 4096, "XM430-W350": 4096,
    "XM430-W210": 4096, "XM540-W270": 4096, "XM540-W150": 4096, "AX-12A": 1024 * 360 / 300,
    "AX-18A": 1024 * 360 / 300, "MX-28": 4096, "MX-64": 4096, "MX-106": 4096,
}


@dataclass
class Key:
    """One keyframe: at time ``t`` (s) the track has value ``v``; ``ease`` shapes the
    segment from this key to the next.

    ``handles`` (bezier only) are ``(x1, y1, x2, y2)`` as in CSS ``cubic-bezier``: x as a
    fraction of the segment's duration (0..1), y of its change in value; written
    ``[t, v, "bezier", [x1, y1, x2, y2]]`` in the show file.
    """

    t: float
    v: float
    ease: Easing = "smooth"
    handles: Handles | None = None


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

    name: str = key(kind="string", required=True, write="always", help="unique name of the track")
    control: str | None = key(None, kind="string", choices_from="controls", write="set", help="the rig control it drives (or `string`)")
    string: str | None = key(None, kind="string", choices_from="strings", write="set", help="the raw string it pulls, in mm (or `control`)")
    gain: float = key(1.0, kind="number", write="always", help="the track's value is gain × (generated + keys)")
    mute: bool = key(False, kind="bool", write="always", help="a muted track is not rendered")
    keys: list[Key] = key([], kind="keys", write="always", help="`[time s, value, easing]`, sorted by time; easing of the segment to the next key (default smooth)")
    generator: Generator | None = key(None, kind="generator", help="`[tracks.generator]`: `kind` and its parameters (table below)")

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

    def key_handles(self) -> np.ndarray | None:
        """Bezier handles per key, shape ``(n, 4)`` (NaN rows for other easings), or None
        when no key is a bezier one."""
        if not any(k.handles is not None for k in self.keys):
            return None
        nan = (math.nan,) * 4
        return np.array([k.handles if k.handles is not None else nan for k in self.keys], float)

    def last_key_time(self) -> float:
        return self.keys[-1].t if self.keys else 0.0


@dataclass
class Channel:
    """How one string's servo turns millimetres of pull into its own units.

    ``pull = spool radius × angle``, so for a Dynamixel X-series servo
    ``ticks = zero + direction × pull_mm / (2π r) × 4096``; for a hobby (PWM) servo
    ``µs = zero_us + direction × pull_mm × us_per_mm``.
    """

    string: str  # the table's name, not a key
    id: int = key(kind="int", required=True, lo=0, hi=252, write="always", help="Dynamixel id (or Maestro channel)")
    zero: float = key(2048.0, kind="number", write="always", help="position (ticks) where the string is just taut")
    direction: int = key(1, kind="int", choices=("1", "-1"), write="always", help="which way pulls")
    spool_radius_mm: float = key(10.0, kind="number", lo=0.1, hi=1000, write="always", unit="mm", help="ticks = zero + direction × mm / (2π r) × 4096")
    ticks_per_mm: float | None = key(None, kind="number", lo=0.01, hi=1e5, help="instead of the spool radius")
    zero_us: float = key(1500.0, kind="number", lo=0, hi=4000, unit="µs", help="hobby (PWM) servo: pulse at zero pull")
    us_per_mm: float | None = key(None, kind="number", lo=0.01, hi=1e4, help="hobby servo: µs per mm (default from the spool radius, 1000 µs per 90°)")
    min: float = key(0.0, kind="number", write="always", help="lowest position (ticks)")
    max: float = key(4095.0, kind="number", write="always", help="highest position (ticks)")
    min_us: float = key(500.0, kind="number", lo=0, hi=4000, unit="µs", help="hobby servo: shortest pulse")
    max_us: float = key(2500.0, kind="number", lo=0, hi=4000, unit="µs", help="hobby servo: longest pulse")
    max_speed_mm_s: float | None = key(None, kind="number", lo=0, lo_open=True, unit="mm/s", help="speed limit on top of the rig's")
    lead_ms: float = key(0.0, kind="number", lo=-MAX_LEAD_MS, hi=MAX_LEAD_MS, unit="ms",
                         help="this string's frames this much earlier, on top of `bus.lead_ms` (render, play, simulate; `tune` sets it from a video)")
    protocol: int = key(2, kind="int", choices=("2", "1"), help="Dynamixel protocol: 2 (X-series) or 1 (AX-12A/18A, MX with 1.0 firmware); one port may mix them")
    model: str | None = key(None, kind="string", write="set", choices=tuple(SERVO_MODELS),
                            help="servo model expected at this id (checked at start; an AX has 1024 positions over 300°)")

    #: µs per degree of a typical hobby servo (1000 µs for 90°) when ``us_per_mm`` is unset.
    US_PER_DEG = 1000.0 / 90.0

    def ticks_per_turn(self) -> float:
        """Positions per turn of the channel's servo (4096; an AX: 1228.8)."""
        return SERVO_MODELS.get(self.model or "", TICKS_PER_TURN)

    def ticks_per_mm_eff(self) -> float:
        if self.ticks_per_mm is not None:
            return self.ticks_per_mm
        return self.ticks_per_turn() / (2.0 * math.pi * self.spool_radius_mm)

    def us_per_mm_eff(self) -> float:
        if self.us_per_mm is not None:
            return self.us_per_mm
        return math.degrees(1.0 / self.spool_radius_mm) * self.US_PER_DEG

    def deg_per_mm(self) -> float:
        if self.ticks_per_mm is not None:
            return self.ticks_per_mm * 360.0 / self.ticks_per_turn()
        return math.degrees(1.0 / self.spool_radius_mm)


@dataclass
class Bus:
    """Where ``play`` sends frames by default."""

    port: str = key("sim", kind="string", write="always", help="default port for `play` (`sim`, a serial port, `maestro:PATH`)")
    baud: int = key(1_000_000, kind="int", lo=9600, hi=4_500_000, write="always",
                    help="baud rate: 9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000 or 4500000")
    lead_ms: float = key(0.0, kind="number", lo=-MAX_LEAD_MS, hi=MAX_LEAD_MS, write="always", unit="ms", help="servo frames this much ahead of the audio")


@dataclass
class Show:
    """A whole show.

    Attributes
    ----------
    audio : str or None
        Path of the audio file, relative to the show file's folder.
    audio_sha256 : str or None
        Content hash recorded when the audio was chosen; a mismatch is a warning.
    transcript, transcript_sha256 : str or None
        The text file of what is said (relative to the show) and its hash, for
        ``phonemes = "transcript"`` (forced alignment, :mod:`animatronic.audio.align`).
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

    title: str = key("", kind="string", write="set", help="shown by `info` and the editor")
    rig: str = key("head", kind="string", write="always", help="built-in rig name, or the path of a .rig file (relative to the show)")
    rate: float = key(100.0, kind="number", lo=MIN_RATE_HZ, hi=MAX_RATE_HZ, write="always", unit="Hz", help="frames per second")
    duration: float | None = key(None, kind="number", lo=0, lo_open=True, hi=MAX_DURATION_S, write="set", unit="s", help="length; by default the audio's, or the last keyframe")
    audio: str | None = key(None, kind="string", key="path", table="audio", required=True, write="set", help="the audio file, relative to the show file")
    audio_sha256: str | None = key(None, kind="sha256", key="sha256", table="audio", write="set", help="content hash of the audio; a mismatch is a warning")
    transcript: str | None = key(None, kind="string", key="transcript", table="audio", write="set", help="what is said in the audio (a text file, relative to the show); the jaw's `phonemes = \"transcript\"` aligns it")
    transcript_sha256: str | None = key(None, kind="sha256", key="transcript_sha256", table="audio", write="set", help="content hash of the transcript when it was aligned")
    bus: Bus = key(Bus, kind="table", record=Bus, write="always", help="where `play` sends frames")
    channels: dict[str, Channel] = key({}, kind="tables", record=Channel, help="one per string: how mm of pull become servo units")
    tracks: list[Track] = key([], kind="array", record=Track, help="the tracks, in order")
    path: Path | None = field(default=None, compare=False, repr=False)
    #: The file's text and data as last read or written (lets a save skip parsing it again).
    source: tuple[str, dict[str, Any]] | None = field(default=None, compare=False, repr=False)

    @property
    def folder(self) -> Path:
        return self.path.parent if self.path is not None else Path(".")

    def audio_path(self) -> Path | None:
        """Absolute-ish path of the audio file (relative paths resolve from the show)."""
        if self.audio is None:
            return None
        p = Path(self.audio)
        return p if p.is_absolute() else self.folder / p

    def transcript_path(self) -> Path | None:
        """Path of the transcript (relative paths resolve from the show), or None."""
        if self.transcript is None:
            return None
        p = Path(self.transcript)
        return p if p.is_absolute() else self.folder / p

    def track(self, name: str) -> Track:
        for t in self.tracks:
            if t.name == name:
                return t
        raise KeyError(name)

    def last_key_time(self) -> float:
        return max((t.last_key_time() for t in self.tracks), default=0.0)
