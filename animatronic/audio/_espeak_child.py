"""One espeak-ng synthesis in a fresh process: ``python -I -S _espeak_child.py`` (run by espeak.py).

libespeak-ng keeps synthesis state in C statics that no API call resets (the glottal phase,
the pitch flutter index, libc ``rand()`` for breath noise, ...): the same text and voice
spoken twice in one process differ by ~1000 samples, and each call's audio depends on what
was spoken before. The first synthesis after ``espeak_Initialize`` in a new process is the
same every time, so every call gets its own process. Standard library only, so that the
process starts in a few tens of milliseconds.

Protocol: a JSON request on stdin ``{"text", "voice", "wpm", "pitch", "ssml"}``; on success,
stdout is one JSON line ``{"rate", "starts", "phonemes"}`` followed by the samples (int16,
native byte order); on failure, exit status 3 and one line on stderr.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import sys
from array import array

_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_PHONEME_EVENTS = 0x0001
_EVENT_LIST_TERMINATED = 0
_EVENT_PHONEME = 7
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_SSML = 0x10
_PARAM_RATE = 1
_PARAM_PITCH = 3

#: Exit status for a failure the parent reports as a UserError (the message is on stderr).
FAILED = 3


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

_samples = array("h")
_events: list[tuple[int, str]] = []


@_CALLBACK
def _synth_callback(wav, numsamples, events):  # type: ignore[no-untyped-def]  # pragma: no cover - called from C
    if numsamples > 0 and wav:
        _samples.frombytes(ctypes.string_at(wav, 2 * numsamples))
    i = 0
    while events[i].type != _EVENT_LIST_TERMINATED:
        ev = events[i]
        if ev.type == _EVENT_PHONEME:
            _events.append((int(ev.sample), ev.id.string.decode("ascii", "replace")))
        i += 1
    return 0


def _fail(message: str) -> None:
    sys.stderr.write(message + "\n")
    sys.exit(FAILED)


def main() -> None:
    """Read one request from stdin, synthesise it, write the answer to stdout."""
    req = json.loads(sys.stdin.read())
    name = ctypes.util.find_library("espeak-ng") or "libespeak-ng.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        _fail("espeak-ng's library (libespeak-ng.so.1) is not installed; on Debian: apt-get install espeak-ng")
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
        _fail("espeak-ng failed to initialise (is espeak-ng-data installed?)")
    if req.get("probe"):
        return
    lib.espeak_SetSynthCallback(_synth_callback)
    voice = str(req["voice"])
    if lib.espeak_SetVoiceByName(voice.encode()) != 0:
        _fail(f"espeak-ng has no voice {voice!r}")
    lib.espeak_SetParameter(_PARAM_RATE, int(req["wpm"]), 0)
    lib.espeak_SetParameter(_PARAM_PITCH, int(req["pitch"]), 0)
    data = str(req["text"]).encode("utf-8") + b"\0"
    flags = _CHARS_UTF8 | (_SSML if req.get("ssml") else 0)
    err = lib.espeak_Synth(data, len(data), 0, _POS_CHARACTER, 0, flags, None, None)
    if err != 0:
        _fail(f"espeak-ng could not speak the text (error {err})")
    head = {"rate": rate, "starts": [s for s, _ in _events], "phonemes": [p for _, p in _events]}
    out = sys.stdout.buffer
    out.write(json.dumps(head).encode("ascii") + b"\n")
    out.write(_samples.tobytes())
    out.flush()


if __name__ == "__main__":
    main()
