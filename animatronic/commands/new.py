"""``animatronic new SHOW --audio AUDIO``: a complete, playable show from a voice recording."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

HELP = "make a new show from a voice recording, with every gesture generator"

DESCRIPTION = """\
Analyse AUDIO (wav, flac, ogg; any rate from 8 to 96 kHz; stereo is mixed to mono) and
write SHOW: the audio's path (relative to the show) and content hash, the rig, one servo
channel per string (Dynamixel ids 1..N on the virtual bus 'sim' at 1 Mbps, X-series
positions, spool radius 10 mm) and one generated track per gesture the rig has:

  jaw     mouth opening from the voice's mouth classes and loudness (control jaw)
  nod     forward nods on stressed syllables                         (control nod)
  brow    brow raised on pitch peaks and loud emphasis                (control brow)
  tilt    a small tilt at phrase ends, larger for questions            (control tilt)
  turn    slow small turns at phrase boundaries                      (control turn)
  breath  idle breathing in long pauses                               (control breath)

Generated tracks keep only their parameters; the values are re-derived from the audio
(features are cached by the audio's hash, so a re-run is instant). Edit the parameters in
the show, or add keyframes to a generated track as an offset layer; 'animatronic regen'
re-derives them after the audio or the parameters changed.

--phonemes chooses where the mouth classes come from: 'features' (default, from the
audio), 'pocketsphinx' (phone recognition, English model, needs the 'phonemes' extra),
or a Rhubarb Lip Sync TSV / Audacity label file.

--transcript FILE: you have the script (a plain text file of what is said). It is aligned
to the audio word by word and phone by phone (pocketsphinx forced alignment, its English
dictionary; words it does not know are spelled by letter rules), and the jaw follows the
aligned phones: the most faithful mouth. The show records the transcript's path and hash.
Words that cannot be placed in the audio are reported with their times; the mouth there
follows the audio features.
"""


def register(sub: argparse._SubParsersAction) -> None:
    from animatronic.commands.common import frame_rate

    p = sub.add_parser("new", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("show", metavar="SHOW", help="the show file to write (*.show)")
    p.add_argument("--audio", required=True, metavar="AUDIO", help="the voice recording (wav, flac, ogg)")
    p.add_argument("--rig", default="head", metavar="RIG", help="built-in rig name or path of a .rig file (default: head)")
    p.add_argument(
        "--phonemes", default="features", metavar="SOURCE",
        help="mouth classes from: features (default) | pocketsphinx | FILE.tsv (Rhubarb) | FILE.txt (Audacity labels)",
    )
    p.add_argument("--transcript", metavar="FILE", help="the words that are said (plain text): the mouth follows them, aligned to the audio")
    p.add_argument("--title", metavar="TEXT", help="show title (default: from the audio's file name)")
    p.add_argument("--rate", type=frame_rate, default=100.0, metavar="HZ", help="frame rate (default: 100)")
    p.add_argument("--plot", metavar="OUT.png", help="also draw the tracks under the waveform to a PNG")
    p.add_argument("--force", action="store_true", help="overwrite SHOW if it exists")
    p.add_argument("--no-cache", action="store_true", help="analyse again even if the audio is in the cache")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary")
    p.set_defaults(func=run)


def relative_to(path: Path, folder: Path) -> str:
    """``path`` relative to ``folder`` when possible (POSIX separators), else absolute."""
    try:
        return Path(os.path.relpath(path.resolve(), folder.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return str(path.resolve())


def run(args: argparse.Namespace) -> int:
    from animatronic.audio.generators import DEFAULT_KINDS
    from animatronic.show.generators import GENERATOR_SCHEMAS as GENERATORS
    from animatronic.audio.load import audio_hash, check_audio
    from animatronic.errors import UserError
    from animatronic.fileio import check_output_path
    from animatronic.rig import load_rig
    from animatronic.show.model import Bus, Generator, Show, Track

    from animatronic.limits import MAX_STRING_CHARS

    if args.title is not None and (len(args.title) > MAX_STRING_CHARS or "\x00" in args.title):
        raise UserError(f"--title: at most {MAX_STRING_CHARS} characters, no NUL")
    show_path = Path(args.show)
    audio_path = Path(args.audio)
    check_output_path(show_path, protect=(audio_path,))
    if args.plot:  # checked now: a bad --plot must not cost the show
        check_output_path(args.plot, protect=(audio_path, show_path))
    if os.path.exists(show_path) and not args.force:
        raise UserError("show file exists; use 'animatronic regen' to update it, or --force to replace it", file=show_path)
    folder = show_path.parent if str(show_path.parent) else Path(".")
    info = check_audio(audio_path)
    rig = load_rig(args.rig)  # built-in name or path relative to the working directory
    rig_ref = args.rig if not (args.rig.endswith(".rig") or "/" in args.rig) else relative_to(Path(args.rig), folder)

    phonemes = args.phonemes
    transcript = None
    if args.transcript is not None:
        from animatronic.audio.align import read_transcript

        if phonemes != "features":
            raise UserError(f"use --transcript or --phonemes {phonemes}, not both (--transcript sets the mouth's source)")
        read_transcript(args.transcript)  # an empty or binary file fails now, in one line
        transcript, phonemes = Path(args.transcript), "transcript"
        from animatronic.audio.phonemes import pocketsphinx_available

        if not pocketsphinx_available():
            raise UserError("--transcript needs the pocketsphinx package: pip install 'animatronic[phonemes]'")
    elif phonemes not in ("features", "pocketsphinx"):
        from animatronic.audio.phonemes import read_label_file

        read_label_file(phonemes)  # fail now, with its line, not at render time
        phonemes = relative_to(Path(phonemes), folder)
    elif phonemes == "pocketsphinx":
        from animatronic.audio.phonemes import pocketsphinx_available

        if not pocketsphinx_available():
            raise UserError("--phonemes pocketsphinx needs the pocketsphinx package: pip install 'animatronic[phonemes]'")

    t0 = time.perf_counter()
    features, notes = _analyse(audio_path, phonemes, use_cache=not args.no_cache, transcript=transcript)
    t_analysis = time.perf_counter() - t0

    show = Show(
        rig=rig_ref, rate=float(args.rate), audio=relative_to(audio_path, folder), audio_sha256=audio_hash(audio_path),
        title=args.title if args.title is not None else audio_path.stem.replace("_", " "),
        bus=Bus(port="sim", baud=1_000_000, lead_ms=0.0), channels=default_channels(rig),
    )
    if transcript is not None:
        from animatronic.audio.align import transcript_hash

        show.transcript, show.transcript_sha256 = relative_to(transcript, folder), transcript_hash(transcript)
    skipped = []
    for kind in DEFAULT_KINDS:
        if kind not in rig.controls:
            skipped.append(kind)
            continue
        # Every parameter is written out, so the artist sees what there is to tune.
        params = GENERATORS[kind].defaults()
        if kind == "jaw":
            params["phonemes"] = phonemes
        show.tracks.append(Track(name=kind, control=kind, generator=Generator(kind=kind, params=params)))
    if not show.tracks:
        raise UserError(
            f"rig {rig.name!r} has none of the controls the generators drive ({', '.join(GENERATORS)}); "
            "add a 'jaw' control to the rig, or make the show by hand",
        )
    show.path = show_path.resolve()
    text = _header(args, audio_path) + _dumps(show)
    result = _check(show, rig)
    from animatronic.fileio import atomic_write_text

    atomic_write_text(show_path, text)

    from animatronic.commands.common import print_warnings

    print_warnings([*(_w(m) for m in [*features.warnings, *notes]), *result.warnings])
    if args.plot:
        write_plot(args.plot, show, rig, result)
    if not args.quiet:
        names = ", ".join(tr.name for tr in show.tracks)
        note = f"; rig {rig.name!r} has no control for {', '.join(skipped)}" if skipped else ""
        print(
            f"wrote {show_path}: {info.duration:.1f} s of audio, {len(show.tracks)} generated tracks ({names}), "
            f"{len(show.channels)} channels on bus 'sim'; analysis {t_analysis:.2f} s{note}",
            file=sys.stderr,
        )
    return 0


def _w(message: str):
    from animatronic.errors import ShowWarning

    return ShowWarning(message, kind="audio")


def _analyse(audio_path: Path, phonemes: str, *, use_cache: bool, transcript: Path | None = None):
    """Features (and phones or the transcript's alignment) into the cache, with progress bars.
    Returns the features and warnings about the transcript."""
    from animatronic.audio.cache import cached_alignment, cached_features, cached_phones
    from animatronic.commands.progress import AnalysisProgress

    with AnalysisProgress(f"analysing {audio_path.name}") as bar:
        features = cached_features(audio_path, progress=bar, use_cache=use_cache)
    if phonemes == "pocketsphinx":
        with AnalysisProgress(f"recognising phones in {audio_path.name}", min_total=5.0) as bar:
            cached_phones(audio_path, progress=bar, use_cache=use_cache)
    notes: list[str] = []
    if phonemes == "transcript" and transcript is not None:
        with AnalysisProgress(f"aligning {transcript.name} to {audio_path.name}", min_total=5.0) as bar:
            al = cached_alignment(audio_path, transcript, progress=bar, use_cache=use_cache)
        notes = transcript_notes(al, transcript)
    return features, notes


def transcript_notes(al, transcript: Path) -> list[str]:
    """What the artist should know about an alignment: words not placed, words guessed."""
    notes = []
    spans = al.unaligned_spans()
    if al.words and not any(w.aligned for w in al.words):
        notes.append(
            f"{transcript}: the transcript does not match the audio: none of its {len(al.words)} words could be aligned "
            f"({al.words[0].start:.2f}–{al.words[-1].end:.2f} s); the mouth follows the audio features"
        )
    elif spans:
        n = sum(len(text.split()) for _, _, text in spans)
        shown = "; ".join(f"{a:.2f}–{b:.2f} s \"{_clip(text)}\"" for a, b, text in spans[:5])
        more = f" and {len(spans) - 5} more spans" if len(spans) > 5 else ""
        notes.append(f"{transcript}: {n} words could not be aligned: {shown}{more}; the mouth there follows the audio features")
    if al.failed:
        shown = "; ".join(f"{a:.2f}–{b:.2f} s" for a, b in al.failed[:5]) + (f" and {len(al.failed) - 5} more" if len(al.failed) > 5 else "")
        notes.append(f"{transcript}: no alignment found at {shown}; the mouth there follows the audio features")
    if al.guessed:
        shown = ", ".join(al.guessed[:8]) + (f" and {len(al.guessed) - 8} more" if len(al.guessed) > 8 else "")
        notes.append(f"{transcript}: not in the dictionary, spelled by letter rules: {shown}")
    return notes


def _clip(text: str, most: int = 40) -> str:
    return text if len(text) <= most else text[: most - 1] + "…"


def default_channels(rig) -> dict:
    """One Dynamixel X-series channel per string: ids 1..N in rig order, zero 2048 at the
    taut rest pose, spool radius 10 mm, limits from a little slack to the full travel."""
    import math

    from animatronic.show.model import TICKS_PER_TURN, Channel

    out = {}
    for i, (sid, spec) in enumerate(rig.strings.items(), start=1):
        zero = 2048.0
        travel_ticks = spec.travel_mm / (2.0 * math.pi * 10.0) * TICKS_PER_TURN
        out[sid] = Channel(
            string=sid, id=i, zero=zero, direction=1, spool_radius_mm=10.0,
            min=zero - 64.0, max=float(math.ceil(zero + travel_ticks + 64.0)),
        )
    return out


def _header(args: argparse.Namespace, audio: Path) -> str:
    cmd = f"animatronic new {Path(args.show).name} --audio {audio.name}"
    if args.rig != "head":
        cmd += f" --rig {args.rig}"
    if args.phonemes != "features":
        cmd += f" --phonemes {args.phonemes}"
    if args.transcript is not None:
        cmd += f" --transcript {Path(args.transcript).name}"
    return (
        f"# Made by: {cmd}\n"
        "# Generated tracks store only their parameters; edit them here, then run\n"
        "# 'animatronic regen' (or just render/play: values are re-derived from the audio).\n"
        "# Keys on a generated track are an offset layer on top of the generated values.\n"
    )


def _dumps(show) -> str:
    from animatronic.show.file import dumps_show

    return dumps_show(show)


def _check(show, rig):
    """Render once: proves the show plays, and collects its warnings."""
    from animatronic.pipeline import render_show

    return render_show(show, rig)


def write_plot(out: str, show, rig, result) -> None:
    """The show's generated tracks under the waveform, plus a zoom on the first speech."""
    import numpy as np

    from animatronic.audio.cache import cached_features
    from animatronic.audio.generators import mouth_classes
    from animatronic.show.file import generator_params
    from animatronic.audio.plot import plot_tracks
    from animatronic.fileio import check_output_path

    check_output_path(out, protect=(Path(show.path), show.audio_path()))
    features = cached_features(show.audio_path())
    frames = result.frames
    tracks = {}
    classes = None
    for i, tr in enumerate(show.tracks):
        if tr.control is not None and tr.control in frames.controls and tr.control not in tracks:
            tracks[tr.control] = frames.controls[tr.control]
        if tr.generator is not None and tr.generator.kind == "jaw" and classes is None:
            params = generator_params(show, i)
            classes = mouth_classes(features, params["phonemes"], folder=show.folder, audio=show.audio_path(), transcript=show.transcript_path())
    speech = np.flatnonzero(features["speech"] > 0)
    start = float(speech[0] / features.rate) if len(speech) else 0.0
    zoom = (max(0.0, start - 0.3), min(features.duration, start + 6.0)) if features.duration > 8.0 else None
    plot_tracks(out, audio=show.audio_path(), features=features, t=frames.t, tracks=tracks, classes=classes, title=show.title, zoom=zoom)
    print(f"wrote {out}", file=sys.stderr)
