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
    failed: list[tuple[float, float]] = field(default_factory=list)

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

    # No language model: every search here is a grammar (loading the default one costs
    # 0.4 s of CPU a decoder, and rebuilding its search after add_word as much again).
    return Decoder(samprate=float(ANALYSIS_SR), loglevel="FATAL", bestpath=False, lm=None, **beams)


def _pcm(path: str | os.PathLike[str], progress) -> tuple[bytes, float]:
    """The audio as 16 kHz mono int16 bytes (2 bytes a sample: 230 MB for two hours)."""
    from animatronic.audio.load import ANALYSIS_SR, stream_audio

    parts = [(np.clip(b, -1.0, 1.0) * 32767.0).astype(np.int16) for b in stream_audio(path, block_s=30.0, progress=progress)]
    pcm = np.concatenate(parts) if parts else np.zeros(0, np.int16)
    return pcm.tobytes(), len(pcm) / ANALYSIS_SR


#: The noise floor the aligner hears, under the speech level (dB). Synthetic speech and
#: edited recordings have digital silence (exact zeros: a fifth of espeak-ng's samples), on
#: which pocketsphinx's log-spectral features degenerate: its silence model then explains
#: whole sentences better than the words do, and the alignment stops short or fails
#: (3 of 6 espeak-ng clips found no path at all). Any real room has a floor; this adds one.
_FLOOR_DB = 55.0


def _with_floor(pcm: bytes) -> bytes:
    """The audio with a deterministic noise floor _FLOOR_DB under its speech level (the
    95th percentile of its 10 ms RMS), at least 1 LSB."""
    x = np.frombuffer(pcm, np.int16)
    n = len(x) // 160
    if n == 0:
        return pcm
    rms = np.sqrt(np.mean(x[: n * 160].astype(np.float32).reshape(n, 160) ** 2, axis=1))
    sigma = max(1.0, float(np.percentile(rms, 95)) * 10.0 ** (-_FLOOR_DB / 20.0))
    noise = np.random.default_rng(0).standard_normal(len(x)).astype(np.float32) * sigma
    return np.clip(x + noise, -32768, 32767).astype(np.int16).tobytes()


#: The audio is aligned in chunks cut in the middle of pauses of at least _CUT_PAUSE frames,
#: about every _CHUNK_S seconds (a chunk with no such pause runs on to the next one). On
#: bench/voices.py's 7.4-minute file 6 s chunks put all but 2 of 138 prompts in place
#: (10 s: 41 fell behind after a prompt whose transcript does not match) and cost less.
_CHUNK_S = 6.0
_CUT_PAUSE = 30  # 10 ms frames: 300 ms
#: A chunk's grammar holds the next _WINDOW × (the words its speech predicts) + 8 words
#: (twice as many again when it uses them all).
_WINDOW = 2.0
#: Grammar weights (pocketsphinx raises them to its language weight, 6.5): silence between
#: words, a chunk ending after a word other than its window's last, a transcript word
#: skipped at the start of a chunk (re-synchronising after words the audio lacks).
_SIL_PROB = 0.005
_EXIT_PROB = 0.1
_SKIP_PROB = 0.05
_GARBAGE_PROB = 0.001
_GARBAGE = "[SPEECH]"
#: At most this many transcript words a chunk's grammar may skip at its start.
_MAX_SKIP = 40
_SKIP_WORD = "++skip{}++"
#: A chunk holds at least this share of the words its speech predicts at the file's rate
#: (less 2): the search would rather end early and call the rest silence than place them.
_LEAST = 0.5
#: A chunk's last word is heard if at least this share of its frames is over the pause gate.
_HEARD = 0.3


#: A pause is at least this far (dB) under the speech level.
_PAUSE_UNDER = 6.0


def _pauses(pcm: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Silent 10 ms frames of 16 kHz int16 audio (35 dB under the speech level, or 6 dB over
    the floor), shape=(n,), and the chunk cuts: frame indices at the middle of pauses of at
    least _CUT_PAUSE frames, about every _CHUNK_S seconds; first 0, last n."""
    x = np.frombuffer(pcm, np.int16).astype(np.float32) / 32768.0
    fr = 160
    n = len(x) // fr
    e = 10.0 * np.log10(np.mean(x[: n * fr].reshape(n, fr) ** 2, axis=1) + 1e-10) if n else np.zeros(0)
    ref, floor = (float(np.percentile(e, 95)), float(np.percentile(e, 10))) if n else (0.0, 0.0)
    sil = e < max(ref - 35.0, min(floor + 6.0, ref - _PAUSE_UNDER))
    d = np.diff(np.concatenate(([0], sil.astype(np.int8), [0])))
    cuts = [0]
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        mid = int((a + b) // 2)
        if b - a >= _CUT_PAUSE and a > 0 and b < n and mid - cuts[-1] >= _CHUNK_S * 100 and n - mid >= _CHUNK_S * 50:
            cuts.append(mid)
    cuts.append(max(n, 1))
    return sil, np.array(cuts)


#: Pauses longer than _CUT_PAUSE frames are shortened to that for the decoder (half of it
#: at either edge): there is nothing in them to align, decoding silence costs as much as
#: speech, and over seconds of it a fricative or the silence model drifts (a single word
#: between long silences was stretched over the silence before it).
def _kept_frames(pause: np.ndarray) -> np.ndarray:
    """Indices of the frames the decoder hears: all but the middles of long pauses."""
    keep = np.ones(len(pause), bool)
    d = np.diff(np.concatenate(([0], pause.astype(np.int8), [0])))
    for s0, s1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        if s1 - s0 > _CUT_PAUSE:
            keep[s0 + _CUT_PAUSE // 2 : s1 - _CUT_PAUSE // 2] = False
    return np.flatnonzero(keep)


def _is_word(name: str) -> bool:
    """Whether a decoded entry stands for a transcript word (the garbage word does: one the
    audio did not say), not silence or noise."""
    return name == _GARBAGE or not name.startswith(("<", "["))


def _heard(pause: np.ndarray) -> bool:
    """Whether a word over these frames (True: pause) was heard: mostly over the pause gate
    and no pause of _CUT_PAUSE frames inside it."""
    if len(pause) == 0 or np.mean(~pause) < _HEARD:
        return False
    d = np.diff(np.concatenate(([0], pause.astype(np.int8), [0])))
    return not np.any(np.flatnonzero(d == -1) - np.flatnonzero(d == 1) >= _CUT_PAUSE)


def _decode_chunk(dec, pcm: bytes, window: list[str], *, skip: int, name: str, least: int = 0) -> list | None:
    """One chunk: a grammar search over the next transcript words (``window``), then the
    phone pass on its word segmentation. The grammar: the words in order with silence
    between them, ending after any word (the rest wait for the next chunk) or with none
    (a chunk of breath and noise), and beginning, after a silence, up to ``skip`` words
    in (after a chunk that failed: its words' audio was not where the transcript said). Returns ``(skipped, entries)`` with
    entries like :func:`_run`'s, frames on the chunk's clock; None if no path was found."""
    h = len(window)
    final = h + 1
    trans: list[tuple] = [(j, j + 1, 1.0, w) for j, w in enumerate(window[:-1])]
    trans.append((h - 1, final, 1.0, window[-1]))
    trans += [(j, final, _EXIT_PROB, w) for j, w in enumerate(window[:-1]) if j + 1 >= least]
    if least == 0:
        trans.append((0, final, _EXIT_PROB, "<sil>"))
    trans += [(0, j, _SKIP_PROB**j, _SKIP_WORD.format(j)) for j in range(1, min(skip, h - 1) + 1)]
    if _GARBAGE_PROB > 0:
        trans += [(j, j + 1, _GARBAGE_PROB, _GARBAGE) for j in range(h - 1)] + [(h - 1, final, _GARBAGE_PROB, _GARBAGE)]
    fsg = dec.create_fsg(name, 0, final, trans)
    fsg.add_silence("<sil>", -1, _SIL_PROB)
    dec.add_fsg(name, fsg)
    dec.activate_search(name)
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    if dec.hyp() is None:
        return None
    segs = [(sg.word, sg.start_frame, sg.end_frame) for sg in dec.seg() or ()]
    skipped = next((int(w[6:-2]) for w, _, _ in segs if w.startswith("++skip")), 0)
    try:
        dec.set_alignment()
        dec.start_utt()
        dec.process_raw(pcm, full_utt=True)
        dec.end_utt()
        al = dec.get_alignment()
        entries = [(w.name, w.start, w.duration, w.score, [(p.name, p.start, p.duration) for p in w]) for w in al]
    except RuntimeError:
        # No phone alignment: the words' own times, their dictionary phones spread evenly.
        entries = []
        for w, a, b in segs:
            pron = (dec.lookup_word(w) or "SIL").split() if not w.startswith(("<", "++")) else ["SIL"]
            n = b - a + 1
            edges = a + (np.arange(len(pron) + 1) * n) // len(pron)
            entries.append((w, a, n, 0, [(ph, int(e0), int(e1 - e0)) for ph, e0, e1 in zip(pron, edges[:-1], edges[1:])]))
    return [skipped, [e for e in entries if not e[0].startswith("++skip")]]


def _run(dec, pcm: bytes, words: list[str], *, wide=None, progress=None) -> tuple[list, list[tuple[int, int]]]:
    """Align ``words`` to the audio chunk by chunk (see :func:`align_transcript`).

    Returns
    -------
    entries : list
        ``(word, start frame, frames, score, [(phone, start frame, frames)], transcript
        index)`` on the file's clock, in order; ``<sil>`` between words (index -1). The
        transcript words without an entry were not found.
    failed : list of (start frame, end frame)
        Chunks where no alignment was found (their mouth comes from the features).
    """
    sil, cuts = _pauses(pcm)
    speech = np.concatenate(([0], np.cumsum(~sil)))
    rate = len(words) / max(int(speech[-1]), 1)  # words per frame of speech
    entries: list = []
    failed: list[tuple[int, int]] = []
    w0 = 0
    a = 0
    after_failure = False
    for k in range(len(cuts) - 1):
        b = int(cuts[k + 1])
        last = k == len(cuts) - 2
        if progress is not None:
            progress(a / 100.0, len(sil) / 100.0)
        if w0 >= len(words) or b <= a:
            continue
        est = rate * float(speech[b] - speech[a])
        h = len(words) - w0 if last else min(len(words) - w0, int(_WINDOW * est) + 8)
        keep = _kept_frames(sil[a:b])
        chunk = np.frombuffer(pcm, np.int16)[a * 160 : b * 160].reshape(-1, 160)[keep].tobytes()
        skip = min(_MAX_SKIP, h - 1) if after_failure else 0
        least = 0 if last else min(h, max(0, int(_LEAST * est) - 2))
        while True:
            window = words[w0 : w0 + h]
            got = _decode_chunk(dec, chunk, window, skip=skip, name=f"chunk{k}", least=least)
            if got is None and wide is not None:
                got = _decode_chunk(wide(), chunk, window, skip=skip, name=f"chunk{k}", least=least)
            if got is None:
                break
            used = got[0] + sum(1 for e in got[1] if _is_word(e[0]))
            # Every word of the window used: the chunk may hold more; widen and try again.
            if used < h or w0 + h >= len(words):
                break
            h = min(len(words) - w0, 2 * h)
        if got is None:
            failed.append((a, b))
            a = b
            after_failure = True
            continue
        skipped, ents = got

        def span(s0: int, n: int, keep=keep, a=a) -> tuple[int, int]:
            """(start, frames) on the file's clock of the decoder's frames s0 .. s0 + n."""
            i0 = int(keep[min(s0, len(keep) - 1)])
            i1 = int(keep[min(s0 + max(n, 1), len(keep)) - 1]) + 1
            return a + i0, max(i1 - i0, n and 1)

        ents = [(name, *span(s0, n), sc, ph) for name, s0, n, sc, ph in ents]
        # Back off: words at the end of the chunk that lie in its closing pause were squeezed
        # in there, not heard; they go back to the next chunk, which starts where the last
        # word that was heard ends (so speech the search left uncovered is looked at again).
        kept = [i for i, e in enumerate(ents) if _is_word(e[0])]
        resync = False
        if not last:
            heard = [_heard(sil[ents[i][1] : ents[i][1] + max(ents[i][2], 1)]) for i in kept]
            if False in heard:
                # A word heard after one that was not: the transcript and the audio part
                # here (a word squeezed into a pause or stretched over one), so the next
                # chunk may skip words to find them again. Keep the words before it.
                resync = any(heard[heard.index(False) :])
                kept = kept[: heard.index(False)]
            ents = ents[: kept[-1] + 1] if kept else []
        w = w0 + (skipped if ents else 0)
        for name, s0, n, sc, ph in ents:
            word = _is_word(name)
            entries.append((name, s0, n, sc, [(p, *span(ps, pn)) for p, ps, pn in ph], w if word else -1))
            w += word
        w0 = w
        after_failure = resync
        if kept:
            a = ents[-1][1] + ents[-1][2]
    return entries, failed


def align_transcript(path: str | os.PathLike[str], text: str, *, progress=None) -> Alignment:
    """Forced alignment of a transcript to an audio file.

    Parameters
    ----------
    path : path-like
        The audio (anything :func:`animatronic.audio.load.stream_audio` reads).
    text : str
        The transcript (see :func:`transcript_words`).
    progress : callable, optional
        ``progress(seconds_done, seconds_total)`` while the audio is aligned.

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
    pcm, duration = _pcm(path, None)
    pcm = _with_floor(pcm)
    first = _decoder()
    guessed = [w for w in dict.fromkeys(words) if first.lookup_word(w) is None]

    def ready(dec):
        extra = [(w, " ".join(letter_phones(w))) for w in guessed] + [(_SKIP_WORD.format(j), "SIL") for j in range(1, _MAX_SKIP + 1)]
        for i, (w, pron) in enumerate(extra):
            dec.add_word(w, pron, i == len(extra) - 1)  # the search is rebuilt once, after the last
        return dec

    wide: list = []

    def wider():
        # Wider beams cost time but find a path where the narrow ones lost it: made when a
        # chunk first needs them.
        if not wide:
            wide.append(ready(_decoder(beam=1e-100, wbeam=1e-80, pbeam=1e-100)))
        return wide[0]

    entries, failed = _run(ready(first), pcm, words, wide=wider, progress=progress)
    return _collect(entries, failed, words, guessed, duration)


#: Three HMM states a phone: a word the aligner gave no more time than that (its minimum,
#: 10 ms a state) was squeezed in where the audio has no room for it, not heard.
_MIN_FRAMES_PER_PHONE = 3


#: Seconds from pocketsphinx's ``frame · 10 ms`` to where that frame's time begins on the
#: features' grid: its frame j is the 25.6 ms window from sample 160 j (centre 12.8 ms after
#: j · 10 ms) and stands for the 10 ms around its centre. Without it the mouth is a frame
#: early (espeak-ng's own phoneme times: best lag −10 ms, 0 with it).
_FRAME_OFFSET_S = 0.0078


def _collect(entries: list, failed: list[tuple[int, int]], words: list[str], guessed: list[str], duration: float) -> Alignment:
    """The :class:`Alignment` of :func:`_run`'s entries: every transcript word, the ones not
    found (or squeezed) unaligned, spanning the gap between their found neighbours (or the
    chunk that failed)."""
    frame = 0.01
    off = _FRAME_OFFSET_S
    found: dict[int, tuple[float, float, bool]] = {}
    starts, ends, names = [], [], []
    for wname, s0, n, _, wphones, idx in entries:
        phones = [(re.sub(r"\d", "", pn.upper()), ps, pd) for pn, ps, pd in wphones]
        if idx < 0:
            starts.append(s0 * frame + off)
            ends.append((s0 + n) * frame + off)
            names.append("SIL")
            continue
        ok = wname != _GARBAGE and n > _MIN_FRAMES_PER_PHONE * max(len(phones), 1)
        found[idx] = (s0 * frame + off, (s0 + n) * frame + off, ok)
        if ok:
            for ph, ps, pn in phones:
                starts.append(ps * frame + off)
                ends.append((ps + pn) * frame + off)
                names.append(ph)
    # Words not found lie between the found ones around them.
    prev_end = [0.0] * len(words)
    next_start = [duration] * len(words)
    t = 0.0
    for i in range(len(words)):
        prev_end[i] = t
        if i in found:
            t = found[i][1]
    t = duration
    for i in reversed(range(len(words))):
        next_start[i] = t
        if i in found:
            t = found[i][0]
    out_words = []
    for i, w in enumerate(words):
        if i in found:
            a, b, ok = found[i]
            out_words.append(AlignedWord(w, a, b, aligned=ok))
        else:
            a, b = prev_end[i], next_start[i]
            out_words.append(AlignedWord(w, a, max(a, b), aligned=False))
    order = np.argsort(np.array(starts), kind="stable") if starts else np.zeros(0, int)
    return Alignment(
        words=out_words, starts=np.array(starts)[order], ends=np.array(ends)[order],
        phones=[names[i] for i in order], guessed=guessed, failed=[(a * frame + off, b * frame + off) for a, b in failed],
    )


#: ARPAbet vowels (stress digits removed).
VOWELS = frozenset("AA AE AH AO AW AY EH ER EY IH IY OW OY UH UW".split())
#: A vowel's mouth class lasts this much into the consonant after it (at most half of
#: it): the aligned vowels end early. On espeak-ng speech pocketsphinx's vowel → consonant
#: edges came 17 ms (mid vowels) to 25 ms (open ones) before libespeak-ng's, its consonant
#: → vowel edges on time (means over 6 clips); 10 ms more vowel: r 0.898 → 0.906 there
#: (0.869 → 0.875 on 20 clips of other texts and voices), real speech 0.938 either way.
VOWEL_HOLD_S = 0.01


def vowels_held(starts: np.ndarray, ends: np.ndarray, phones: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Phone times with each vowel's end moved :data:`VOWEL_HOLD_S` into a consonant that
    follows it without a gap (at most half of the consonant); silence is left alone."""
    starts, ends = np.array(starts, float), np.array(ends, float)
    if len(phones) < 2:
        return starts, ends
    v = np.array([p in VOWELS for p in phones])
    cons = ~v & np.array([p != "SIL" for p in phones])
    at = np.flatnonzero(v[:-1] & cons[1:] & (np.abs(ends[:-1] - starts[1:]) < 1e-6))
    d = np.minimum(VOWEL_HOLD_S, 0.5 * (ends[at + 1] - starts[at + 1]))
    ends[at] += d
    starts[at + 1] += d
    return starts, ends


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
    cls = intervals_to_frames(*vowels_held(alignment.starts, alignment.ends, alignment.phones), codes, n=n, rate=rate)
    spans = alignment.unaligned_spans() + [(a, b, "") for a, b in alignment.failed]
    if not len(alignment.phones):
        return fallback.copy()
    if spans:
        starts, ends, _ = zip(*spans)
        gap = intervals_to_frames(np.array(starts), np.array(ends), np.ones(len(spans), np.int8), n=n, rate=rate) > 0
        cls[gap] = fallback[gap]
    return cls
