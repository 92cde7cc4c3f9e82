"""Feature and phone cache, keyed by the audio's content hash and the analysis version.

A second run on the same audio loads a small ``.npz`` file instead of analysing again.
The cache lives in ``$ANIMATRONIC_CACHE`` or ``~/.cache/animatronic``; deleting it is
always safe. A cache that cannot be written (read-only home, full disk) only costs time.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from animatronic.audio.features import COLUMNS, FEATURE_VERSION, Features, features_from_file
from animatronic.audio.load import Progress, audio_hash
from animatronic.errors import UserError

if TYPE_CHECKING:
    from animatronic.audio.align import Alignment

__all__ = ["cache_dir", "cached_features", "cached_phones", "cached_alignment", "clear_memo"]

PHONES_VERSION = 1
ALIGN_VERSION = 2

#: Recognised phones: ``(starts s, ends s, phones)``.
Phones = tuple[np.ndarray, np.ndarray, list[str]]

# In-process memos (one per kind, so each keeps its type): the editor and `play` re-render
# often; this keeps it instant.
_features_memo: dict[str, Features] = {}
_phones_memo: dict[str, Phones] = {}
_align_memo: dict[str, Alignment] = {}


def cache_dir() -> Path:
    """``$ANIMATRONIC_CACHE`` if set, else ``~/.cache/animatronic``."""
    env = os.environ.get("ANIMATRONIC_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "animatronic"


def clear_memo() -> None:
    """Forget what this process has loaded (the files stay)."""
    _features_memo.clear()
    _phones_memo.clear()
    _align_memo.clear()


def _entry(kind: str, key: str) -> Path:
    return cache_dir() / kind / key[:2] / f"{key}.npz"


def _save(path: Path, arrays: dict[str, np.ndarray]) -> None:
    from animatronic.fileio import atomic_write

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, "wb", staged=False) as fh:  # at once, whatever the command's outputs do
            np.savez(fh, allow_pickle=False, **arrays)  # arrays only; loaded with allow_pickle=False
    except (OSError, UserError):
        pass  # no cache, just slower next time


def _load(path: Path) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, EOFError):
        return None  # missing or damaged: recompute


def cached_features(path: str | os.PathLike[str], *, progress: Progress | None = None, use_cache: bool = True) -> Features:
    """Features of an audio file, from the cache when the same audio was analysed before.

    Parameters
    ----------
    path : path-like
        The audio file.
    progress : callable, optional
        ``progress(seconds_done, seconds_total)`` while analysing (not called on a hit).
    use_cache : bool
        False to analyse again and refresh the cache entry.
    """
    key = f"{audio_hash(path)}-f{FEATURE_VERSION}"
    if use_cache and key in _features_memo:
        return _features_memo[key]
    entry = _entry("features", key)
    data = _load(entry) if use_cache else None
    # An entry without every column (another version that used the same number, a branch
    # of the code) is recomputed, never half-used.
    if data is not None and "meta" in data and set(data) == {*COLUMNS, "meta"}:
        meta = json.loads(str(data.pop("meta")))
        f = Features(
            columns={k: v for k, v in data.items()}, rate=meta["rate"], duration=meta["duration"],
            speech_db=meta["speech_db"], hf_vowel_db=meta["hf_vowel_db"], warnings=meta["warnings"],
        )
    else:
        f = features_from_file(path, progress=progress)
        meta = {"rate": f.rate, "duration": f.duration, "speech_db": f.speech_db, "hf_vowel_db": f.hf_vowel_db, "warnings": f.warnings}
        _save(entry, {**f.columns, "meta": np.array(json.dumps(meta))})
    _features_memo[key] = f
    return f


def cached_phones(
    path: str | os.PathLike[str], *, engine: str = "pocketsphinx", progress: Progress | None = None, use_cache: bool = True
) -> Phones:
    """Recognised phones of an audio file: ``(starts s, ends s, phones)`` (cached).

    Only ``engine="pocketsphinx"`` exists (see :func:`animatronic.audio.phonemes.recognise_phones`).
    """
    from animatronic.audio.phonemes import recognise_phones

    key = f"{audio_hash(path)}-{engine}{PHONES_VERSION}"
    if use_cache and key in _phones_memo:
        return _phones_memo[key]
    entry = _entry("phones", key)
    data = _load(entry) if use_cache else None
    if data is not None and {"starts", "ends", "phones"} <= set(data):
        out = (data["starts"], data["ends"], [str(p) for p in data["phones"]])
    else:
        out = recognise_phones(path, progress=progress)
        _save(entry, {"starts": out[0], "ends": out[1], "phones": np.array(out[2], dtype=str)})
    _phones_memo[key] = out
    return out


def cached_alignment(
    audio: str | os.PathLike[str], transcript: str | os.PathLike[str], *, progress: Progress | None = None, use_cache: bool = True
) -> Alignment:
    """Forced alignment of a transcript file to an audio file (cached by both hashes).

    Returns
    -------
    animatronic.audio.align.Alignment

    Raises
    ------
    UserError
        A missing, empty or binary transcript; pocketsphinx missing.
    """
    from animatronic.audio.align import AlignedWord, Alignment, align_transcript, read_transcript, transcript_hash

    text = read_transcript(transcript)
    key = f"{audio_hash(audio)}-{transcript_hash(transcript)}-a{ALIGN_VERSION}"
    if use_cache and key in _align_memo:
        return _align_memo[key]
    entry = _entry("align", key)
    data = _load(entry) if use_cache else None
    if data is not None and {"starts", "ends", "phones", "words", "word_times", "aligned", "guessed", "failed"} <= set(data):
        times = data["word_times"].reshape(-1, 2)
        out = Alignment(
            words=[AlignedWord(str(w), float(a), float(b), bool(ok)) for w, (a, b), ok in zip(data["words"], times, data["aligned"])],
            starts=data["starts"], ends=data["ends"], phones=[str(p) for p in data["phones"]], guessed=[str(g) for g in data["guessed"]],
            failed=[(float(a), float(b)) for a, b in data["failed"].reshape(-1, 2)],
        )
    else:
        out = align_transcript(audio, text, progress=progress)
        _save(entry, {
            "starts": out.starts, "ends": out.ends, "phones": np.array(out.phones, dtype=str),
            "words": np.array([w.word for w in out.words], dtype=str),
            "word_times": np.array([(w.start, w.end) for w in out.words], float).reshape(-1, 2),
            "aligned": np.array([w.aligned for w in out.words], bool), "guessed": np.array(out.guessed, dtype=str),
            "failed": np.array(out.failed, float).reshape(-1, 2),
        })
    _align_memo[key] = out
    return out
