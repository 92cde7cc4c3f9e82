"""How well a jaw track follows a phone truth: the figures of bench/voices.py and the tests.

A truth is a list of segments ``(start s, end s, openness 0..1, kind)`` with kind one of
``"closure"`` (m, b, p), ``"vowel"``, ``"pause"`` (silence) or ``"other"``; it comes from
espeak-ng's phoneme events (``audio_truth``) or from forced alignment of real speech
(``speech_truth``). The jaw is a generator's output on the 100 Hz feature grid, before its
``lead_ms`` (so it should line up with the sound).

Figures, fixed before any tuning:

* ``r``, ``lag``: Pearson correlation with the smoothed reference opening at the best lag
  within ±150 ms (lag > 0: the jaw is late).
* closures: m/b/p inside speech (not the first or last phone) for which the jaw is at most
  20 % open (≤ 0.2) on at least two frames between 40 ms before the phone and its end.
* open-vowel frames closed: frames of vowels whose reference opening is ≥ 0.6, less 20 ms
  at either edge (a transition is not a fault), where the jaw is ≤ 0.2.
* pause frames closed: frames of silences of at least 150 ms, less 50 ms at either edge,
  where the jaw is ≤ 0.2 (higher is better).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RATE = 100.0
CLOSED_AT = 0.2
MAX_LAG = 15  # frames


@dataclass
class Seg:
    start: float
    end: float
    openness: float
    kind: str  # closure | vowel | pause | other


def reference(segs: list[Seg], n: int, smooth_frames: int = 5) -> np.ndarray:
    ref = np.zeros(n)
    for s in segs:
        ref[int(round(s.start * RATE)) : int(round(s.end * RATE))] = s.openness
    return np.convolve(ref, np.ones(smooth_frames) / smooth_frames, mode="same")


def _lagged(jaw: np.ndarray, ref: np.ndarray, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (jaw[k + lag], ref[k]) over the overlap."""
    n = min(len(jaw), len(ref))
    jaw, ref = jaw[:n], ref[:n]
    if lag >= 0:
        return jaw[lag:], ref[: n - lag]
    return jaw[: n + lag], ref[-lag:]


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3 or np.std(a) < 1e-9 or np.std(b) < 1e-9:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


@dataclass
class Counts:
    """Sums that pool over clips."""

    closures_ok: int = 0
    closures: int = 0
    vowel_closed: int = 0
    vowel_frames: int = 0
    pause_closed: int = 0
    pause_frames: int = 0
    pairs: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (jaw, ref) per clip

    def add(self, other: "Counts") -> None:
        self.closures_ok += other.closures_ok
        self.closures += other.closures
        self.vowel_closed += other.vowel_closed
        self.vowel_frames += other.vowel_frames
        self.pause_closed += other.pause_closed
        self.pause_frames += other.pause_frames
        self.pairs += other.pairs

    def best(self) -> tuple[float, int]:
        """Correlation of all clips together at the one lag that suits them best."""
        best = (-2.0, 0)
        for lag in range(-MAX_LAG, MAX_LAG + 1):
            js, rs = zip(*(_lagged(j, r, lag) for j, r in self.pairs)) if self.pairs else ((), ())
            c = _corr(np.concatenate(js), np.concatenate(rs)) if js else 0.0
            if c > best[0]:
                best = (c, lag)
        return best

    @property
    def closure_rate(self) -> float:
        return self.closures_ok / self.closures if self.closures else float("nan")

    @property
    def vowel_closed_rate(self) -> float:
        return self.vowel_closed / self.vowel_frames if self.vowel_frames else float("nan")

    @property
    def pause_closed_rate(self) -> float:
        return self.pause_closed / self.pause_frames if self.pause_frames else float("nan")


def score(jaw: np.ndarray, segs: list[Seg]) -> Counts:
    """The figures' counts for one clip (see the module docstring)."""
    jaw = np.asarray(jaw, float)
    n = len(jaw)
    c = Counts(pairs=[(jaw, reference(segs, n))])
    shut = jaw <= CLOSED_AT
    pre = int(round(0.04 * RATE))
    for k, s in enumerate(segs):
        i0, i1 = int(round(s.start * RATE)), min(int(round(s.end * RATE)), n)
        if s.kind == "closure" and 0 < k < len(segs) - 1:
            c.closures += 1
            c.closures_ok += int(np.count_nonzero(shut[max(0, i0 - pre) : max(i1, i0 + 1)]) >= 2)
        elif s.kind == "vowel" and s.openness >= 0.6:
            a, b = i0 + 2, i1 - 2
            if b <= a:
                a = b = (i0 + i1) // 2
                b = a + 1
            core = shut[a:b]
            c.vowel_frames += len(core)
            c.vowel_closed += int(np.count_nonzero(core))
    # Pauses: runs of pause segments that last at least 150 ms.
    pause = np.zeros(n, bool)
    for s in segs:
        if s.kind == "pause":
            pause[int(round(s.start * RATE)) : int(round(s.end * RATE))] = True
    d = np.diff(np.concatenate(([0], pause.astype(np.int8), [0])))
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        if b - a >= 15:
            core = shut[a + 5 : b - 5]
            c.pause_frames += len(core)
            c.pause_closed += int(np.count_nonzero(core))
    return c


def best_lag(jaw: np.ndarray, segs: list[Seg]) -> tuple[float, int]:
    return score(jaw, segs).best()


# -- truths -------------------------------------------------------------------------------


def espeak_segments(speech) -> list[Seg]:
    """Segments of espeak-ng speech (``animatronic.audio.espeak.Speech``)."""
    from audio_truth import CLOSED, openness

    out = []
    for a, b, p in speech.intervals():
        o = openness(p)
        if p in CLOSED:
            kind = "closure"
        elif o == 0.0:
            kind = "pause"
        elif o >= 0.35:
            kind = "vowel"
        else:
            kind = "other"
        out.append(Seg(a, b, o, kind))
    # espeak starts its first phoneme event after some silence: that is a pause too.
    if out and out[0].start > 0:
        out.insert(0, Seg(0.0, out[0].start, 0.0, "pause"))
    return out


def aligned_segments(phones, duration: float) -> list[Seg]:
    """Segments of forced-aligned phones (``speech_truth.Phone``); unaligned ends are pauses."""
    from speech_truth import CLOSED, OPENNESS, VOWELS

    out = []
    t = 0.0
    for p in phones:
        if p.start > t + 1e-6:
            out.append(Seg(t, p.start, 0.0, "pause"))
        kind = "closure" if p.name in CLOSED else "pause" if p.name == "SIL" else "vowel" if p.name in VOWELS else "other"
        out.append(Seg(p.start, p.end, OPENNESS.get(p.name, 0.2), kind))
        t = p.end
    if duration > t + 1e-6:
        out.append(Seg(t, duration, 0.0, "pause"))
    return out
