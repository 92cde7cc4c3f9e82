"""``animatronic features AUDIO -o features.csv``: the analysis, one column per feature."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "write the audio features (loudness, pitch, mouth class, ...) to CSV for inspection"

DESCRIPTION = """\
Analyse AUDIO and write one CSV row per 10 ms frame (time_s = frame / 100), one column
per feature:

  loudness_db     energy in the voice band 100-4000 Hz (dB, full scale = 0)
  envelope        loudness scaled 0..1 against the recording's speech level
  speech, voiced  1 where someone speaks / where the voice is voiced
  f0_hz           pitch of voiced frames (librosa.yin), 0 elsewhere
  onset           onset strength (spectral flux)
  centroid_hz, flatness                 spectral shape 100-8000 Hz
  low_db          energy 200-1000 Hz (first-formant region)
  hf_ratio_db, nasal_ratio_db, mid_ratio_db   band ratios 4-8 kHz, 100-400 Hz, 1-3 kHz
  f1_hz, f2_hz    formant-like spectral peaks; openness: F1-like jaw opening 0..1
  nucleus, stress syllable nuclei (1) and their stress 0..1
  pause, phrase_end, question           pauses >= 150 ms, phrase ends, rising-pitch ends
  mouth_class     0 rest, 1 closed (m b p), 2 fricative, 3 narrow (ee), 4 mid, 5 open, 6 round

--phonemes takes the mouth classes from pocketsphinx or a Rhubarb/Audacity file instead.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("features", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("audio", metavar="AUDIO", help="audio file (wav, flac, ogg)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="CSV file to write ('-' for stdout)")
    p.add_argument("--phonemes", default="features", metavar="SOURCE", help="mouth classes from: features (default) | pocketsphinx | FILE")
    p.add_argument("--plot", metavar="OUT.png", help="also draw waveform, mouth classes and the main features to a PNG")
    p.add_argument("--no-cache", action="store_true", help="analyse again even if the audio is in the cache")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from animatronic.audio.features import COLUMNS
    from animatronic.audio.generators import mouth_classes
    from animatronic.audio.load import check_audio
    from animatronic.commands.common import print_warnings
    from animatronic.commands.new import _analyse
    from animatronic.csvout import save_csv
    from animatronic.errors import ShowWarning
    from animatronic.fileio import check_output_path

    audio = Path(args.audio)
    to_stdout = args.output == "-"
    if not to_stdout:
        out = check_output_path(args.output, protect=(audio,))
    if args.plot:
        check_output_path(args.plot, protect=(audio,))
    check_audio(audio)
    source = args.phonemes
    features, _ = _analyse(audio, "pocketsphinx" if source == "pocketsphinx" else "features", use_cache=not args.no_cache)
    classes = mouth_classes(features, source, audio=audio.resolve())
    print_warnings(ShowWarning(m, kind="audio") for m in features.warnings)

    header = ["time_s", *COLUMNS, "mouth_class"]
    decimals = {"loudness_db": 2, "low_db": 2, "hf_ratio_db": 2, "nasal_ratio_db": 2, "mid_ratio_db": 2, "f0_hz": 1,
                "centroid_hz": 0, "f1_hz": 0, "f2_hz": 0, "speech": 0, "voiced": 0, "nucleus": 0, "pause": 0,
                "phrase_end": 0, "question": 0}
    columns = [features.t, *(features[c] for c in COLUMNS), classes]
    decs = [2, *(decimals.get(c, 4) for c in COLUMNS), 0]
    # Silence gives -120 dB: finite, so every cell is a number.
    columns = [np.nan_to_num(np.asarray(c, dtype=float), nan=0.0) for c in columns]
    save_csv("-" if to_stdout else out, header, columns, decs)
    if args.plot:
        from animatronic.audio.plot import plot_tracks

        tracks = {"loudness": features["envelope"], "openness": features["openness"], "pitch (st)": _pitch(features), "stress": features["stress"]}
        plot_tracks(args.plot, audio=audio, features=features, t=features.t, tracks=tracks, classes=classes, title=audio.name)
    if not args.quiet:
        dest = "stdout" if to_stdout else str(args.output)
        print(
            f"wrote {dest}: {len(features)} frames at {features.rate:g} Hz × {len(header) - 1} features "
            f"({int(features['nucleus'].sum())} syllables, {int(features['phrase_end'].sum())} phrases)",
            file=sys.stderr,
        )
    return 0


def _pitch(features):
    import numpy as np

    f0 = features["f0_hz"]
    with np.errstate(divide="ignore", invalid="ignore"):
        st = np.where(f0 > 0, 12 * np.log2(f0 / 100.0), np.nan)
    return st
