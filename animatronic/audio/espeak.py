"""Speech with known phoneme timing, from the espeak-ng library (``libespeak-ng.so.1``).

espeak-ng reports a phoneme event with the sample position at which each phoneme starts,
so speech made here comes with an exact answer: the tests check the mouth tracks against
it, the benchmark uses it as stand-in speech, and ``shows/life_of_pi.wav`` was made with it.

libespeak-ng keeps synthesis state between calls that no API call resets, so each synthesis
runs in a fresh process (``_espeak_child.py``): the same arguments give the same audio.
"""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animatronic.errors import UserError

__all__ = ["Speech", "synthesize", "espeak_available"]

_CHILD = Path(__file__).with_name("_espeak_child.py")
_FAILED = 3  # _espeak_child.FAILED: the message on its stderr is for the user


@dataclass(frozen=True)
class Speech:
    """Synthesised speech and its phonemes.

    Attributes
    ----------
    samples : np.ndarray, shape=(n,), dtype=int16
        Mono audio at ``samplerate``.
    samplerate : int
        22 050 Hz for espeak-ng's voices.
    starts : np.ndarray, shape=(m,), dtype=int64
        Sample at which each phoneme starts.
    phonemes : list of str
        espeak-ng phoneme mnemonics (``"m"``, ``"aI"``, ``"_:"`` for pauses, ...).
    """

    samples: np.ndarray
    samplerate: int
    starts: np.ndarray
    phonemes: list[str]

    @property
    def duration(self) -> float:
        return len(self.samples) / self.samplerate

    def intervals(self) -> list[tuple[float, float, str]]:
        """``(start s, end s, phoneme)`` for each phoneme; each ends where the next starts."""
        ends = np.append(self.starts[1:], len(self.samples))
        sr = self.samplerate
        return [(s / sr, e / sr, p) for s, e, p in zip(self.starts.tolist(), ends.tolist(), self.phonemes)]


def _run(request: dict[str, object]) -> bytes:
    """Run one request in a fresh ``_espeak_child`` process and return its stdout."""
    # -I -S: standard library only (fast start, no user site, cwd not on the path).
    try:
        done = subprocess.run([sys.executable, "-I", "-S", str(_CHILD)], input=json.dumps(request).encode(),
                              capture_output=True, check=False)
    except OSError as exc:  # pragma: no cover - the interpreter itself cannot start
        raise UserError(f"could not start espeak-ng synthesis: {exc}") from None
    if done.returncode == _FAILED:
        raise UserError(done.stderr.decode("utf-8", "replace").strip())
    if done.returncode != 0:
        tail = done.stderr.decode("utf-8", "replace").strip().splitlines()[-1:] or [f"status {done.returncode}"]
        raise UserError(f"espeak-ng synthesis failed: {tail[0]}")
    return done.stdout


@functools.cache
def espeak_available() -> bool:
    """Whether the espeak-ng library can be loaded and initialised."""
    try:
        _run({"probe": True})
    except UserError:
        return False
    return True


@functools.lru_cache(maxsize=16)
def _synthesize(text: str, voice: str, wpm: int, pitch: int, ssml: bool) -> tuple[int, tuple[int, ...], tuple[str, ...], bytes]:
    out = _run({"text": text, "voice": voice, "wpm": wpm, "pitch": pitch, "ssml": ssml})
    line, _, samples = out.partition(b"\n")
    head = json.loads(line)
    return int(head["rate"]), tuple(head["starts"]), tuple(head["phonemes"]), samples


def synthesize(text: str, *, voice: str = "en-us", wpm: int = 165, pitch: int = 50, ssml: bool = False) -> Speech:
    """Speak ``text`` with espeak-ng and return the audio with its phoneme starts.

    The same arguments give the same samples, bit for bit, whatever was spoken before: each
    synthesis runs in a fresh process (libespeak-ng's state carries over between calls in
    one process and no API call resets it; see ``_espeak_child``). The last few results
    are kept, so asking again is free.

    Parameters
    ----------
    text : str
        What to say (plain text, UTF-8).
    voice : str
        espeak-ng voice name, e.g. ``"en-us"``, ``"en-gb"``, ``"en-us+m3"``.
    wpm : int
        Speaking rate in words per minute.
    pitch : int
        Base pitch, 0..100.
    ssml : bool
        ``text`` is SSML (``<speak>... <break time="1s"/> ...</speak>``).

    Raises
    ------
    UserError
        The library is missing or the voice is unknown.
    """
    rate, starts, names, raw = _synthesize(text, voice, int(wpm), int(pitch), bool(ssml))
    # Fresh arrays every call: a caller may change its copy.
    samples = np.frombuffer(raw, dtype=np.int16).copy()
    return Speech(samples=samples, samplerate=rate, starts=np.array(starts, dtype=np.int64), phonemes=list(names))
