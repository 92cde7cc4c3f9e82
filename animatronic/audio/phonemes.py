"""Real phones mapped onto the mouth classes: pocketsphinx, Rhubarb TSV, Audacity labels.

* ``pocketsphinx`` (optional extra ``animatronic[phonemes]``): phone recognition with the
  English acoustic model and phone language model that ship in its wheel, offline.
* A Rhubarb Lip Sync TSV (``rhubarb -f tsv``): ``time<TAB>shape`` lines, shapes A–H and X;
  each shape lasts until the next line's time.
* An Audacity label file (File → Export → Labels): ``start<TAB>end<TAB>label`` lines.
  Labels are mouth-class names (``closed``, ``open``, ...), ARPAbet phones (``AA1``,
  ``M``, ...) or, when every label is one of A–H and X, Rhubarb shapes. Gaps are rest.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from animatronic.audio.mouth import CLASSES, CLOSED, FRICATIVE, MID, NARROW, OPEN, REST, ROUND
from animatronic.errors import UserError
from animatronic.fileio import read_user_text

__all__ = [
    "ARPABET_CLASS",
    "RHUBARB_CLASS",
    "phone_class",
    "read_label_file",
    "intervals_to_frames",
    "recognise_phones",
    "pocketsphinx_available",
]

#: CMU/ARPAbet phones (stress digits removed) → mouth class, by jaw opening (the scale of
#: the tests' truth, tests/audio_truth.py and tests/speech_truth.py): most consonants,
#: l and w among them, are "narrow" (teeth nearly together, like Rhubarb's B shape); the
#: mid back vowels of "law", "go" and "boy" open like the other mid vowels; "round" is
#: the close rounded vowels of "book" and "food". (With l as mid, w and aw/ow/oy as round,
#: the transcript mouth scored r 0.888 on real speech and 0.853 on espeak-ng; 0.932 and
#: 0.870 with this table.)
ARPABET_CLASS: dict[str, int] = {
    "AA": OPEN, "AE": MID, "AH": MID, "AO": MID, "AW": OPEN, "AY": OPEN, "EH": MID, "ER": MID,
    "EY": MID, "IH": NARROW, "IY": NARROW, "OW": MID, "OY": MID, "UH": ROUND, "UW": ROUND,
    "B": CLOSED, "M": CLOSED, "P": CLOSED,
    "F": FRICATIVE, "V": FRICATIVE, "S": FRICATIVE, "Z": FRICATIVE, "SH": FRICATIVE, "ZH": FRICATIVE,
    "TH": FRICATIVE, "DH": FRICATIVE, "CH": FRICATIVE, "JH": FRICATIVE, "HH": FRICATIVE,
    "T": NARROW, "D": NARROW, "K": NARROW, "G": NARROW, "N": NARROW, "NG": NARROW, "Y": NARROW, "R": NARROW,
    "L": NARROW, "W": NARROW,
    "SIL": REST, "SP": REST, "SPN": REST, "NSN": REST,
}

#: Rhubarb Lip Sync mouth shapes → mouth class.
RHUBARB_CLASS: dict[str, int] = {
    "A": CLOSED,  # m, b, p
    "B": NARROW,  # clenched teeth: most consonants, ee
    "C": MID,  # open: eh, ae
    "D": OPEN,  # wide open: aa
    "E": ROUND,  # slightly rounded: ao, er
    "F": ROUND,  # puckered: uw, ow, w
    "G": FRICATIVE,  # f, v
    "H": MID,  # long l
    "X": REST,  # idle
}


def phone_class(label: str) -> int | None:
    """Mouth class of a phone label (class name or ARPAbet, any case), or None."""
    s = label.strip()
    low = s.lower()
    if low in CLASSES:
        return CLASSES.index(low)
    s = re.sub(r"[0-9]$", "", s.upper().strip("+"))
    return ARPABET_CLASS.get(s)


def _bad(path: Path, line: int, msg: str) -> UserError:
    return UserError(msg, file=path, line=line)


def read_label_file(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a Rhubarb TSV or an Audacity label file.

    Returns
    -------
    starts, ends : np.ndarray, shape=(k,)
        Seconds.
    classes : np.ndarray, shape=(k,), dtype=int8
        Mouth classes.

    Raises
    ------
    UserError
        Missing or unreadable file, a line that is not ``time<TAB>shape`` or
        ``start<TAB>end<TAB>label``, an unknown label; naming the file and line.
    """
    p = Path(path)
    text = read_user_text(p, what="phoneme file", encoding="utf-8-sig")
    rows: list[tuple[int, list[str]]] = []
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.startswith("\\") or line.lstrip().startswith("#"):
            continue  # blank, Audacity's spectral-selection lines, comments
        fields = line.rstrip("\r\n").split("\t") if "\t" in line else line.split()
        rows.append((n, [f.strip() for f in fields]))
    if not rows:
        raise UserError("phoneme file is empty (expected Rhubarb 'time<TAB>shape' or Audacity 'start<TAB>end<TAB>label' lines)", file=p)
    ncols = len(rows[0][1])
    if ncols == 2:
        return _rhubarb(p, rows)
    if ncols >= 3:
        return _audacity(p, rows)
    raise _bad(p, rows[0][0], "expected 'time<TAB>shape' (Rhubarb TSV) or 'start<TAB>end<TAB>label' (Audacity labels)")


def _number(p: Path, n: int, s: str, what: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise _bad(p, n, f"{what} {s!r} is not a number") from None
    if not np.isfinite(v) or v < 0:
        raise _bad(p, n, f"{what} {s!r} must be a time ≥ 0 in seconds")
    return v


def _rhubarb(p: Path, rows: list[tuple[int, list[str]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times, classes = [], []
    prev = -1.0
    for n, f in rows:
        if len(f) != 2:
            raise _bad(p, n, f"expected 'time<TAB>shape', got {len(f)} fields")
        t = _number(p, n, f[0], "time")
        if t < prev:
            raise _bad(p, n, f"time {t:g} s is before the previous line's {prev:g} s")
        shape = f[1].upper()
        if shape not in RHUBARB_CLASS:
            raise _bad(p, n, f"unknown Rhubarb mouth shape {f[1]!r}; expected one of A B C D E F G H X")
        prev = t
        times.append(t)
        classes.append(RHUBARB_CLASS[shape])
    starts = np.array(times)
    ends = np.append(starts[1:], starts[-1] + 0.01)  # the last shape is the end marker
    return starts, ends, np.array(classes, np.int8)


def _audacity(p: Path, rows: list[tuple[int, list[str]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    labels = [" ".join(f[2:]) for _, f in rows]
    rhubarb = all(lab.upper() in RHUBARB_CLASS for lab in labels)
    starts, ends, classes = [], [], []
    for (n, f), lab in zip(rows, labels):
        a = _number(p, n, f[0], "start")
        b = _number(p, n, f[1], "end")
        if b < a:
            raise _bad(p, n, f"end {b:g} s is before start {a:g} s")
        c = RHUBARB_CLASS[lab.upper()] if rhubarb else (REST if not lab else phone_class(lab))
        if c is None:
            raise _bad(p, n, f"unknown label {lab!r}: expected a mouth class ({', '.join(CLASSES)}), an ARPAbet phone (AA, M, ...) or a Rhubarb shape A–H/X")
        starts.append(a)
        ends.append(b)
        classes.append(c)
    order = np.argsort(starts, kind="stable")
    return np.array(starts)[order], np.array(ends)[order], np.array(classes, np.int8)[order]


def intervals_to_frames(starts: np.ndarray, ends: np.ndarray, classes: np.ndarray, *, n: int, rate: float) -> np.ndarray:
    """Per-frame classes from intervals (later intervals win where they overlap; gaps rest).

    Returns
    -------
    np.ndarray, shape=(n,), dtype=int8
    """
    out = np.full(n, REST, np.int8)
    if len(starts) == 0:
        return out
    a = np.clip(np.rint(np.asarray(starts) * rate).astype(np.int64), 0, n)
    b = np.clip(np.rint(np.asarray(ends) * rate).astype(np.int64), 0, n)
    b = np.maximum(b, np.minimum(a + 1, n))  # every label covers at least one frame
    # Paint each frame with the last interval that covers it: index of the interval
    # starting at or before the frame, then check that it has not ended.
    idx = np.full(n, -1, np.int64)
    np.maximum.at(idx, a[a < n], np.flatnonzero(a < n))
    idx = np.maximum.accumulate(idx)
    ok = idx >= 0
    frames = np.arange(n)
    ok[ok] &= frames[ok] < b[idx[ok]]
    out[ok] = np.asarray(classes, np.int8)[idx[ok]]
    return out


def pocketsphinx_available() -> bool:
    try:
        import pocketsphinx  # noqa: F401
    except ImportError:
        return False
    return True


def recognise_phones(path: str | os.PathLike[str], *, progress=None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Phone recognition with pocketsphinx's English model (offline), streamed in blocks.

    Returns
    -------
    starts, ends : np.ndarray, shape=(k,)
        Seconds.
    phones : list of str
        CMU phones (``SIL`` for silence).

    Raises
    ------
    UserError
        pocketsphinx is not installed.
    """
    try:
        from pocketsphinx import Decoder, get_model_path
    except ImportError:
        raise UserError(
            "--phonemes pocketsphinx needs the pocketsphinx package: pip install 'animatronic[phonemes]'"
        ) from None
    from animatronic.audio.load import ANALYSIS_SR, stream_audio

    dec = Decoder(
        allphone=get_model_path("en-us/en-us-phone.lm.bin"), lw=2.0, pip=0.3, beam=1e-20, pbeam=1e-20,
        samprate=float(ANALYSIS_SR), loglevel="FATAL",
    )
    starts: list[float] = []
    ends: list[float] = []
    phones: list[str] = []
    offset = 0.0
    frame_s = 0.01
    for block in stream_audio(path, block_s=30.0, progress=progress):
        pcm = (np.clip(block, -1.0, 1.0) * 32767.0).astype(np.int16).tobytes()
        dec.start_utt()
        dec.process_raw(pcm, full_utt=True)
        dec.end_utt()
        for seg in dec.seg() or ():  # None when nothing was recognised
            starts.append(offset + seg.start_frame * frame_s)
            ends.append(offset + (seg.end_frame + 1) * frame_s)
            phones.append(seg.word)
        offset += len(block) / ANALYSIS_SR
    return np.array(starts), np.array(ends), phones
