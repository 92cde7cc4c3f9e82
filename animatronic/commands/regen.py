"""``animatronic regen SHOW``: re-derive generated tracks after the audio or parameters changed."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HELP = "re-derive a show's generated tracks (new audio, changed parameters)"

DESCRIPTION = """\
Analyse the show's audio again if it changed (features are cached by content hash),
record its new hash, check every generator's parameters and render the show once, then
save it. Keyframes on generated tracks (the offset layer) and hand-made tracks are kept
exactly as they are; comments in the show file are kept too.

  animatronic regen life_of_pi.show                       after replacing the audio
  animatronic regen life_of_pi.show --audio my_voice.wav  point the show at other audio
  animatronic regen life_of_pi.show --track jaw --set lead_ms=120 --set envelope=0.7
  animatronic regen life_of_pi.show --track jaw --set phonemes=pocketsphinx
  animatronic regen life_of_pi.show --transcript life_of_pi.txt   the jaw follows the script

--set KEY=VALUE changes a generator parameter of the selected tracks (all generated
tracks without --track); VALUE is a TOML value (numbers, true/false, "strings",
{ open = 0.9 } tables); a bare word is taken as a string.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("regen", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("show", metavar="SHOW", help="the show file (*.show)")
    p.add_argument("--track", action="append", metavar="NAME", help="only this generated track (repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="set a generator parameter (repeatable)")
    p.add_argument("--audio", metavar="AUDIO", help="use this audio file from now on")
    p.add_argument("--transcript", metavar="FILE", help="the words that are said (plain text): align them and let the jaw follow them (phonemes = \"transcript\")")
    p.add_argument("--plot", metavar="OUT.png", help="also draw the tracks under the waveform to a PNG")
    p.add_argument("--no-cache", action="store_true", help="analyse the audio again even if it is in the cache")
    p.add_argument("-n", "--dry-run", action="store_true", help="check and report, but do not save")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary")
    p.set_defaults(func=run)


def _parse_value(text: str, item: str = ""):
    """A ``--set`` value: one TOML value on one line (a bare word is a string), within
    the limits of a show file (nesting, number size, string length)."""
    import tomllib

    from animatronic.errors import UserError
    from animatronic.validate import parse_toml

    item = item or text
    item = item if len(item) <= 40 else item[:37] + "..."
    if any(c in text for c in "\n\r\x00"):
        raise UserError(f"--set {item!r}: the value must be one line (no line breaks)")
    try:
        tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string
    except (RecursionError, ValueError):
        pass  # too deep, too many digits: parse_toml says so
    try:
        data = parse_toml(f"v = {text}", file="--set")
    except UserError as exc:
        raise UserError(f"--set {item!r}: {exc.message}") from None
    if set(data) != {"v"}:
        raise UserError(f"--set {item!r}: expected one value")
    return data["v"]


def run(args: argparse.Namespace) -> int:
    import difflib

    import numpy as np

    from animatronic.show.file import generator_params
    from animatronic.show.generators import GENERATOR_SCHEMAS as GENERATORS
    from animatronic.audio.load import audio_hash, check_audio
    from animatronic.commands.common import print_warnings
    from animatronic.commands.new import _analyse, relative_to, write_plot
    from animatronic.errors import ShowWarning, UserError
    from animatronic.pipeline import render_show
    from animatronic.show import load_show, save_show

    show, rig = load_show(args.show)
    if args.plot:
        from animatronic.fileio import check_output_path

        check_output_path(args.plot, protect=(Path(args.show), show.audio_path()))
    generated = [tr for tr in show.tracks if tr.generator is not None]
    if not generated:
        raise UserError("the show has no generated tracks (nothing to regenerate); 'animatronic new' makes one", file=args.show)
    selected = generated
    if args.track:
        names = [tr.name for tr in generated]
        selected = []
        for name in args.track:
            if name not in names:
                hint = difflib.get_close_matches(name, names, n=1)
                raise UserError(
                    f"--track {name!r}: no generated track of that name" + (f"; did you mean {hint[0]!r}?" if hint else f"; generated tracks: {', '.join(names)}"),
                    file=args.show,
                )
            selected.append(show.track(name))

    changes: list[str] = []
    if args.audio:
        check_audio(args.audio)
        new = relative_to(Path(args.audio), show.folder)
        if new != show.audio:
            changes.append(f"audio {show.audio!r} → {new!r}")
            show.audio = new
    audio = show.audio_path()
    if audio is None:
        raise UserError("the show has no [audio] path; give one with --audio", file=args.show)
    check_audio(audio)
    if args.transcript:
        from animatronic.audio.align import read_transcript

        read_transcript(args.transcript)  # an empty or binary file fails now, in one line
        new = relative_to(Path(args.transcript), show.folder)
        if new != show.transcript:
            changes.append(f"transcript {show.transcript!r} → {new!r}" if show.transcript else f"transcript {new!r}")
            show.transcript = new
        jaws = [tr for tr in selected if tr.generator is not None and tr.generator.kind == "jaw"]
        if not jaws:
            raise UserError("--transcript: no selected track has a jaw generator", file=args.show)
        for tr in jaws:
            gen = tr.generator
            assert gen is not None
            if gen.params.get("phonemes") != "transcript":
                changes.append(f"{tr.name}: phonemes {gen.params.get('phonemes', 'features')!r} → 'transcript'")
                gen.params["phonemes"] = "transcript"

    for item in args.set:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UserError(f"--set {item!r}: expected KEY=VALUE, e.g. --set lead_ms=100")
        value = _parse_value(raw.strip(), item)
        hit = False
        for tr in selected:
            gen = tr.generator
            assert gen is not None  # selected tracks are generated ones
            spec = GENERATORS.get(gen.kind)
            if spec is None or key not in [p.name for p in spec.params]:
                continue
            old = gen.params.get(key, spec.defaults()[key])
            if isinstance(value, dict) and isinstance(old, dict):
                value = {**gen.params.get(key, {}), **value}
            if old != value:
                changes.append(f"{tr.name}: {key} {old!r} → {value!r}")
            gen.params[key] = value
            hit = True
        if not hit:
            kinds = [tr.generator.kind for tr in selected if tr.generator is not None]
            known = sorted({p.name for kind in kinds if kind in GENERATORS for p in GENERATORS[kind].params})
            hint = difflib.get_close_matches(key, known, n=1)
            raise UserError(
                f"--set {key}: no selected track's generator has that parameter" + (f"; did you mean {hint[0]!r}?" if hint else f"; parameters: {', '.join(known)}"),
                file=args.show,
            )
    # Check every generator now: a bad --set value must not reach the file.
    for i, tr in enumerate(show.tracks):
        if tr.generator is not None:
            generator_params(show, i)

    new_hash = audio_hash(audio)
    if new_hash != show.audio_sha256:
        changes.append(f"audio content changed (sha256 {new_hash[:12]}…)" if show.audio_sha256 else f"audio hash recorded ({new_hash[:12]}…)")
        show.audio_sha256 = new_hash

    sources = {tr.generator.params.get("phonemes") for tr in generated if tr.generator is not None}
    notes: list[str] = []
    if "transcript" in sources:
        from animatronic.audio.align import read_transcript, transcript_hash

        tpath = show.transcript_path()
        if tpath is None:
            raise UserError("a jaw track has phonemes = 'transcript' but the show has no [audio] transcript; give one with --transcript FILE", file=args.show)
        read_transcript(tpath)
        t_hash = transcript_hash(tpath)
        if t_hash != show.transcript_sha256:
            changes.append(f"transcript content changed (sha256 {t_hash[:12]}…)" if show.transcript_sha256 else f"transcript hash recorded ({t_hash[:12]}…)")
            show.transcript_sha256 = t_hash
    t0 = time.perf_counter()
    if "pocketsphinx" in sources:
        _analyse(audio, "pocketsphinx", use_cache=not args.no_cache)
    features, notes = _analyse(
        audio, "transcript" if "transcript" in sources else "features", use_cache=not args.no_cache, transcript=show.transcript_path(),
    )
    took = time.perf_counter() - t0
    # Only the selected tracks need regenerating, but a full render checks the whole show.
    result = render_show(show, rig, check_hash=False)
    print_warnings([*(ShowWarning(m, kind="audio") for m in [*features.warnings, *notes]), *result.warnings])

    if not args.dry_run and changes:
        save_show(show)
    if args.plot:
        write_plot(args.plot, show, rig, result)
    if not args.quiet:
        lines = []
        for tr in selected:
            c = tr.control if tr.control is not None else None
            v = result.frames.controls.get(c) if c else None
            rng = f"{np.min(v):.2f}..{np.max(v):.2f}" if v is not None and len(v) else "-"
            keys = f", {len(tr.keys)} keys kept" if tr.keys else ""
            kind = tr.generator.kind if tr.generator is not None else "?"
            lines.append(f"  {tr.name} ({kind} → {tr.target}): {rng}{keys}")
        what = "; ".join(changes) if changes else "nothing changed"
        verb = "would save" if args.dry_run and changes else ("saved" if changes else "unchanged")
        print(f"{args.show}: {verb} ({what}); analysis {took:.2f} s", file=sys.stderr)
        print("\n".join(lines), file=sys.stderr)
    return 0
