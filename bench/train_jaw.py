"""Fit the learned jaw opening (animatronic/audio/openness.npz) and print how well it carries
over between sources.

    .venv/bin/python bench/train_jaw.py               # fit on espeak-ng + real dev set, write the weights
    .venv/bin/python bench/train_jaw.py --check       # cross-source figures only, nothing written
    .venv/bin/python bench/train_jaw.py --no-cross    # only fit and write the weights

Training data (never the tests' espeak texts, never the held-out prompts of issue 10):

* espeak-ng: five texts of its own (:data:`TRAIN_TEXTS`) × eight voice variants at
  130–200 words a minute; truth from libespeak-ng's phoneme events;
* real: the development prompts (tests/speech_truth.py), truth from forced alignment;
* music: those voices 6 dB over bench/voices.py's synthetic music (other keys and tempi
  than the tests'), and the music alone (truth: mouth shut).

The target is the reference opening of tests/mouth_score.py (the truth's phone openings,
smoothed over 50 ms). The model: :mod:`animatronic.audio.openness` (one hidden layer of
tanh units, mini-batch Adam on mean squared error, fixed seed, so a re-run gives the
same weights on the same machine).

Cross-source figures (r at best lag of the whole jaw, closures, open vowels shut):
espeak-only weights on real speech, real-only weights on the espeak test texts, and a
4-fold split of the real clips (weights fitted on espeak + three quarters, scored on the
fourth).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

import mouth_score as ms  # noqa: E402

TRAIN_TEXTS = (
    "The lighthouse keeper climbed the stairs at dusk and wiped the salt from the lamp. Far below, "
    "the waves broke over black rocks, and a small boat rowed home.",
    "Please press one to hear your messages. To change your password, press two. If you are "
    "finished, simply hang up, or wait for an operator.",
    "Papa baked a plum pie, but the puppy ate the bottom half. Mabel laughed so hard that her map "
    "fell into the bathtub.",
    "Why are you always so late? I waited by the clock for almost an hour, and then it started to "
    "rain on my brand new hat.",
    "Once upon a time a fox and a crow argued about cheese. The crow was proud, the fox was clever, "
    "and only one of them had lunch.",
)
TRAIN_VOICES = (
    ("en-gb-scotland", 150), ("en-us+m3", 190), ("en+f2", 140), ("en-us+f4", 175),
    ("en-029", 160), ("en-gb-x-rp+f5", 200), ("en-us-nyc", 130), ("en-us+m7", 165),
)
HIDDEN = 16
EPOCHS = 20
SEED = 0


def example(f, segs, y16: np.ndarray | None = None) -> tuple:
    """(design matrix, target, features, truth segments, the audio at 16 kHz or None) of one clip."""
    from animatronic.audio.mouth import classify
    from animatronic.audio.openness import design

    return design(f, classify(f)), ms.reference(segs, len(f)), f, segs, y16


def _16k(y: np.ndarray, sr: int) -> np.ndarray:
    import soxr

    return soxr.resample(y, sr, 16000).astype(np.float32) if sr != 16000 else y.astype(np.float32)


def espeak_train() -> list:
    from animatronic.audio.espeak import synthesize
    from animatronic.audio.features import features_from_array

    out = []
    for text in TRAIN_TEXTS:
        for voice, wpm in TRAIN_VOICES:
            s = synthesize(text, voice=voice, wpm=wpm)
            y = s.samples.astype(np.float32) / 32768.0
            out.append(example(features_from_array(y, s.samplerate), ms.espeak_segments(s), _16k(y, s.samplerate)))
    return out


def espeak_test() -> list:
    from audio_truth import TEXT_A, TEXT_B, speak

    from animatronic.audio.features import features_from_array

    out = []
    for text in (TEXT_A, TEXT_B):
        for voice in ("en-us", "en", "en-us+f3"):
            s = speak(text, voice=voice)
            out.append(example(features_from_array(s.samples.astype(np.float32) / 32768.0, s.samplerate), ms.espeak_segments(s)))
    return out


def real() -> list:
    import speech_truth as st

    from animatronic.audio.features import features_from_array

    clips, _ = st.dev_set()
    return [example(features_from_array(c.samples, c.samplerate), ms.aligned_segments(c.phones, c.duration), _16k(c.samples, c.samplerate)) for c in clips]


def _tune(k: int) -> dict[str, float]:
    """Tempo and key of the k-th training music: never the tests' 120 bpm untransposed."""
    return {"bpm": (96.0, 108.0, 132.0, 144.0)[k % 4], "transpose": (-5.0, -3.0, 2.0, 4.0, 7.0)[k % 5]}


def with_music(es_train: list, rl: list) -> list:
    """Music examples: every espeak-ng training clip and every fourth real clip 6 dB over
    synthetic music (bench/voices.py's chords, bass and drums in other keys and tempi than the tests'),
    with the voice's truth; and music alone (truth: shut), so the jaw learns not to follow
    the drums."""
    import soundfile as sf  # noqa: F401  (bench/voices needs it)
    from voices import Item, music, over_music

    from animatronic.audio.features import features_from_array

    out = []
    sources = [(e, 16000) for e in es_train] + [(e, 16000) for e in rl[::4]]
    for k, (e, sr) in enumerate(sources):
        segs, y = e[3], e[4]
        if y is None:
            continue
        item = over_music(Item("", y, sr, segs, ""), seed=100 + k, **_tune(k))
        out.append(example(features_from_array(item.samples, sr), segs))
    for k in range(8):
        m = 0.1 * music(6 * 16000, 16000, seed=200 + k, **_tune(k + 1))
        out.append(example(features_from_array(m, 16000), [ms.Seg(0.0, 6.0, 0.0, "pause")]))
    return out


def fit(examples: list, *, hidden: int = HIDDEN, epochs: int = EPOCHS, seed: int = SEED, lr: float = 3e-3, l2: float = 1e-4, batch: int = 512) -> dict[str, np.ndarray]:
    """Weights of the network fitted to the examples (mean squared error, Adam)."""
    x = np.concatenate([e[0] for e in examples])
    y = np.concatenate([e[1] for e in examples]).astype(np.float32)
    rng = np.random.default_rng(seed)
    mu = x.mean(axis=0)
    sd = x.std(axis=0) + 1e-3
    mu[-1], sd[-1] = 0.0, 1.0  # the constant input stays 1
    z = ((x - mu) / sd).astype(np.float32)
    d = z.shape[1]
    params = [
        (rng.standard_normal((d, hidden)) / np.sqrt(d)).astype(np.float32), np.zeros(hidden, np.float32),
        (rng.standard_normal(hidden) / np.sqrt(hidden)).astype(np.float32), np.array([y.mean()], np.float32),
    ]
    m1 = [np.zeros_like(p) for p in params]
    m2 = [np.zeros_like(p) for p in params]
    t = 0
    for _ in range(epochs):
        perm = rng.permutation(len(z))
        for i in range(0, len(z), batch):
            idx = perm[i : i + batch]
            zb, yb = z[idx], y[idx]
            h = np.tanh(zb @ params[0] + params[1])
            g = 2.0 * (h @ params[2] + params[3][0] - yb) / len(idx)
            gh = np.outer(g, params[2]) * (1.0 - h**2)
            grads = [zb.T @ gh + l2 * params[0], gh.sum(axis=0), h.T @ g + l2 * params[2], np.array([g.sum()], np.float32)]
            t += 1
            for k in range(4):
                m1[k] = 0.9 * m1[k] + 0.1 * grads[k]
                m2[k] = 0.999 * m2[k] + 0.001 * grads[k] ** 2
                params[k] = (params[k] - lr * (m1[k] / (1 - 0.9**t)) / (np.sqrt(m2[k] / (1 - 0.999**t)) + 1e-8)).astype(np.float32)
    return {"mu": mu.astype(np.float32), "sd": sd.astype(np.float32), "W1": params[0], "b1": params[1], "W2": params[2], "b2": params[3]}


def figures(examples: list, model: dict[str, np.ndarray] | None) -> ms.Counts:
    """Pooled counts of the whole jaw (the jaw generator with these weights) on examples."""
    from animatronic.audio.generators import run_generator

    c = ms.Counts()
    for _, _, f, segs, _ in examples:
        c.add(ms.score(run_generator("jaw", f, model=model), segs))
    return c


def line(label: str, c: ms.Counts) -> str:
    r, lag = c.best()
    return f"{label:<44} r {r:.3f} lag {10 * lag:+4d} ms  m/b/p {100 * c.closure_rate:5.1f}%  vowels shut {100 * c.vowel_closed_rate:4.1f}%"


def cross_source(es_train: list, es_test: list, rl: list, *, folds: int = 4) -> list[str]:
    """The cross-source figures (see the module docstring), one line each."""
    out = []
    out.append(line("espeak-only weights → real dev set", figures(rl, fit(es_train))))
    out.append(line("real-only weights → espeak test texts", figures(es_test, fit(rl))))
    c = ms.Counts()
    for k in range(folds):
        m = fit(es_train + [e for i, e in enumerate(rl) if i % folds != k])
        c.add(figures([e for i, e in enumerate(rl) if i % folds == k], m))
    out.append(line(f"espeak + {folds - 1}/{folds} real → other 1/{folds} real", c))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="cross-source figures only; do not write the weights")
    ap.add_argument("--no-cross", action="store_true", help="skip the cross-source figures (they fit six more networks)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the weights (default: the package's)")
    args = ap.parse_args()
    from animatronic.audio.openness import MODEL_PATH

    t0 = time.perf_counter()
    es_train, es_test, rl = espeak_train(), espeak_test(), real()
    mus = with_music(es_train, rl)
    print(f"examples: espeak-ng {len(es_train)} clips ({sum(len(e[1]) for e in es_train) / 100:.0f} s), "
          f"real {len(rl)} clips ({sum(len(e[1]) for e in rl) / 100:.0f} s), with music {len(mus)} clips "
          f"({sum(len(e[1]) for e in mus) / 100:.0f} s); features in {time.perf_counter() - t0:.0f} s")
    if not args.check:
        m = fit(es_train + rl + mus)
        out = args.out or MODEL_PATH
        tmp = out.with_suffix(".part.npz")
        np.savez_compressed(tmp, **m)
        tmp.replace(out)
        print(f"wrote {out} ({out.stat().st_size} bytes)", flush=True)
        print(line("shipped weights → espeak test texts", figures(es_test, m)))
        print(line("shipped weights → real dev set (in sample)", figures(rl, m)), flush=True)
    if not args.no_cross:
        for s in cross_source(es_train, es_test, rl):
            print(s, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
