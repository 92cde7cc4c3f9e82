"""Ground truth for real (human) speech: recorded prompts and their forced-aligned phones.

The harness, not the product: its truth must not move when the product's code moves, so it
keeps its own small aligner here instead of using :mod:`animatronic.audio`.

* Recordings: Debian ``asterisk-core-sounds-en-wav`` (one female speaker, 8 kHz, CC-BY-SA 3.0)
  and ``alsa-utils``'s ``/usr/share/sounds/alsa/*.wav`` (another speaker, 48 kHz). Only the
  development prompts (:data:`DEV_PATTERNS`) are ever listed: the other prompts are held out.
* Transcripts: ``core-sounds-en.txt`` of Debian ``asterisk-core-sounds-en`` (CC-BY-SA 3.0),
  unpacked by ``apt-get download`` + ``dpkg-deb -x`` into a cache folder (the package is not
  installed: it depends on sound packages we do not want). The few lines the tests use are
  also committed in ``tests/data/core-sounds-en-dev.txt`` with their attribution.
* Phone truth: pocketsphinx 5.x forced alignment (``Decoder.set_align_text`` /
  ``get_alignment``) with its bundled en-us model, on 16 kHz input resampled
  deterministically with ``scipy.signal.resample_poly`` (no dither).

The reference jaw opening of each ARPAbet phone is the same scale as ``audio_truth`` uses
for espeak-ng phonemes, so figures on both truths are comparable.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

ASTERISK_DIR = Path("/usr/share/asterisk/sounds/en_US_f_Allison")
ALSA_DIR = Path("/usr/share/sounds/alsa")
HERE = Path(__file__).resolve().parent
COMMITTED = HERE / "data" / "core-sounds-en-dev.txt"

#: The development prompts. Never list, look at or tune on the others (held out).
DEV_PATTERNS: tuple[str, ...] = ("conf-*", "confbridge-*", "dir-*", "agent-*", "privacy-*", "spy-*", "followme/*", "dictate/*")

RATE = 100.0  # truth frames per second (the features' grid)
ALIGN_SR = 16_000

CLOSED = {"M", "B", "P"}

#: Reference jaw opening of ARPAbet phones, on audio_truth's scale: lips shut for m/b/p,
#: 0.1 f/v, 0.2 other consonants, 0.35 close vowels, 0.6 mid vowels, 1.0 open vowels.
OPENNESS: dict[str, float] = {
    **{p: 0.0 for p in ("SIL", "M", "B", "P")},
    **{p: 0.1 for p in ("F", "V")},
    **{p: 0.2 for p in "T D K G N NG S Z SH ZH TH DH CH JH HH L R W Y".split()},
    **{p: 0.35 for p in ("IY", "IH", "UW", "UH")},
    **{p: 0.6 for p in ("EH", "EY", "AE", "AH", "ER", "AO", "OW", "OY")},
    **{p: 1.0 for p in ("AA", "AY", "AW")},
}
VOWELS = {"IY", "IH", "UW", "UH", "EH", "EY", "AE", "AH", "ER", "AO", "OW", "OY", "AA", "AY", "AW"}


# -- transcripts ---------------------------------------------------------------------------


def cache_dir() -> Path:
    env = os.environ.get("ANIMATRONIC_SPEECH_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "animatronic-speech"


def _is_dev(name: str) -> bool:
    import fnmatch

    return any(fnmatch.fnmatchcase(name, pat) for pat in DEV_PATTERNS)


def parse_transcripts(text: str) -> dict[str, str]:
    """``name: text`` lines of core-sounds-en.txt → {name: text}, development prompts only."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip() or line.startswith(";") or ":" not in line:
            continue
        name, _, said = line.partition(":")
        name = name.strip()
        if _is_dev(name):
            out[name] = said.strip()
    return out


def full_transcript_file() -> Path | None:
    """core-sounds-en.txt unpacked from Debian's asterisk-core-sounds-en into the cache
    (downloaded once with apt-get; None when apt cannot fetch it)."""
    dest = cache_dir() / "core-sounds-en.txt"
    if dest.is_file():
        return dest
    if shutil.which("apt-get") is None or shutil.which("dpkg-deb") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(["apt-get", "download", "asterisk-core-sounds-en"], cwd=tmp, capture_output=True)
        debs = list(Path(tmp).glob("asterisk-core-sounds-en_*.deb"))
        if r.returncode != 0 or not debs:
            return None
        subprocess.run(["dpkg-deb", "-x", str(debs[0]), str(Path(tmp) / "x")], check=True)
        gz = next((Path(tmp) / "x").rglob("core-sounds-en.txt*"))
        import gzip

        data = gzip.decompress(gz.read_bytes()) if gz.suffix == ".gz" else gz.read_bytes()
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmpf = dest.with_suffix(".part")
        tmpf.write_bytes(data)
        tmpf.replace(dest)
    return dest


def transcripts(*, full: bool = True) -> dict[str, str]:
    """Development transcripts: the whole set from the Debian package when ``full`` and it can
    be had, else the committed lines."""
    src = full_transcript_file() if full else None
    text = (src or COMMITTED).read_text(encoding="utf-8")
    return parse_transcripts(text)


_UNITS = "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen sixteen seventeen eighteen nineteen".split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()


def number_words(n: int) -> list[str]:
    """English words of 0 <= n < 1000."""
    if n < 20:
        return [_UNITS[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_UNITS[n % 10]] if n % 10 else [])
    return [_UNITS[n // 100], "hundred"] + (number_words(n % 100) if n % 100 else [])


def words_of(text: str) -> list[str]:
    """What a speaker says for a prompt's text: lower case, no stage directions
    (``<beep>``, ``(note: ...)``), digits and keypad symbols spoken."""
    s = re.sub(r"<[^>]*>|\([^)]*\)", " ", text)
    s = s.replace("*", " star ").replace("#", " pound ")
    s = re.sub(r"(\d+)", lambda m: " " + " ".join(number_words(int(m.group(1)))) + " ", s) if re.search(r"\d", s) else s
    s = s.lower().replace("-", " ")
    return [w.strip("'") for w in re.findall(r"[a-z']+", s) if w.strip("'")]


# -- clips ---------------------------------------------------------------------------------


@dataclass
class Phone:
    start: float  # s
    end: float  # s
    name: str  # ARPAbet without stress (SIL for silence)


@dataclass
class Clip:
    name: str
    path: Path
    words: list[str]
    samples: np.ndarray  # float32 mono at samplerate
    samplerate: int
    phones: list[Phone]

    @property
    def duration(self) -> float:
        return len(self.samples) / self.samplerate


def dev_files() -> list[tuple[str, Path]]:
    """(name, path) of every development recording that exists here."""
    out: list[tuple[str, Path]] = []
    if ASTERISK_DIR.is_dir():
        for pat in DEV_PATTERNS:
            for p in sorted(ASTERISK_DIR.glob(pat + ".wav")):
                out.append((p.relative_to(ASTERISK_DIR).with_suffix("").as_posix(), p))
    if ALSA_DIR.is_dir():
        for p in sorted(ALSA_DIR.glob("*.wav")):
            out.append(("alsa/" + p.stem, p))
    return out


def alsa_words(stem: str) -> list[str]:
    """alsa-utils' channel prompts say their file name: Front_Left → "front left"."""
    return [w.lower() for w in stem.split("_")]


def to_16k(y: np.ndarray, sr: int) -> np.ndarray:
    """Deterministic resampling to 16 kHz (polyphase, no dither)."""
    from scipy.signal import resample_poly

    if sr == ALIGN_SR:
        return y.astype(np.float32)
    g = math.gcd(ALIGN_SR, sr)
    return resample_poly(y, ALIGN_SR // g, sr // g).astype(np.float32)


def _decoder():
    from pocketsphinx import Decoder

    # Wide beams: near-exhaustive Viterbi (the default beams lose some espeak-ng utterances).
    return Decoder(samprate=float(ALIGN_SR), loglevel="FATAL", bestpath=False, beam=1e-300, wbeam=1e-300, pbeam=1e-300, maxhmmpf=-1)


@lru_cache(maxsize=1)
def _dictionary():
    return _decoder()


def known_word(word: str) -> bool:
    return _dictionary().lookup_word(word) is not None


def align(y16: np.ndarray, words: list[str]) -> list[Phone]:
    """Forced alignment of ``words`` to 16 kHz audio: phones with times (10 ms frames)."""
    dec = _decoder()  # a fresh one: a decoder reused after an alignment can fail the next
    pcm = (np.clip(y16, -1.0, 1.0) * 32767.0).astype(np.int16).tobytes()
    dec.set_align_text(" ".join(words))
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    if dec.hyp() is None:  # also computes the word segmentation that set_alignment needs
        raise RuntimeError("the words could not be aligned to the audio")
    dec.set_alignment()
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    out: list[Phone] = []
    for w in dec.get_alignment():
        for ph in w:
            name = re.sub(r"\d", "", ph.name.upper())
            out.append(Phone(ph.start / RATE, (ph.start + ph.duration) / RATE, name))
    return out


TRUTH_VERSION = 1


def _cached_align(path: Path, y: np.ndarray, sr: int, words: list[str]) -> list[Phone]:
    """:func:`align`, cached on disk by the recording's bytes and the words (the wide-beam
    alignment is slow; the truth does not change)."""
    import hashlib
    import json

    key = hashlib.sha256(path.read_bytes() + " ".join(words).encode() + f"v{TRUTH_VERSION}".encode()).hexdigest()
    entry = cache_dir() / "truth" / f"{key}.json"
    try:
        return [Phone(*p) for p in json.loads(entry.read_text())]
    except (OSError, ValueError, TypeError):
        pass
    try:
        phones = align(to_16k(y, sr), words)
    except RuntimeError:
        phones = []
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = entry.with_suffix(".part")
        tmp.write_text(json.dumps([(p.start, p.end, p.name) for p in phones]))
        tmp.replace(entry)
    except OSError:
        pass
    return phones


def load_clip(name: str, path: Path, words: list[str]) -> Clip | None:
    """A recording with its aligned phones (None when a word is not in the dictionary or
    alignment fails)."""
    import soundfile as sf

    if not words or not all(known_word(w) for w in words):
        return None
    y, sr = sf.read(str(path), dtype="float32", always_2d=False)
    if y.ndim == 2:
        y = y.mean(axis=1)
    phones = _cached_align(path, y, sr, words)
    if not phones:
        return None
    return Clip(name=name, path=path, words=words, samples=y, samplerate=sr, phones=phones)


def dev_set(*, full: bool = True, names: list[str] | None = None) -> tuple[list[Clip], list[str]]:
    """The development clips with their truth, and the names skipped (with why)."""
    tx = transcripts(full=full)
    clips: list[Clip] = []
    skipped: list[str] = []
    for name, path in dev_files():
        if names is not None and name not in names:
            continue
        if name.startswith("alsa/"):
            words = alsa_words(name[5:])
            if words == ["noise"]:
                continue  # Noise.wav is a noise test signal, not speech
        elif name in tx:
            words = words_of(tx[name])
        else:
            skipped.append(f"{name}: no transcript")
            continue
        clip = load_clip(name, path, words)
        if clip is None:
            oov = [w for w in words if not known_word(w)]
            skipped.append(f"{name}: " + (f"not in the dictionary: {' '.join(oov)}" if oov else "no alignment"))
            continue
        clips.append(clip)
    return clips, skipped
