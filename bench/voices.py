"""How well the mouth follows a voice: real human speech and espeak-ng, per mode.

    .venv/bin/python bench/voices.py                  # every mode, both truths, per clip and pooled
    .venv/bin/python bench/voices.py --modes default baseline --quiet
    .venv/bin/python bench/voices.py --music          # also the voices mixed 6 dB over synthetic music

Truths (see tests/speech_truth.py and tests/audio_truth.py):

* real: the development prompts of Debian asterisk-core-sounds-en-wav (one female speaker,
  8 kHz) and alsa-utils' /usr/share/sounds/alsa (another speaker, 48 kHz), phones by
  pocketsphinx forced alignment of the known transcript. Not independent of the
  pocketsphinx-based modes (the same acoustic model).
* espeak: two texts × three espeak-ng voices, phones from libespeak-ng's own events
  (exact and independent of every mode).

Modes: ``default`` (features → mouth classes → jaw), ``transcript`` (``new --transcript``),
``pocketsphinx`` (``--phonemes pocketsphinx``) and ``baseline`` (a jaw-board RMS envelope
follower: voice-band RMS, normalised to the clip's 95th percentile, attack 10 ms / release
60 ms). Figures (tests/mouth_score.py): r at the best lag, the lag (ms, > 0 late),
m/b/p closures reached, open-vowel frames closed, pause frames closed, and speed: seconds
of audio per second of work on all clips of the set joined into one file (the marginal
rate; fixed per-file costs excluded), after a warm-up, by the wall clock and by CPU time
(medians of three runs; one for the slow pocketsphinx-based modes), with the load average.

The learned opening (the default mode's, and half of the phone modes' jaw) was fitted on
the real development prompts, so those modes' figures on them are in sample. The headline
for real speech is therefore the held-out row (``real (held out)``): bench/train_jaw.py's
4-fold split, weights fitted without a quarter of the prompts (nor their music mixes) and
scored on that quarter, pooled — for the default mode clean, and with ``--music`` over the
tests' music too; for the transcript mode clean. ``--no-cv`` skips it (it fits four
networks, a few minutes).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import mouth_score as ms  # noqa: E402

MODES = ("default", "transcript", "pocketsphinx", "baseline")
VOICES = ("en-us", "en", "en-us+f3")


@dataclass
class Item:
    """One clip: audio (float32 mono), its truth and its words."""

    name: str
    samples: np.ndarray
    samplerate: int
    segs: list[ms.Seg]
    text: str

    @property
    def duration(self) -> float:
        return len(self.samples) / self.samplerate


def real_items(*, limit: int | None = None) -> tuple[list[Item], list[str]]:
    import speech_truth as st

    clips, skipped = st.dev_set()
    items = [Item(c.name, c.samples, c.samplerate, ms.aligned_segments(c.phones, c.duration), " ".join(c.words)) for c in clips]
    return items[:limit] if limit else items, skipped


def espeak_items() -> list[Item]:
    from audio_truth import TEXT_A, TEXT_B, speak

    out = []
    for tname, text in (("A", TEXT_A), ("B", TEXT_B)):
        for v in VOICES:
            s = speak(text, voice=v)
            out.append(Item(f"text {tname} {v}", s.samples.astype(np.float32) / 32768.0, s.samplerate, ms.espeak_segments(s), text))
    return out


# -- synthetic music under the voice ---------------------------------------------------------


def music(n: int, sr: int, *, seed: int = 0, bpm: float = 120.0, transpose: float = 0.0) -> np.ndarray:
    """A chord pad, a bass line and a drum kit (kick, snare, hi-hat) at ``bpm``, the chords
    ``transpose`` semitones up, shape=(n,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / sr
    beat = 60.0 / bpm
    k = 2.0 ** (transpose / 12.0)
    chords = [tuple(k * x for x in c) for c in ((220.0, 277.2, 329.6), (196.0, 246.9, 293.7), (174.6, 220.0, 261.6), (196.0, 246.9, 311.1))]
    bar = (t // (4 * beat)).astype(int) % len(chords)
    pad = np.zeros(n)
    for k in range(3):
        f = np.array([c[k] for c in chords])[bar]
        pad += np.sin(2 * np.pi * np.cumsum(f) / sr) + 0.3 * np.sin(4 * np.pi * np.cumsum(f) / sr)
    bass_f = np.array([c[0] / 2 for c in chords])[bar]
    bass = np.sin(2 * np.pi * np.cumsum(bass_f) / sr) * (0.6 + 0.4 * np.cos(2 * np.pi * t / beat))
    ph = t % beat
    kick = np.where((t % (2 * beat)) < 0.15, np.sin(2 * np.pi * (50 + 80 * np.exp(-ph / 0.03)) * ph) * np.exp(-ph / 0.08), 0.0)
    sn_ph = (t - beat) % (2 * beat)
    snare = np.where(sn_ph < 0.2, rng.standard_normal(n) * np.exp(-sn_ph / 0.05), 0.0)
    hh_ph = t % (beat / 2)
    hat = np.diff(np.concatenate(([0.0], rng.standard_normal(n)))) * np.exp(-hh_ph / 0.015) * 0.3
    y = 0.15 * pad + 0.3 * bass + 0.8 * kick + 0.4 * snare + hat
    return (y / (np.sqrt(np.mean(y**2)) + 1e-12)).astype(np.float32)


def over_music(item: Item, snr_db: float = 6.0, *, seed: int = 0, bpm: float = 120.0, transpose: float = 0.0) -> Item:
    """The voice ``snr_db`` over the music (RMS of the voice where it speaks vs. the music)."""
    y = item.samples
    m = music(len(y), item.samplerate, seed=seed, bpm=bpm, transpose=transpose)
    fr = max(1, item.samplerate // 100)
    k = len(y) // fr
    rms = np.sqrt(np.mean(y[: k * fr].reshape(k, fr) ** 2, axis=1))
    voice = float(np.sqrt(np.mean(rms[rms > 0.1 * rms.max()] ** 2))) if k else 0.0
    mix = y + m * voice / 10 ** (snr_db / 20.0)
    mix = mix / max(1.0, float(np.abs(mix).max()) / 0.99)
    return Item(item.name + " +music", mix.astype(np.float32), item.samplerate, item.segs, item.text)


# -- the modes ----------------------------------------------------------------------------


def baseline_jaw(y: np.ndarray, sr: int) -> np.ndarray:
    """A jaw-board envelope follower on the 100 Hz grid."""
    from scipy.signal import butter, sosfilt

    hi = min(3000.0, 0.45 * sr)
    sos = butter(2, [300.0, hi], btype="band", fs=sr, output="sos")
    x = sosfilt(sos, y)
    hop = sr / 100.0
    n = int(len(y) / sr * 100) + 1
    idx = (np.arange(n) * hop).astype(int)
    win = int(0.02 * sr)
    c = np.concatenate(([0.0], np.cumsum(x.astype(np.float64) ** 2)))
    a = np.clip(idx - win // 2, 0, len(x))
    b = np.clip(idx + win // 2, 0, len(x))
    rms = np.sqrt((c[b] - c[a]) / np.maximum(b - a, 1))
    env = np.clip(rms / (np.percentile(rms, 95) + 1e-12), 0.0, 1.0)
    from animatronic.signal import follow, one_pole

    return follow(env, one_pole(10.0, 100.0), one_pole(60.0, 100.0))


def write_wav(folder: Path, item: Item) -> Path:
    p = folder / (item.name.replace("/", "_").replace(" ", "_") + ".wav")
    sf.write(str(p), item.samples, item.samplerate, subtype="PCM_16")
    return p


def jaw_for(mode: str, item: Item, path: Path, model: dict | None = None) -> np.ndarray:
    """The jaw of ``mode`` on one clip (``model``: other weights of the learned opening)."""
    from animatronic.audio.features import features_from_file
    from animatronic.audio.generators import mouth_classes, run_generator

    if mode == "baseline":
        return baseline_jaw(item.samples, item.samplerate)
    f = features_from_file(path)
    if mode == "default":
        return run_generator("jaw", f, model=model)
    if mode == "pocketsphinx":
        return run_generator("jaw", f, {"phonemes": "pocketsphinx"}, classes=mouth_classes(f, "pocketsphinx", audio=path), model=model)
    if mode == "transcript":
        tx = path.with_suffix(".txt")
        tx.write_text(item.text + "\n", encoding="utf-8")
        return run_generator("jaw", f, {"phonemes": "transcript"}, classes=mouth_classes(f, "transcript", audio=path, transcript=tx), model=model)
    raise ValueError(mode)


def transcript_available() -> bool:
    from animatronic.show.generators import MOUTH_SOURCES

    return "transcript" in MOUTH_SOURCES


def speed(mode: str, items: list[Item], folder: Path, *, repeat: int = 3) -> tuple[float, float]:
    """Seconds of audio per second of work, on all items joined into one 16 kHz file:
    by the wall clock and by this process's CPU time (what a quiet machine would show;
    the machines here are shared by several sessions); medians of ``repeat`` runs, each
    with an empty cache."""
    import soxr

    from animatronic.audio.cache import clear_memo

    parts, text = [], []
    gap = np.zeros(8000, np.float32)
    for it in items:
        parts += [soxr.resample(it.samples, it.samplerate, 16000).astype(np.float32), gap]
        text.append(it.text)
    joined = Item("joined-" + mode, np.concatenate(parts), 16000, [], " ".join(text))
    p = write_wav(folder, joined)
    walls, cpus = [], []
    for _ in range(repeat):
        os.environ["ANIMATRONIC_CACHE"] = tempfile.mkdtemp(dir=folder)
        clear_memo()
        t0, c0 = time.perf_counter(), time.process_time()
        jaw_for(mode, joined, p)
        walls.append(joined.duration / (time.perf_counter() - t0))
        cpus.append(joined.duration / (time.process_time() - c0))
    return float(np.median(walls)), float(np.median(cpus))


def fmt_pct(x: float) -> str:
    return "   -  " if x != x else f"{100 * x:5.1f}%"


def row(label: str, c: ms.Counts, r: float, lag: int, sp: str = "") -> str:
    return (
        f"{label:<34} {r:6.3f} {10 * lag:+5d}  {c.closures_ok:3d}/{c.closures:<3d} {fmt_pct(c.closure_rate)}  "
        f"{fmt_pct(c.vowel_closed_rate)}   {fmt_pct(c.pause_closed_rate)}  {sp}"
    )


HEADER = f"{'clip':<34} {'r':>6} {'lag':>5}  {'m/b/p':>7} {'closed':>6}  {'vowel shut':>9} {'pause shut':>9}  speed"


def run_set(title: str, items: list[Item], modes: list[str], folder: Path, *, quiet: bool, timing: bool) -> dict:
    from animatronic.audio.cache import clear_memo

    results = {}
    for mode in modes:
        print(f"\n== {title} · mode {mode} ==")
        print(HEADER)
        pooled = ms.Counts()
        os.environ["ANIMATRONIC_CACHE"] = tempfile.mkdtemp(dir=folder)
        clear_memo()
        for it in items:
            p = write_wav(folder, it)
            jaw = jaw_for(mode, it, p)
            c = ms.score(jaw, it.segs)
            pooled.add(c)
            if not quiet:
                r, lag = c.best()
                print(row(it.name, c, r, lag))
        sp = ""
        if timing and mode != "baseline":
            jaw_for(mode, items[0], write_wav(folder, items[0]))  # warm-up
            la = os.getloadavg()[0]
            wall, cpu = speed(mode, items, folder, repeat=1 if mode in ("transcript", "pocketsphinx") else 3)
            sp = f"{wall:5.0f}x wall, {cpu:5.0f}x cpu (load {la:.1f})"
        r, lag = pooled.best()
        print(row(f"POOLED ({len(items)} clips, {sum(i.duration for i in items):.0f} s)", pooled, r, lag, sp))
        results[mode] = (pooled, r, lag, sp)
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--sets", nargs="+", default=["real", "espeak"], choices=["real", "espeak"])
    ap.add_argument("--music", action="store_true", help="also every clip mixed 6 dB over synthetic music")
    ap.add_argument("--quiet", action="store_true", help="pooled figures only")
    ap.add_argument("--no-speed", action="store_true")
    ap.add_argument("--limit", type=int, help="only the first N real clips (no held-out figure)")
    ap.add_argument("--no-cv", action="store_true", help="skip the held-out (cross-validated) figures of the default and transcript modes on real speech")
    args = ap.parse_args()

    modes = [m for m in args.modes if m != "transcript" or transcript_available()]
    if "transcript" in args.modes and "transcript" not in modes:
        print("mode transcript: not available in this version (no 'transcript' mouth source)")
    la = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}")
    summary = {}
    with tempfile.TemporaryDirectory(prefix="animatronic-voices-") as tmp:
        folder = Path(tmp)
        sets: list[tuple[str, list[Item]]] = []
        if "real" in args.sets:
            items, skipped = real_items(limit=args.limit)
            print(f"real speech: {len(items)} development clips, {sum(i.duration for i in items):.0f} s; skipped {len(skipped)}:")
            for s in skipped:
                print(f"  skipped {s}")
            sets.append(("real", items))
        if "espeak" in args.sets:
            sets.append(("espeak", espeak_items()))
        if args.music:
            sets += [(name + " +music 6 dB", [over_music(i) for i in items]) for name, items in list(sets)]
        for name, items in sets:
            summary[name] = run_set(name, items, modes, folder, quiet=args.quiet, timing=not args.no_speed and "music" not in name)

    cv = [m for m in ("default", "transcript") if m in modes]
    if cv and "real" in args.sets and not args.limit and not args.no_cv:
        summary = {**held_out(music=args.music, modes=cv), **summary}

    print("\n== summary (pooled) ==")
    print(f"{'set':<22} {'mode':<20} {'r':>6} {'lag':>5}  {'m/b/p':>6}  {'vowel shut':>10}  {'pause shut':>10}  speed")
    for name, res in summary.items():
        for mode, (c, r, lag, sp) in res.items():
            label = mode + (" (in sample)" if mode != "baseline" and name.startswith("real") and "held out" not in name else "")
            print(f"{name:<22} {label:<20} {r:6.3f} {10 * lag:+5d}  {fmt_pct(c.closure_rate)}  {fmt_pct(c.vowel_closed_rate):>10}  {fmt_pct(c.pause_closed_rate):>10}  {sp}")
    return 0


def held_out(*, music: bool, modes: list[str]) -> dict:
    """The default mode on real prompts its weights never saw (bench/train_jaw.py's
    4-fold split), clean and (``music``) 6 dB over the tests' music; ``transcript`` in
    ``modes``: also the transcript mode's jaw (its learned opening grades the phones) with
    those weights, clean."""
    sys.path.insert(0, str(ROOT / "bench"))
    import train_jaw as tj

    from animatronic.audio.features import one_blas_thread

    print(f"\n== real · mode {' + '.join(modes)} · held out (4 folds: weights fitted without the quarter scored) ==", flush=True)
    t0 = time.perf_counter()
    script = ms.Counts()
    items, _ = real_items()
    folder = Path(tempfile.mkdtemp(prefix="animatronic-voices-"))

    def on_fold(indices: list[int], weights: dict) -> None:
        if "transcript" in modes:
            for i in indices:
                script.add(ms.score(jaw_for("transcript", items[i], write_wav(folder, items[i]), model=weights), items[i].segs))

    with one_blas_thread():
        es_train, rl = tj.espeak_train(), tj.real()
        assert len(rl) == len(items)
        mus, groups = tj.with_music(es_train, rl)
        clean, mixed = tj.held_out(es_train, rl, mus, groups, tj.over_tests_music(rl) if music and "default" in modes else None, on_fold=on_fold)
    out: dict = {}
    rows = [("real (held out)", "default", clean), ("real +music (held out)", "default", mixed)] if "default" in modes else []
    if "transcript" in modes:
        rows.append(("real (held out)", "transcript", script))
    for name, mode, c in rows:
        if c is not None:
            r, lag = c.best()
            print(row(f"{name} {mode}, {len(rl)} clips", c, r, lag))
            out.setdefault(name, {})[mode] = (c, r, lag, "")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return out


if __name__ == "__main__":
    raise SystemExit(main())
