"""Transcript alignment: the artist's script placed on the audio, word by word and phone by phone.

``new --transcript FILE`` (and ``regen --transcript FILE``) give the words that were said;
pocketsphinx's forced alignment (its English acoustic model and dictionary, offline) finds
where each word and each of its phones lies in the audio. Words missing from the dictionary
get phones from letter rules. The phones become mouth classes like every other source
(:func:`animatronic.audio.phonemes.intervals_to_frames`), so the generators do not care
where the classes came from.

A transcript that does not match the audio is not an error: the words that could not be
aligned are reported with their times, and the mouth there comes from the audio features.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from animatronic.errors import UserError

__all__ = ["AlignedWord", "Alignment", "read_transcript", "transcript_hash", "transcript_words", "letter_phones", "align_transcript"]

#: At most this many characters of transcript (a two-hour show has ~100 000).
MAX_CHARS = 2_000_000


@dataclass(frozen=True)
class AlignedWord:
    """One transcript word and where it was found (seconds); ``aligned`` is False when the
    audio did not fit it (the times are then where the aligner squeezed it)."""

    word: str
    start: float
    end: float
    aligned: bool = True


@dataclass
class Alignment:
    """Words and phones of a transcript on the audio's clock.

    Attributes
    ----------
    words : list of AlignedWord
        In transcript order.
    starts, ends : np.ndarray, shape=(k,)
        Seconds of each aligned phone.
    phones : list of str
        ARPAbet phones (no stress digits); ``SIL`` for silence.
    guessed : list of str
        Words that were not in the dictionary (phones from letter rules).
    """

    words: list[AlignedWord]
    starts: np.ndarray
    ends: np.ndarray
    phones: list[str]
    guessed: list[str] = field(default_factory=list)

    def unaligned_spans(self) -> list[tuple[float, float, str]]:
        """Runs of consecutive unaligned words: ``(start s, end s, "the words")``."""
        out: list[tuple[float, float, str]] = []
        run: list[AlignedWord] = []
        for w in [*self.words, None]:
            if w is not None and not w.aligned:
                run.append(w)
                continue
            if run:
                out.append((run[0].start, run[-1].end, " ".join(x.word for x in run)))
                run = []
        return out


# -- the transcript -----------------------------------------------------------------------


def read_transcript(path: str | os.PathLike[str]) -> str:
    """The text of a transcript file (UTF-8).

    Raises
    ------
    UserError
        Missing, a folder, binary (NUL bytes or not UTF-8), too large, or without a single
        word; naming the file.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise UserError("transcript not found", file=p) from None
    except IsADirectoryError:
        raise UserError("is a folder, expected a transcript (a text file of what is said)", file=p) from None
    except OSError as exc:
        raise UserError(f"cannot read the transcript: {exc.strerror}", file=p) from None
    if b"\0" in data:
        raise UserError("not a text file (expected a transcript: the words that are said, as plain text)", file=p)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(f"not a UTF-8 text file (byte {exc.start}); expected a transcript as plain text", file=p) from None
    if len(text) > MAX_CHARS:
        raise UserError(f"transcript is {len(text)} characters long; at most {MAX_CHARS} are read", file=p)
    if not transcript_words(text):
        raise UserError("transcript has no words (expected the words that are said, as plain text)", file=p)
    return text


def transcript_hash(path: str | os.PathLike[str]) -> str:
    """SHA-256 of the transcript file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


_UNITS = "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen sixteen seventeen eighteen nineteen".split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()


def _number(n: int) -> list[str]:
    """English words of a whole number (digit by digit from 10 000 on)."""
    if n < 20:
        return [_UNITS[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_UNITS[n % 10]] if n % 10 else [])
    if n < 1000:
        return [_UNITS[n // 100], "hundred"] + (_number(n % 100) if n % 100 else [])
    if n < 10_000:
        return _number(n // 1000) + ["thousand"] + (_number(n % 1000) if n % 1000 else [])
    return [_UNITS[int(d)] for d in str(n)]


def transcript_words(text: str) -> list[str]:
    """The spoken words of a transcript: lower case, numbers spelled out, ``&`` → "and",
    hyphenated words split; bracketed stage directions (``[laughs]``, ``<beep>``) dropped;
    other punctuation ignored."""
    s = re.sub(r"\[[^\]]*\]|<[^>]*>", " ", text)
    s = s.replace("&", " and ").replace("%", " percent ")
    s = re.sub(r"\d+", lambda m: " " + " ".join(_number(int(m.group()))) + " ", s)
    s = s.lower().replace("’", "'").replace("-", " ")
    return [w.strip("'") for w in re.findall(r"[^\W\d_]+(?:'[^\W\d_]+)*", s) if w.strip("'")]


# -- letter rules for words the dictionary lacks ---------------------------------------------

# Longest spellings first; a rough English grapheme → ARPAbet table (enough for a mouth:
# the jaw needs vowels and closures in about the right places, not exact phonemes).
_LETTERS: list[tuple[str, list[str]]] = sorted(
    [
        ("tch", ["CH"]), ("sch", ["S", "K"]), ("igh", ["AY"]), ("ough", ["AO"]), ("tion", ["SH", "AH", "N"]),
        ("sh", ["SH"]), ("ch", ["CH"]), ("th", ["TH"]), ("ph", ["F"]), ("wh", ["W"]), ("ng", ["NG"]), ("ck", ["K"]),
        ("qu", ["K", "W"]), ("gh", ["G"]), ("kn", ["N"]), ("wr", ["R"]), ("mb", ["M"]),
        ("ee", ["IY"]), ("ea", ["IY"]), ("oo", ["UW"]), ("ou", ["AW"]), ("ow", ["OW"]), ("oi", ["OY"]), ("oy", ["OY"]),
        ("ai", ["EY"]), ("ay", ["EY"]), ("au", ["AO"]), ("aw", ["AO"]), ("ie", ["IY"]), ("ei", ["EY"]), ("ue", ["UW"]),
        ("ar", ["AA", "R"]), ("er", ["ER"]), ("ir", ["ER"]), ("ur", ["ER"]), ("or", ["AO", "R"]),
        ("a", ["AE"]), ("e", ["EH"]), ("i", ["IH"]), ("o", ["AA"]), ("u", ["AH"]), ("y", ["IY"]),
        ("b", ["B"]), ("c", ["K"]), ("d", ["D"]), ("f", ["F"]), ("g", ["G"]), ("h", ["HH"]), ("j", ["JH"]),
        ("k", ["K"]), ("l", ["L"]), ("m", ["M"]), ("n", ["N"]), ("p", ["P"]), ("q", ["K"]), ("r", ["R"]),
        ("s", ["S"]), ("t", ["T"]), ("v", ["V"]), ("w", ["W"]), ("x", ["K", "S"]), ("z", ["Z"]),
    ],
    key=lambda kv: -len(kv[0]),
)


def letter_phones(word: str) -> list[str]:
    """ARPAbet phones of a word from spelling rules (for words not in the dictionary)."""
    w = re.sub(r"[^a-z]", "", word.lower())
    if len(w) > 3 and w.endswith("e") and w[-2] not in "aeiouy":
        w = w[:-1]  # a silent final e: "stone", "cave"
    out: list[str] = []
    i = 0
    while i < len(w):
        for spelling, phones in _LETTERS:
            if w.startswith(spelling, i):
                if not (out and phones == out[-len(phones) :] and len(spelling) == 1 and spelling not in "aeiouy"):
                    out += phones  # double consonants ("ll", "tt") are one sound
                i += len(spelling)
                break
        else:
            i += 1
    return out or ["AH"]


# -- alignment ---------------------------------------------------------------------------


def _decoder(**beams: float):
    try:
        from pocketsphinx import Decoder
    except ImportError:
        raise UserError("--transcript needs the pocketsphinx package: pip install 'animatronic[phonemes]'") from None
    from animatronic.audio.load import ANALYSIS_SR

    return Decoder(samprate=float(ANALYSIS_SR), loglevel="FATAL", bestpath=False, **beams)


def _pcm(path: str | os.PathLike[str], progress) -> tuple[bytes, float]:
    """The audio as 16 kHz mono int16 bytes (2 bytes a sample: 230 MB for two hours)."""
    from animatronic.audio.load import ANALYSIS_SR, stream_audio

    parts = [(np.clip(b, -1.0, 1.0) * 32767.0).astype(np.int16) for b in stream_audio(path, block_s=30.0, progress=progress)]
    pcm = np.concatenate(parts) if parts else np.zeros(0, np.int16)
    return pcm.tobytes(), len(pcm) / ANALYSIS_SR


def _run(dec, pcm: bytes, text: str) -> list | None:
    """Two passes: words (forced alignment), then their phones; None if the words do not fit.
    Returns ``[(word, start frame, frames, score, [(phone, start frame, frames)])]``."""
    dec.set_align_text(text)
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    if dec.hyp() is None:  # also computes the word segmentation that set_alignment needs
        return None
    try:
        dec.set_alignment()
    except RuntimeError:
        return None
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    try:
        al = dec.get_alignment()
    except RuntimeError:
        return None
    # Copy out while the alignment lives (its entries point into it).
    return [(w.name, w.start, w.duration, w.score, [(p.name, p.start, p.duration) for p in w]) for w in al]


#: Three HMM states a phone: a word the aligner gave no more time than that (its minimum,
#: 10 ms a state) was squeezed in where the audio has no room for it, not heard.
_MIN_FRAMES_PER_PHONE = 3


def align_transcript(path: str | os.PathLike[str], text: str, *, progress=None) -> Alignment:
    """Forced alignment of a transcript to an audio file.

    Parameters
    ----------
    path : path-like
        The audio (anything :func:`animatronic.audio.load.stream_audio` reads).
    text : str
        The transcript (see :func:`transcript_words`).
    progress : callable, optional
        ``progress(seconds_done, seconds_total)`` while the audio is read.

    Returns
    -------
    Alignment
        Every transcript word, aligned or not; phones of the aligned ones.

    Raises
    ------
    UserError
        pocketsphinx is not installed, or the transcript has no words.
    """
    words = transcript_words(text)
    if not words:
        raise UserError("transcript has no words")
    pcm, duration = _pcm(path, progress)
    dec = _decoder()
    guessed = []
    for w in dict.fromkeys(words):
        if dec.lookup_word(w) is None:
            guessed.append(w)
            dec.add_word(w, " ".join(letter_phones(w)), True)
    result = _run(dec, pcm, " ".join(words))
    if result is None:
        # Wider beams cost time but find a path where the narrow ones lost it.
        wide = _decoder(beam=1e-100, wbeam=1e-80, pbeam=1e-100)
        for w in guessed:
            wide.add_word(w, " ".join(letter_phones(w)), True)
        result = _run(wide, pcm, " ".join(words))
    if result is None:
        return Alignment(
            words=[AlignedWord(w, 0.0, duration, aligned=False) for w in words],
            starts=np.zeros(0), ends=np.zeros(0), phones=[], guessed=guessed,
        )
    return _collect(result, words, guessed)


def _collect(result: list, words: list[str], guessed: list[str]) -> Alignment:
    frame = 0.01
    entries = []  # (word, start frame, frames, score, [(phone, start frame, frames)])
    for wname, start, n, score, wphones in result:
        name = re.sub(r"\(\d+\)$", "", wname)
        phones = [(re.sub(r"\d", "", pn.upper()), ps, pd) for pn, ps, pd in wphones]
        entries.append((name, start, n, score, phones))
    out_words: list[AlignedWord] = []
    starts, ends, names = [], [], []
    k = 0
    for name, s0, n, _, phones in entries:
        if name in ("<sil>", "<s>", "</s>", "[NOISE]"):
            starts.append(s0 * frame)
            ends.append((s0 + n) * frame)
            names.append("SIL")
            continue
        ok = n > _MIN_FRAMES_PER_PHONE * max(len(phones), 1)
        word = words[k] if k < len(words) else name
        out_words.append(AlignedWord(word, s0 * frame, (s0 + n) * frame, aligned=ok))
        k += 1
        if ok:
            for ph, ps, pn in phones:
                starts.append(ps * frame)
                ends.append((ps + pn) * frame)
                names.append(ph)
    return Alignment(words=out_words, starts=np.array(starts), ends=np.array(ends), phones=names, guessed=guessed)


def transcript_classes(alignment: Alignment, fallback: np.ndarray, *, rate: float) -> np.ndarray:
    """Mouth classes per frame from the aligned phones; where words could not be aligned
    (or outside the alignment), the ``fallback`` classes (from the audio features).

    Parameters
    ----------
    alignment : Alignment
    fallback : np.ndarray, shape=(n,), dtype=int8
    rate : float
        Frames per second.

    Returns
    -------
    np.ndarray, shape=(n,), dtype=int8
    """
    from animatronic.audio.phonemes import intervals_to_frames, phone_class

    n = len(fallback)
    codes = np.array([c if (c := phone_class(p)) is not None else 0 for p in alignment.phones], np.int8)
    cls = intervals_to_frames(alignment.starts, alignment.ends, codes, n=n, rate=rate)
    spans = alignment.unaligned_spans()
    if not len(alignment.phones):
        return fallback.copy()
    if spans:
        starts, ends, _ = zip(*spans)
        gap = intervals_to_frames(np.array(starts), np.array(ends), np.ones(len(spans), np.int8), n=n, rate=rate) > 0
        cls[gap] = fallback[gap]
    return cls
