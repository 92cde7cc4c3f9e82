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

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from animatronic.audio.features import Features
from animatronic.audio.mouth import CLASSES, CLOSED, NARROW
from animatronic.errors import UserError
from animatronic.show.generators import GENERATOR_SCHEMAS
from animatronic.signal import follow, one_pole, paint, rate_limit, runs

__all__ = ["GeneratorFunc", "GENERATORS", "DEFAULT_KINDS", "run_generator", "on_grid", "mouth_classes", "Progress"]

Progress = Callable[[float, float], None]

#: A generator: ``func(features, params, classes)`` → values on the feature grid,
#: shape=(len(features),). ``params`` are checked and complete (defaults filled in);
#: ``classes`` are the per-frame mouth classes (only the jaw uses them).
GeneratorFunc = Callable[[Features, Mapping[str, Any], np.ndarray], np.ndarray]


# -- small signal tools --------------------------------------------------------------------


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


def mouth_classes(
    features: Features, source: str, *, folder: Path = Path("."), audio: Path | None = None,
    transcript: Path | None = None, progress: Progress | None = None,
) -> np.ndarray:
    """Per-frame mouth classes from ``source``: ``"features"``, ``"transcript"`` (the
    ``transcript`` file aligned to ``audio``; the features where words could not be
    aligned), ``"pocketsphinx"`` (phone recognition on ``audio``) or the path of a Rhubarb
    TSV / Audacity label file (relative to ``folder``).

    Returns
    -------
    np.ndarray, shape=(len(features),), dtype=int8
    """
    from animatronic.audio.mouth import classify
    from animatronic.audio.phonemes import intervals_to_frames, phone_class, read_label_file

    n = len(features)
    if source == "features":
        return classify(features)
    if source == "transcript":
        from animatronic.audio.align import transcript_classes
        from animatronic.audio.cache import cached_alignment

        if audio is None or transcript is None:
            raise UserError("phonemes = 'transcript' needs the show's [audio] path and transcript (animatronic regen SHOW --transcript FILE)")
        al = cached_alignment(audio, transcript, progress=progress)
        return transcript_classes(al, classify(features), rate=features.rate)
    if source == "pocketsphinx":
        from animatronic.audio.cache import cached_phones

        if audio is None:
            raise UserError("pocketsphinx needs the show's audio file")
        starts, ends, phones = cached_phones(audio, progress=progress)
        cls = np.array([phone_class(p) if phone_class(p) is not None else 0 for p in phones], np.int8)
        return intervals_to_frames(starts, ends, cls, n=n, rate=features.rate)
    p = Path(source)
    starts, ends, cls = read_label_file(p if p.is_absolute() else folder / p)
    return intervals_to_frames(starts, ends, cls, n=n, rate=features.rate)


# -- the generators ----------------------------------------------------------------------


#: A rule-based closure (mouth class ``closed``) is kept only where the learned opening is
#: below this: the 1–3 kHz dip also fires inside some vowels, where the model knows better.
#: Over a music bed a third of the open-vowel frames the jaw shuts are such rule closures.
#: 0.35 → 0.30, with whole prompt families held out (the same fold weights): 5.3 → 4.9 % of
#: open-vowel frames shut over music, closures there 93.8 → 91.2 %, clean closures 99.1 %
#: both (bench/train_jaw.py --check now: 4.5 % and 90.7 %).
LEARNED_CLOSE_BELOW = 0.30
#: ... and a local minimum of the learned opening below this is a closure too.
LEARNED_SHUT = 0.2


def _jaw(f: Features, p: Mapping[str, Any], cls: np.ndarray, model: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    rate = f.rate
    table = np.array([p["openness"][c] for c in CLASSES])
    base = table[cls]
    # Vowels: the class's opening blended with the F1-like estimate, which grades it.
    vowel = cls >= NARROW
    f1 = np.maximum(f["openness"], table[NARROW] * 0.5)
    features_mode = p["phonemes"] == "features"
    w = p["f1_blend"] if features_mode else 0.0
    target = np.where(vowel, (1.0 - w) * base + w * f1, base)
    e = p["envelope"]
    target = target * ((1.0 - e) + e * f["envelope"])

    # Lip closures: every closure lasts at least min_closed_ms, extended backwards from
    # its release (the closure before a plosive release is what the eye looks for).
    closed = cls == CLOSED
    learned = p["model_blend"] if features_mode else p["phone_blend"]
    if learned > 0:
        # The learned opening (animatronic.audio.openness), scaled like the class table
        # (its "open" entry is a fully open jaw). It reads the features' own mouth classes
        # (those it was fitted with), also under classes from phones.
        from animatronic.audio.mouth import classify
        from animatronic.audio.openness import heard, predict

        est = predict(f, cls if features_mode else classify(f), dict(model) if model is not None else None) * table[CLASSES.index("open")]
        # Rest stays rest where nothing is heard (from phones: where they say silence);
        # next to speech, where the level is near the speech's (a music bed under the voice
        # hides its quieter vowels from the speech gate), the model decides.
        hd = heard(f)
        rest = cls == CLASSES.index("rest")
        est = np.where(rest & ~hd if features_mode else rest, table[0], est)
        # Unvoiced noise (s, sh, f or hiss) never opens the jaw wide, nor shuts it (the lips
        # part for it), whatever the model says.
        fric = cls == CLASSES.index("fricative")
        t_fric = table[CLASSES.index("fricative")]
        est = np.where(fric, np.clip(est, 0.5 * t_fric, 2.0 * t_fric), est)
        target = (1.0 - learned) * target + learned * est
    if learned > 0 and features_mode:
        # The rules' closures are checked against the model, and the model finds more
        # (phones say where the lips close: those stay as they are).
        closed &= est < LEARNED_CLOSE_BELOW + (1.0 - learned)
        # And where the model itself has the mouth nearly shut (a local minimum within
        # ±40 ms below LEARNED_SHUT, at least 0.15 under the most open frame within ±100 ms),
        # where something is heard (not in breath noise inside speech, not in a fricative's
        # noise): the closures the dip rule missed.
        from scipy.ndimage import maximum_filter1d, minimum_filter1d

        dip = (
            (est <= minimum_filter1d(est, 9, mode="nearest")) & (est < LEARNED_SHUT * learned)
            & (maximum_filter1d(est, 21, mode="nearest") - est >= LEARNED_SHUT * 0.75)  # a dip, not a plateau
            & hd & (~rest | (f["speech"] <= 0)) & ~fric
        )
        closed |= maximum_filter1d(dip.astype(np.uint8), 2) > 0
        # A frame the model shuts completely where it decides is a closure too, so that it
        # lasts min_closed_ms like the others (not a one-frame flicker).
        closed |= (est <= table[CLOSED]) & hd & ~fric
    spans = runs(closed)
    hold = int(round(p["min_closed_ms"] * rate / 1000.0))
    if len(spans) and hold > 0:
        short = spans[(spans[:, 1] - spans[:, 0]) < hold]
        closed |= paint(len(closed), short[:, 1] - hold, short[:, 1])
    target = np.where(closed, table[CLOSED], target)

    y = follow(target, one_pole(p["attack_ms"], rate), one_pole(p["release_ms"], rate))
    y = np.where(closed, np.minimum(y, table[CLOSED]), y)
    if p["max_speed"] > 0:
        y = rate_limit(y[:, None], np.array([p["max_speed"] / rate]))[:, 0]
    return np.clip(y, 0.0, 1.0)


def _nod(f: Features, p: Mapping[str, Any], cls: np.ndarray) -> np.ndarray:
    rate = f.rate
    n = len(f)
    strength = np.where((f["nucleus"] > 0) & (f["stress"] >= p["threshold"]), f["stress"], 0.0)
    at = _strongest(strength, int(p["min_gap_ms"] * rate / 1000.0))
    h = p["amount"] * f["stress"][at]
    return _pulses(n, at, h, int(p["rise_ms"] * rate / 1000), int(p["fall_ms"] * rate / 1000))


def _brow(f: Features, p: Mapping[str, Any], cls: np.ndarray) -> np.ndarray:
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


def _tilt(f: Features, p: Mapping[str, Any], cls: np.ndarray) -> np.ndarray:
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


def _turn(f: Features, p: Mapping[str, Any], cls: np.ndarray) -> np.ndarray:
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


def _breath(f: Features, p: Mapping[str, Any], cls: np.ndarray) -> np.ndarray:
    rate = f.rate
    n = len(f)
    quiet = f["speech"] <= 0
    spans = runs(quiet)
    need = int(p["min_pause_ms"] * rate / 1000)
    long_runs = spans[(spans[:, 1] - spans[:, 0]) >= need] if len(spans) else spans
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


#: The code of each generator kind; its parameters are declared in
#: :data:`animatronic.show.generators.GENERATOR_SCHEMAS` (a test checks both name the same kinds).
GENERATORS: dict[str, GeneratorFunc] = {
    "jaw": _jaw, "nod": _nod, "brow": _brow, "tilt": _tilt, "turn": _turn, "breath": _breath,
}

#: What ``animatronic new`` puts in a show, in this order (where the rig has the control).
DEFAULT_KINDS: tuple[str, ...] = ("jaw", "nod", "brow", "tilt", "turn", "breath")


# -- running ---------------------------------------------------------------------------


def run_generator(
    kind: str, features: Features, params: Mapping[str, Any] | None = None, *, classes: np.ndarray | None = None,
    model: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Values of one generator on the feature grid, before ``lead_ms``.

    Parameters
    ----------
    kind : str
        A key of :data:`GENERATORS`.
    features : Features
    params : mapping, optional
        Overrides of the defaults (not validated here: the show loader and
        :func:`animatronic.show.generators.check_params` do that for user input).
    classes : np.ndarray, shape=(len(features),), optional
        Mouth classes per frame (default: from the features).
    model : mapping, optional
        Other weights for the jaw's learned opening (default: the shipped ones); for
        bench/train_jaw.py's cross-source figures.

    Returns
    -------
    np.ndarray, shape=(len(features),)
    """
    p = GENERATOR_SCHEMAS[kind].defaults()
    for k, v in (params or {}).items():
        p[k] = {**p[k], **v} if isinstance(p.get(k), dict) else v
    if classes is None:
        classes = mouth_classes(features, "features") if kind == "jaw" else np.zeros(len(features), np.int8)
    if model is not None and kind == "jaw":
        return _jaw(features, p, classes, model)
    return GENERATORS[kind](features, p, classes)


def on_grid(values: np.ndarray, features: Features, t: np.ndarray, lead_ms: float) -> np.ndarray:
    """Sample feature-grid values at ``t + lead`` (linear); 0 (rest) past either end.

    Returns
    -------
    np.ndarray, shape=(len(t),)
    """
    ft = features.t
    if len(ft) == 0:
        return np.zeros(len(t))
    return np.interp(np.asarray(t, float) + lead_ms / 1000.0, ft, values, left=values[0], right=0.0)
