"""Fit the learned jaw opening (animatronic/audio/openness.npz) and print how well it carries
over between sources.

    .venv/bin/python bench/train_jaw.py               # fit on espeak-ng + real dev set, write the weights
    .venv/bin/python bench/train_jaw.py --check       # cross-source figures only, nothing written
    .venv/bin/python bench/train_jaw.py --no-cross    # only fit and write the weights

Training data (never the tests' espeak texts, never the held-out prompts of issue 10):

* espeak-ng: five texts of its own (:data:`TRAIN_TEXTS`) × eight voice variants at
  130–200 words a minute; truth from libespeak-ng's phoneme events;
* real: the development prompts (tests/speech_truth.py), truth from forced alignment;
* music: every one of those clips 6 dB over bench/voices.py's synthetic music, and again
  3–12 dB over other music (other keys and tempi than the tests' 120 bpm untransposed), and
  the music alone (truth: mouth shut).

The target is the reference opening of tests/mouth_score.py (the truth's phone openings,
smoothed over 50 ms). The model: :mod:`animatronic.audio.openness` (one hidden layer of
tanh units, mini-batch Adam on mean squared error with a cosine step decay, fixed seed; a
re-run gives nearly the same weights — BLAS rounding moves the figures by about ±0.003).

Cross-source figures (r at best lag of the whole jaw, closures, open vowels shut):
espeak-only weights on real speech, real-only weights on the espeak test texts, and the
held-out figure (:func:`held_out`): a 4-fold split of the real clips, weights fitted on
everything but a quarter of the real prompts (and their music mixes), scored on that
quarter, clean and 6 dB over the tests' music. That is the honest real-speech figure:
bench/voices.py prints it as the headline. ``--check`` also holds out whole prompt families
(conf-, dir-, ..., alsa; four folds), a stricter split: no sibling prompt in the training set.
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
HIDDEN = 48
EPOCHS = 20
DECAY = True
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


def with_music(es_train: list, rl: list) -> tuple[list, list[str]]:
    """Music examples and their groups (see :func:`groups`): every espeak-ng training
    clip and every real clip 6 dB over synthetic music (bench/voices.py's chords, bass
    and drums in other keys and tempi than the tests'), and again 3–12 dB over other
    music, with the voice's truth; and music alone (truth: shut), so the jaw learns not
    to follow the drums."""
    import soundfile as sf  # noqa: F401  (bench/voices needs it)
    from voices import Item, music, over_music

    from animatronic.audio.features import features_from_array

    out, grp = [], []
    rng = np.random.default_rng(SEED)
    sources = [(e, g) for e, g in zip(es_train + rl, groups(es_train, rl))]
    for k, (e, g) in enumerate(sources):
        segs, y = e[3], e[4]
        item = Item("", y, 16000, segs, "")
        for snr, seed, tune in ((6.0, 100 + k, _tune(k)), (float(rng.uniform(3.0, 12.0)), 300 + k, _tune(k + 2))):
            mixed = over_music(item, snr_db=snr, seed=seed, **tune)
            out.append(example(features_from_array(mixed.samples, 16000), segs))
            grp.append(g)
    for k in range(8):
        m = 0.1 * music(6 * 16000, 16000, seed=200 + k, **_tune(k + 1))
        out.append(example(features_from_array(m, 16000), [ms.Seg(0.0, 6.0, 0.0, "pause")]))
        grp.append("music")
    return out, grp


def groups(es_train: list, rl: list) -> list[str]:
    """The group of every example: ``espeak`` or the real clip's index (a clip and its
    music mixes are one group, held out together)."""
    return ["espeak"] * len(es_train) + [f"real{i}" for i in range(len(rl))]


def over_tests_music(rl: list) -> list:
    """The real clips 6 dB over the tests' music (bench/voices.py's over_music: 120 bpm,
    untransposed, seed 0; never trained on), at their own sample rate as the bench has them."""
    import speech_truth as st
    from voices import Item, over_music

    from animatronic.audio.features import features_from_array

    clips, _ = st.dev_set()
    out = []
    for c, e in zip(clips, rl):
        mixed = over_music(Item("", c.samples, c.samplerate, e[3], ""))
        out.append(example(features_from_array(mixed.samples, c.samplerate), e[3]))
    return out


def fit(examples: list, *, hidden: int = HIDDEN, epochs: int = EPOCHS, seed: int = SEED, lr: float = 3e-3, l2: float = 1e-4, batch: int = 512, decay: bool = DECAY) -> dict[str, np.ndarray]:
    """Weights of the network fitted to the examples (mean squared error, Adam; with
    ``decay`` the step size falls along a half cosine to 5 % by the last epoch, so the
    weights settle instead of ending wherever the last batches left them)."""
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
    steps = epochs * ((len(z) + batch - 1) // batch)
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
            step = lr * (0.05 + 0.95 * 0.5 * (1.0 + np.cos(np.pi * t / steps))) if decay else lr
            for k in range(4):
                m1[k] = 0.9 * m1[k] + 0.1 * grads[k]
                m2[k] = 0.999 * m2[k] + 0.001 * grads[k] ** 2
                params[k] = (params[k] - step * (m1[k] / (1 - 0.9**t)) / (np.sqrt(m2[k] / (1 - 0.999**t)) + 1e-8)).astype(np.float32)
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


def family_folds(folds: int = 4) -> list[int]:
    """The fold of every real clip when whole prompt families (``conf``, ``confbridge``,
    ``dir``, ..., ``alsa``) are held out together: families to folds, longest first, each
    to the fold with the least audio so far."""
    import re

    import speech_truth as st

    clips, _ = st.dev_set()
    fam = [re.split(r"[-/_]", c.name)[0] for c in clips]
    dur: dict[str, float] = {}
    for c, fm in zip(clips, fam):
        dur[fm] = dur.get(fm, 0.0) + c.duration
    load, fold_of = [0.0] * folds, {}
    for fm in sorted(dur, key=lambda x: -dur[x]):
        j = int(np.argmin(load))
        fold_of[fm] = j
        load[j] += dur[fm]
    return [fold_of[fm] for fm in fam]


def held_out(es_train: list, rl: list, mus: list, mus_groups: list[str], rl_music: list | None = None, *, folds: int = 4, fold_of: list[int] | None = None, on_fold=None) -> tuple[ms.Counts, ms.Counts | None]:
    """Real-speech figures on prompts the weights never saw: for each of ``folds`` quarters
    of the real clips (every ``folds``-th clip, or ``fold_of``), weights fitted on everything
    else (espeak-ng, the other real clips, the music mixes of both, music alone), scored on
    that quarter — clean, and over the tests' music (``rl_music``, if given). Pooled over
    the quarters. ``on_fold(indices, weights)``, if given, is called with each quarter's
    real-clip indices and the weights that never saw them (to score other modes)."""
    clean, music = ms.Counts(), ms.Counts()
    base = es_train + rl
    gb = groups(es_train, rl)
    fold = fold_of if fold_of is not None else [i % folds for i in range(len(rl))]
    for k in range(folds):
        held = {f"real{i}" for i in range(len(rl)) if fold[i] == k}
        train = [e for e, g in zip(base + mus, gb + mus_groups) if g not in held]
        m = fit(train)
        if on_fold is not None:
            on_fold([i for i in range(len(rl)) if fold[i] == k], m)
        clean.add(figures([e for i, e in enumerate(rl) if fold[i] == k], m))
        if rl_music is not None:
            music.add(figures([e for i, e in enumerate(rl_music) if fold[i] == k], m))
    return clean, music if rl_music is not None else None


def cross_source(es_train: list, es_test: list, rl: list, mus: list, mus_groups: list[str], rl_music: list) -> list[str]:
    """The cross-source figures (see the module docstring), one line each."""
    out = []
    out.append(line("espeak-only weights → real dev set", figures(rl, fit(es_train))))
    out.append(line("real-only weights → espeak test texts", figures(es_test, fit(rl))))
    clean, music = held_out(es_train, rl, mus, mus_groups, rl_music)
    out.append(line("held out: real prompts never trained on", clean) + f"  pauses shut {100 * clean.pause_closed_rate:4.1f}%")
    assert music is not None
    out.append(line("held out: the same 6 dB over the tests' music", music) + f"  pauses shut {100 * music.pause_closed_rate:4.1f}%")
    clean, music = held_out(es_train, rl, mus, mus_groups, rl_music, fold_of=family_folds())
    assert music is not None
    out.append(line("held out: whole prompt families never trained on", clean) + f"  pauses shut {100 * clean.pause_closed_rate:4.1f}%")
    out.append(line("held out families, 6 dB over the tests' music", music) + f"  pauses shut {100 * music.pause_closed_rate:4.1f}%")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="cross-source figures only; do not write the weights")
    ap.add_argument("--no-cross", action="store_true", help="skip the cross-source figures (they fit six more networks)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the weights (default: the package's)")
    args = ap.parse_args()
    from animatronic.audio.features import one_blas_thread
    from animatronic.audio.openness import MODEL_PATH

    with one_blas_thread():
        return _main(args, MODEL_PATH)


def _main(args: argparse.Namespace, model_path: Path) -> int:
    t0 = time.perf_counter()
    es_train, es_test, rl = espeak_train(), espeak_test(), real()
    mus, mus_groups = with_music(es_train, rl)
    print(f"examples: espeak-ng {len(es_train)} clips ({sum(len(e[1]) for e in es_train) / 100:.0f} s), "
          f"real {len(rl)} clips ({sum(len(e[1]) for e in rl) / 100:.0f} s), with music {len(mus)} clips "
          f"({sum(len(e[1]) for e in mus) / 100:.0f} s); features in {time.perf_counter() - t0:.0f} s")
    if not args.check:
        m = fit(es_train + rl + mus)
        out = args.out or model_path
        tmp = out.with_suffix(".part.npz")
        np.savez_compressed(tmp, **m)
        tmp.replace(out)
        print(f"wrote {out} ({out.stat().st_size} bytes)", flush=True)
        print(line("shipped weights → espeak test texts", figures(es_test, m)))
        print(line("shipped weights → real dev set (in sample)", figures(rl, m)), flush=True)
    if not args.no_cross:
        for s in cross_source(es_train, es_test, rl, mus, mus_groups, over_tests_music(rl)):
            print(s, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
