"""Gesture generators: from audio features to track values.

A generated track stores only its generator's kind and parameters in the show; the
values are re-derived from the (cached) features whenever the show is rendered. The
renderer then adds the track's keyframe layer, applies its gain, mixes and limits.

=========  ====================================================================
kind       what it does
=========  ====================================================================
jaw        mouth opening per mouth class × loudness; attack/release smoothing,
           lip closures held long enough to be seen, a speed limit
nod        a forward nod on stressed syllables
brow       raised brow on pitch peaks and loud emphasis
tilt       a small head tilt at phrase ends, larger for a rising (question) pitch
turn       slow, small turns to a new heading at phrase boundaries
breath     idle breathing in long pauses
=========  ====================================================================

Every generator has ``lead_ms``: its motion comes that much earlier than the sound, to
cover servo and string lag. The output is deterministic for the same audio and
parameters (random choices come from ``seed``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from animatronic.audio.features import Features
from animatronic.audio.mouth import CLASSES, CLOSED, NARROW
from animatronic.errors import UserError
from animatronic.rig import Rig
from animatronic.show.file import located_error
from animatronic.show.generators import GENERATOR_SCHEMAS, GeneratorSchema, Param, check_params
from animatronic.show.model import Show, Track

__all__ = ["Param", "GeneratorSpec", "GENERATORS", "DEFAULT_KINDS", "generate_tracks", "run_generator", "resolve_params", "mouth_classes"]


@dataclass(frozen=True)
class GeneratorSpec:
    """A generator: its schema (kind, parameters, defaults, ranges: declared in
    :mod:`animatronic.show.generators`, where the show loader checks them) and its code."""

    schema: GeneratorSchema
    func: Callable[["_Context", dict[str, Any]], np.ndarray]

    @property
    def kind(self) -> str:
        return self.schema.kind

    @property
    def help(self) -> str:
        return self.schema.help

    @property
    def params(self) -> tuple[Param, ...]:
        return self.schema.params

    @property
    def lo(self) -> float:
        return self.schema.lo

    @property
    def hi(self) -> float:
        return self.schema.hi

    def defaults(self) -> dict[str, Any]:
        return self.schema.defaults()


@dataclass
class _Context:
    features: Features
    show: Show
    where: str  # key path of the generator, for messages
    progress: Any = None


# -- small signal tools --------------------------------------------------------------------


_FOLLOW = None


def _follow(x: np.ndarray, up: float, down: float) -> np.ndarray:
    """Attack/release smoothing: a one-pole filter whose coefficient is ``up`` while the
    input rises above the output and ``down`` while it falls (a recursion: numba)."""
    global _FOLLOW
    if _FOLLOW is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def follow(x, up, down):  # pragma: no cover - compiled
            y = np.empty_like(x)
            if len(x) == 0:
                return y
            y[0] = x[0]
            for i in range(1, len(x)):
                a = up if x[i] > y[i - 1] else down
                y[i] = y[i - 1] + a * (x[i] - y[i - 1])
            return y

        _FOLLOW = follow
    return _FOLLOW(np.ascontiguousarray(x, dtype=np.float64), float(up), float(down))


def _coef(ms: float, rate: float) -> float:
    """One-pole coefficient for a time constant in ms (1 = no smoothing)."""
    return 1.0 if ms <= 0 else 1.0 - math.exp(-1000.0 / (ms * rate))


def _runs(mask: np.ndarray) -> np.ndarray:
    from animatronic.audio.features import _runs as runs

    return runs(mask)


def _paint(n: int, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Boolean mask that is True on ``[starts[k], ends[k])`` for every k."""
    delta = np.zeros(n + 1, np.int64)
    np.add.at(delta, np.clip(starts, 0, n), 1)
    np.add.at(delta, np.clip(ends, 0, n), -1)
    return np.cumsum(delta[:-1]) > 0


def _pulses(n: int, at: np.ndarray, heights: np.ndarray, rise: int, fall: int) -> np.ndarray:
    """A smooth bump (sin² rise, then sin² fall) of the given height at each index,
    overlapping bumps taking the larger value."""
    out = np.zeros(n)
    if len(at) == 0:
        return out
    k = np.arange(-rise, fall + 1)
    shape = np.where(k < 0, np.sin(0.5 * np.pi * (k + rise) / max(rise, 1)) ** 2, np.cos(0.5 * np.pi * k / max(fall, 1)) ** 2)
    idx = at[:, None] + k[None, :]
    val = heights[:, None] * shape[None, :]
    ok = (idx >= 0) & (idx < n)
    np.maximum.at(out, idx[ok], val[ok])
    return out


def _strongest(strength: np.ndarray, gap: int) -> np.ndarray:
    """Indices of the positive values that are the largest within ±``gap`` frames
    (at most one event per gap; ties keep the first)."""
    from scipy.ndimage import maximum_filter1d

    gap = max(1, gap)
    at = np.flatnonzero((strength > 0) & (strength >= maximum_filter1d(strength, 2 * gap + 1, mode="constant")))
    if len(at) > 1:
        at = at[np.concatenate(([True], np.diff(at) >= gap))]
    return at


def _smooth(x: np.ndarray, ms: float, rate: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    sigma = ms * rate / 1000.0 / 2.0
    return gaussian_filter1d(x, sigma, mode="nearest") if sigma > 0.3 else x


def _semitones(f0: np.ndarray) -> np.ndarray:
    """Pitch in semitones re 100 Hz, NaN where unvoiced."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(f0 > 0, 12.0 * np.log2(f0 / 100.0), np.nan)


def _local_median(x: np.ndarray, width: int) -> np.ndarray:
    """Running median of the finite values of ``x`` over ``width`` frames (NaN filled by
    linear interpolation first)."""
    from scipy.ndimage import median_filter

    ok = np.isfinite(x)
    if not ok.any():
        return np.zeros_like(x)
    idx = np.arange(len(x))
    filled = np.interp(idx, idx[ok], x[ok])
    # The median of a coarse grid is plenty for a 2 s neighbourhood and 10× cheaper.
    step = 5
    coarse = median_filter(filled[::step], size=max(1, width // step), mode="nearest")
    return np.interp(idx, idx[::step], coarse)


def _rng(seed: int, kind: str) -> np.random.Generator:
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, sum(map(ord, kind))])


# -- mouth classes from the chosen source -----------------------------------------------------


def mouth_classes(features: Features, source: str, *, show: Show | None = None, where: str = "", progress=None) -> np.ndarray:
    """Per-frame mouth classes from ``source``: ``"features"``, ``"pocketsphinx"`` or the
    path of a Rhubarb TSV / Audacity label file (relative to the show's folder).

    Returns
    -------
    np.ndarray, shape=(len(features),), dtype=int8
    """
    from animatronic.audio.mouth import classify
    from animatronic.audio.phonemes import intervals_to_frames, phone_class, read_label_file

    n = len(features)
    if source == "features":
        return classify(features)
    if source == "pocketsphinx":
        from animatronic.audio.cache import cached_phones

        if show is None or show.audio_path() is None:
            raise UserError("pocketsphinx needs the show's audio file", where=where)
        starts, ends, phones = cached_phones(show.audio_path(), progress=progress)
        cls = np.array([phone_class(p) if phone_class(p) is not None else 0 for p in phones], np.int8)
        return intervals_to_frames(starts, ends, cls, n=n, rate=features.rate)
    folder = show.folder if show is not None else Path(".")
    p = Path(source)
    starts, ends, cls = read_label_file(p if p.is_absolute() else folder / p)
    return intervals_to_frames(starts, ends, cls, n=n, rate=features.rate)


# -- the generators ----------------------------------------------------------------------


def _jaw(ctx: _Context, p: dict[str, Any]) -> np.ndarray:
    f = ctx.features
    rate = f.rate
    cls = mouth_classes(f, p["phonemes"], show=ctx.show, where=ctx.where + ".phonemes", progress=ctx.progress)
    table = np.array([p["openness"][c] for c in CLASSES])
    base = table[cls]
    # Vowels: the class's opening blended with the F1-like estimate, which grades it.
    vowel = cls >= NARROW
    f1 = np.maximum(f["openness"], table[NARROW] * 0.5)
    w = p["f1_blend"] if p["phonemes"] == "features" else 0.0
    target = np.where(vowel, (1.0 - w) * base + w * f1, base)
    e = p["envelope"]
    target = target * ((1.0 - e) + e * f["envelope"])

    # Lip closures: every closure lasts at least min_closed_ms, extended backwards from
    # its release (the closure before a plosive release is what the eye looks for).
    closed = cls == CLOSED
    runs = _runs(closed)
    hold = int(round(p["min_closed_ms"] * rate / 1000.0))
    if len(runs) and hold > 0:
        short = runs[(runs[:, 1] - runs[:, 0]) < hold]
        closed |= _paint(len(closed), short[:, 1] - hold, short[:, 1])
    target = np.where(closed, table[CLOSED], target)

    y = _follow(target, _coef(p["attack_ms"], rate), _coef(p["release_ms"], rate))
    y = np.where(closed, np.minimum(y, table[CLOSED]), y)
    if p["max_speed"] > 0:
        from animatronic.render import rate_limit

        y = rate_limit(y[:, None], np.array([p["max_speed"] / rate]))[:, 0]
    return np.clip(y, 0.0, 1.0)


def _nod(ctx: _Context, p: dict[str, Any]) -> np.ndarray:
    f = ctx.features
    rate = f.rate
    n = len(f)
    strength = np.where((f["nucleus"] > 0) & (f["stress"] >= p["threshold"]), f["stress"], 0.0)
    at = _strongest(strength, int(p["min_gap_ms"] * rate / 1000.0))
    h = p["amount"] * f["stress"][at]
    return _pulses(n, at, h, int(p["rise_ms"] * rate / 1000), int(p["fall_ms"] * rate / 1000))


def _brow(ctx: _Context, p: dict[str, Any]) -> np.ndarray:
    f = ctx.features
    rate = f.rate
    n = len(f)
    st = _semitones(f["f0_hz"])
    med = _local_median(st, int(2.0 * rate))
    nuc = np.flatnonzero(f["nucleus"] > 0)
    if len(nuc) == 0:
        return np.zeros(n)
    from scipy.ndimage import maximum_filter1d

    near = maximum_filter1d(np.nan_to_num(st, nan=-99.0), 9)[nuc]
    excursion = np.where(near > -90.0, near - med[nuc], 0.0)
    score = np.maximum(excursion / p["pitch_st"], f["stress"][nuc] / p["emphasis"])
    strength = np.zeros(n)
    strength[nuc] = np.where(score >= 1.0, score, 0.0)
    at = _strongest(strength, int(p["min_gap_ms"] * rate / 1000.0))
    h = p["amount"] * np.clip(0.7 + 0.3 * (strength[at] - 1.0), 0.7, 1.0)
    hold = int(p["hold_ms"] * rate / 1000)
    y = _pulses(n, at, h, int(p["rise_ms"] * rate / 1000), hold + int(p["fall_ms"] * rate / 1000))
    return y


def _phrase_ends(f: Features) -> tuple[np.ndarray, np.ndarray]:
    """Frames of phrase ends and the frame where speech resumes after each."""
    ends = np.flatnonzero(f["phrase_end"] > 0)
    speech = f["speech"] > 0
    nxt = np.flatnonzero(speech)
    resume = nxt[np.minimum(np.searchsorted(nxt, ends + 1), len(nxt) - 1)] if len(nxt) else ends
    resume = np.where(resume > ends, resume, len(f))
    return ends, resume


def _tilt(ctx: _Context, p: dict[str, Any]) -> np.ndarray:
    f = ctx.features
    rate = f.rate
    n = len(f)
    ends, resume = _phrase_ends(f)
    rng = _rng(p["seed"], "tilt")
    sign = np.where(rng.random(len(ends)) < 0.5, -1.0, 1.0)
    size = p["amount"] * rng.uniform(0.6, 1.0, len(ends))
    q = f["question"][ends] > 0
    size = np.where(q, np.minimum(size * p["question_gain"], 1.0), size)
    sign = np.where(q, 1.0, sign)  # questions tilt the same, recognisable way
    target = np.zeros(n)
    # Hold the tilt from the phrase end into the next phrase by hold_ms.
    hold = int(p["hold_ms"] * rate / 1000)
    idx = np.zeros(n + 1)
    np.add.at(idx, ends, sign * size)
    move = int(p["move_ms"] * rate / 1000)
    # Back to upright by the end of the audio, so the show ends at rest.
    np.add.at(idx, np.minimum(resume + hold, max(n - move, 0)), -sign * size)
    target = np.cumsum(idx[:-1])
    return np.clip(_smooth(target, p["move_ms"], rate), -1.0, 1.0)


def _turn(ctx: _Context, p: dict[str, Any]) -> np.ndarray:
    f = ctx.features
    rate = f.rate
    n = len(f)
    ends, _ = _phrase_ends(f)
    rng = _rng(p["seed"], "turn")
    heading = rng.uniform(-p["amount"], p["amount"], len(ends))
    if len(ends):
        heading[-1] = 0.0  # facing front again when the voice ends
    step = np.zeros(n + 1)
    levels = np.concatenate(([0.0], heading))
    np.add.at(step, ends, np.diff(levels))
    target = np.cumsum(step[:-1])
    return np.clip(_smooth(target, p["move_ms"], rate), -1.0, 1.0)


def _breath(ctx: _Context, p: dict[str, Any]) -> np.ndarray:
    f = ctx.features
    rate = f.rate
    n = len(f)
    quiet = f["speech"] <= 0
    runs = _runs(quiet)
    need = int(p["min_pause_ms"] * rate / 1000)
    long_runs = runs[(runs[:, 1] - runs[:, 0]) >= need] if len(runs) else runs
    # Inside each long pause: ramp up from its start and down to its end over fade_ms,
    # so breathing never jumps when the voice starts again.
    window = np.zeros(n)
    if len(long_runs):
        lengths = long_runs[:, 1] - long_runs[:, 0]
        frames = np.concatenate([np.arange(a, b) for a, b in long_runs])
        pos = frames - np.repeat(long_runs[:, 0], lengths)
        left = np.repeat(lengths, lengths) - pos - 1
        fade = max(1.0, p["fade_ms"] * rate / 1000.0)
        window[frames] = np.sin(0.5 * np.pi * np.clip(np.minimum(pos, left) / fade, 0.0, 1.0)) ** 2
    t = np.arange(n) / rate
    wave = 0.5 * (1.0 - np.cos(2.0 * np.pi * t / p["period_s"]))
    return np.clip(p["amount"] * window * wave, 0.0, 1.0)


_FUNCS: dict[str, Callable[[_Context, dict[str, Any]], np.ndarray]] = {
    "jaw": _jaw, "nod": _nod, "brow": _brow, "tilt": _tilt, "turn": _turn, "breath": _breath,
}
GENERATORS: dict[str, GeneratorSpec] = {kind: GeneratorSpec(GENERATOR_SCHEMAS[kind], f) for kind, f in _FUNCS.items()}

#: What ``animatronic new`` puts in a show, in this order (where the rig has the control).
DEFAULT_KINDS: tuple[str, ...] = ("jaw", "nod", "brow", "tilt", "turn", "breath")


# -- validation ------------------------------------------------------------------------


def _error(show: Show, path: tuple[str | int, ...], message: str) -> UserError:
    return located_error(show, path, message)


def resolve_params(show: Show, index: int, track: Track) -> tuple[GeneratorSpec, dict[str, Any]]:
    """Check a track's generator and fill in the defaults.

    The loader has checked the file's parameters already; this checks them again for
    shows changed in memory (``regen --set``, the editor).

    Raises
    ------
    UserError
        Unknown kind or parameter, wrong type, out of range; naming the show file and
        ``tracks[i].generator.<param>``.
    """
    gen = track.generator
    assert gen is not None
    base: tuple[str | int, ...] = ("tracks", index, "generator")
    params = check_params(gen.kind, gen.params, fail=lambda sub, msg: _error(show, base + sub, msg), folder=show.folder)
    return GENERATORS[gen.kind], params


# -- running ---------------------------------------------------------------------------


def run_generator(kind: str, features: Features, params: Mapping[str, Any] | None = None, *, show: Show | None = None) -> np.ndarray:
    """Values of one generator on the feature grid, before ``lead_ms`` (for tests and plots).

    Parameters
    ----------
    kind : str
        A key of :data:`GENERATORS`.
    features : Features
    params : mapping, optional
        Overrides of the defaults (not validated: use :func:`resolve_params` for user input).

    Returns
    -------
    np.ndarray, shape=(len(features),)
    """
    spec = GENERATORS[kind]
    p = spec.defaults()
    for k, v in (params or {}).items():
        p[k] = {**p[k], **v} if isinstance(p.get(k), dict) else v
    return spec.func(_Context(features=features, show=show or Show(), where=kind), p)


def _on_grid(values: np.ndarray, features: Features, t: np.ndarray, lead_ms: float) -> np.ndarray:
    """Sample feature-grid values at ``t + lead`` (linear); 0 (rest) past either end."""
    ft = features.t
    if len(ft) == 0:
        return np.zeros(len(t))
    return np.interp(np.asarray(t, float) + lead_ms / 1000.0, ft, values, left=values[0], right=0.0)


def generate_tracks(show: Show, rig: Rig, t: np.ndarray, *, progress=None) -> dict[str, np.ndarray]:
    """Generator output of every generated, unmuted track of ``show`` on the frame grid ``t``.

    Parameters
    ----------
    show : Show
    rig : Rig
    t : np.ndarray, shape=(n,)
        Frame times in seconds (``i / rate``).
    progress : callable, optional
        ``progress(seconds_done, seconds_total)`` while the audio is analysed (cache miss).

    Returns
    -------
    dict of str to np.ndarray, shape=(n,)
        Track name → values in the track's control units (a raw-string track gets
        millimetres: the 0..1 gesture times the string's travel).

    Raises
    ------
    UserError
        A bad generator kind or parameter (naming ``tracks[i].generator.<param>``), or
        missing / unreadable audio.
    """
    jobs = [(i, tr) for i, tr in enumerate(show.tracks) if tr.generator is not None and not tr.mute]
    if not jobs:
        return {}
    resolved = [(i, tr, *resolve_params(show, i, tr)) for i, tr in jobs]
    path = show.audio_path()
    if path is None:
        raise _error(show, ("tracks", jobs[0][0], "generator"), f"track {jobs[0][1].name!r} is generated from audio, but the show has no [audio] path")
    from animatronic.audio.cache import cached_features

    from animatronic.audio.progress import AnalysisProgress

    with AnalysisProgress(f"analysing {path.name}", min_total=120.0) if progress is None else _nullcontext(progress) as bar:
        try:
            features = cached_features(path, progress=bar)
        except UserError as exc:
            raise UserError(exc.message, file=exc.file or path, where=exc.where or f"audio.path = {show.audio!r}", line=exc.line) from None

    out: dict[str, np.ndarray] = {}
    for i, tr, spec, params in resolved:
        ctx = _Context(features=features, show=show, where=f"tracks[{i}].generator", progress=progress)
        v = _on_grid(spec.func(ctx, params), features, t, params["lead_ms"])
        if tr.string is not None:
            v = np.clip(v, 0.0, None) * rig.strings[tr.string].travel_mm
        out[tr.name] = v
    return out


class _nullcontext:
    def __init__(self, value: Any) -> None:
        self.value = value

    def __enter__(self) -> Any:
        return self.value

    def __exit__(self, *exc: object) -> None:
        return None
