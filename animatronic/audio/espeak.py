"""Speech with known phoneme timing, from the espeak-ng library (``libespeak-ng.so.1``).

espeak-ng reports a phoneme event with the sample position at which each phoneme starts,
so speech made here comes with an exact answer: the tests check the mouth tracks against
it, the benchmark uses it as stand-in speech, and ``shows/life_of_pi.wav`` was made with it.

The library keeps global state, so every call holds one process-wide lock.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading
from dataclasses import dataclass

import numpy as np

from animatronic.errors import UserError

__all__ = ["Speech", "synthesize", "espeak_available"]

_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_PHONEME_EVENTS = 0x0001
_EVENT_LIST_TERMINATED = 0
_EVENT_PHONEME = 7
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_SSML = 0x10
_PARAM_RATE = 1
_PARAM_PITCH = 3


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),
        ("sample", ctypes.c_int),
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_rate = 0
# Filled by the callback during one synthesis (under _lock).
_chunks: list[np.ndarray] = []
_events: list[tuple[int, str]] = []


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


@_CALLBACK
def _synth_callback(wav, numsamples, events):  # pragma: no cover - called from C
    if numsamples > 0 and wav:
        _chunks.append(np.ctypeslib.as_array(wav, shape=(numsamples,)).copy())
    i = 0
    while events[i].type != _EVENT_LIST_TERMINATED:
        ev = events[i]
        if ev.type == _EVENT_PHONEME:
            _events.append((int(ev.sample), ev.id.string.decode("ascii", "replace")))
        i += 1
    return 0


def _load() -> ctypes.CDLL:
    global _lib, _rate
    if _lib is not None:
        return _lib
    name = ctypes.util.find_library("espeak-ng") or "libespeak-ng.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        raise UserError("espeak-ng's library (libespeak-ng.so.1) is not installed; on Debian: apt-get install espeak-ng") from None
    lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
    lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
    lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.espeak_Synth.argtypes = [
        ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint, ctypes.c_uint,
        ctypes.POINTER(ctypes.c_uint), ctypes.c_void_p,
    ]
    rate = lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0, None, _INITIALIZE_PHONEME_EVENTS)
    if rate <= 0:
        raise UserError("espeak-ng failed to initialise (is espeak-ng-data installed?)")
    lib.espeak_SetSynthCallback(_synth_callback)
    _lib, _rate = lib, rate
    return lib


def espeak_available() -> bool:
    """Whether the espeak-ng library can be loaded."""
    try:
        with _lock:
            _load()
    except UserError:
        return False
    return True


def synthesize(text: str, *, voice: str = "en-us", wpm: int = 165, pitch: int = 50, ssml: bool = False) -> Speech:
    """Speak ``text`` with espeak-ng and return the audio with its phoneme starts.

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
    with _lock:
        lib = _load()
        if lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise UserError(f"espeak-ng has no voice {voice!r}")
        lib.espeak_SetParameter(_PARAM_RATE, int(wpm), 0)
        lib.espeak_SetParameter(_PARAM_PITCH, int(pitch), 0)
        _chunks.clear()
        _events.clear()
        data = text.encode("utf-8") + b"\0"
        err = lib.espeak_Synth(data, len(data), 0, _POS_CHARACTER, 0, _CHARS_UTF8 | (_SSML if ssml else 0), None, None)
        if err != 0:
            raise UserError(f"espeak-ng could not speak the text (error {err})")
        samples = np.concatenate(_chunks) if _chunks else np.zeros(0, np.int16)
        events = list(_events)
        _chunks.clear()
        _events.clear()
    starts = np.array([s for s, _ in events], dtype=np.int64)
    names = [p for _, p in events]
    return Speech(samples=samples.astype(np.int16), samplerate=_rate, starts=starts, phonemes=names)
