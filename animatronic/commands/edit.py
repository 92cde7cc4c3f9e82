"""``animatronic edit SHOW``: the terminal timeline editor."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from animatronic.commands.common import add_show_argument, duration, port, require_terminal

HELP = "edit a show on a terminal timeline (keys and mouse; ? lists every key)"

DESCRIPTION = """\
Open SHOW in a full-screen timeline: the audio's waveform on top, one row per track with
its curve and keyframes, a playhead, an inspector for the selected track, keyframe and
generator, and a status line.

  space play/pause    ←/→ scrub (shift: 10×)   home/end  start/end   +/- zoom  f fit
  ↑/↓ select track    ,/. previous/next key    { } ctrl+a v  select several keys
  k add key  x delete  e easing (… bezier)  ctrl+c/x/v copy/cut/paste (also across shows)
  ctrl+←/→ or </> move keys in time   shift+↑/↓ (5 %)  ctrl+↑/↓ or ]/[ (1 %) their values
  m mute  s solo  a add track  X remove track  g insert gesture  i/o span  G save gesture
  p face preview  w live warnings (what 'check' says)  I show/hide the inspector
  ctrl+z undo  ctrl+y redo  ctrl+s save  q quit  ? help  ctrl+p every command

Unsaved edits are copied to .SHOW.recovery beside the show a moment after each edit; if
the editor or the terminal dies, the next 'animatronic edit SHOW' offers to restore them
(or keeps the file for later). Only a save, an explicit discard or a clean quit removes it.
Your own gestures are saved in $ANIMATRONIC_GESTURES or ~/.config/animatronic/gestures.

Sound plays through the sound card, or with --audio-device null on miniaudio's null
device (silent, real time: the playhead still follows the audio clock); --no-audio plays on
the system clock. 'animatronic edit --new X.show --audio voice.wav' makes the show as
'animatronic new' does (one generated track per gesture) and opens it.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("edit", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    sound = p.add_mutually_exclusive_group()
    sound.add_argument("--audio-device", metavar="NAME", default="default",
                       help="sound output while playing: 'default' (the sound card, else the null device), 'null' "
                            "(silent, real time) or a device name (default: default)")
    sound.add_argument("--no-audio", action="store_true", help="play without sound: the playhead follows the system clock")
    p.add_argument("--port", type=port, metavar="PORT",
                   help="also drive servos live on this bus while playing ('sim' for the virtual bus)")
    p.add_argument("--gestures", metavar="DIR", type=Path, help="folder of your gesture files (default: ~/.config/animatronic/gestures)")
    p.add_argument("--new", action="store_true",
                   help="create SHOW if it does not exist: with --audio, every generated track as 'animatronic new' "
                        "makes them; without, an empty show of --duration seconds")
    p.add_argument("--audio", metavar="AUDIO", type=Path, help="with --new: the voice recording of the new show (as 'new --audio')")
    p.add_argument("--rig", default="head", help="with --new: built-in rig name or .rig path (default: head)")
    p.add_argument("--duration", type=duration, metavar="S", help="with --new and no audio: length in seconds (default 30)")
    p.set_defaults(func=run)


def _create(path: Path, args: argparse.Namespace) -> None:
    from animatronic.fileio import check_output_path
    from animatronic.rig import load_rig
    from animatronic.show import Show, save_show

    if args.audio is not None:
        # The same show 'animatronic new' makes (generated tracks, channels), through its
        # own parser so that its options and checks stay in one place.
        from animatronic.cli import build_parser

        argv = ["new", str(path), "--audio", str(args.audio), "--rig", args.rig, "-q"]
        new_args = build_parser().parse_args(argv)
        new_args.func(new_args)
        return
    check_output_path(path)
    load_rig(args.rig, base=path.parent)  # a bad rig name fails before anything is written
    show = Show(rig=args.rig, title=path.stem, duration=args.duration or 30.0)
    save_show(show, path)


def run(args: argparse.Namespace) -> int:
    from animatronic.errors import UserError
    from animatronic.pipeline import audio_warnings, show_duration
    from animatronic.show import load_show

    from animatronic.fileio import exists

    path = Path(args.show)
    if (args.audio is not None or args.duration is not None) and not (args.new and not exists(path)):
        what = "--audio" if args.audio is not None else "--duration"
        raise UserError(
            f"{what} is for a new show (with --new, when SHOW does not exist yet); to choose the sound output "
            "use --audio-device NAME|null or --no-audio", file=path)
    require_terminal("the editor", file=path)
    if not exists(path):
        if not args.new:
            raise UserError("show file not found (use --new to start a new show)", file=path)
        _create(path, args)
    show, rig = load_show(path)
    duration = show_duration(show)
    from animatronic.tui import live

    bus = None
    if args.port:
        bus = live.open_live_servos(show, rig, args.port)

    from animatronic.tui.app import EditorApp

    notes = [str(w) for w in audio_warnings(show)]
    device = None if args.no_audio else args.audio_device
    app = EditorApp(show, rig, duration=duration, audio_device=device, gesture_folder=args.gestures, bus=bus, notes=notes)
    return _run_editor(app, show, rig, bus)


def _run_editor(app, show, rig, bus) -> int:
    """Run the editor. SIGINT, SIGTERM and SIGHUP (a closed terminal) flush unsaved edits to the
    recovery file and leave it (exit 130 / 143 / 129). With live servos, however it ends (quit,
    a signal, a crash) the servos ease to the rest pose, torque stays as configured, and a
    line says so."""
    import asyncio
    import signal

    from animatronic.commands.play import STOP_SIGNALS, HangupSafe

    from animatronic.commands.common import TerminalGone

    stopped: list[int] = []
    gone = TerminalGone()

    def on_signal(signum: int, _frame: object) -> None:
        stopped.append(signum)
        if signum == signal.SIGHUP:
            gone()
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return
        loop.call_soon_threadsafe(_hang_up, app)

    def terminal_gone() -> None:
        # The terminal went and no SIGHUP came (or it did and the editor is still here).
        if not stopped:
            stopped.append(signal.SIGHUP)
        gone()
        try:
            app.call_from_thread(_hang_up, app)
        except Exception:  # noqa: BLE001 - the app has ended meanwhile
            pass

    # SIGINT too: in the editor ctrl+c is a key, so an INT comes from outside (kill, timeout).
    old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    if bus is None:
        try:
            with gone.watch(terminal_gone):
                app.run()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        return 128 + stopped[0] if stopped else _crashed(app)
    real_close = bus.close
    bus.close = lambda **_: None  # the editor closes its transport; the servos rest first
    try:
        with gone.watch(terminal_gone):
            app.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        bus.close = real_close
        rested = _rest(show, rig, bus)
        real_close()
        err = HangupSafe(sys.stderr)
        why = f"stopped by {signal.Signals(stopped[0]).name}; " if stopped else ""
        print(f"{why}servos on {bus.port} {'at rest' if rested else 'NOT at rest'}", file=err)
    return 128 + stopped[0] if stopped else _crashed(app)


def _crashed(app) -> int:
    """1 if the editor ended on an exception (Textual has printed its traceback), else 0:
    a crash must not look like a clean quit to a script."""
    return 1 if app.return_code else 0


def _hang_up(app) -> None:
    """Keep unsaved edits in the recovery file, then leave the editor."""
    try:
        app.flush_recovery()
    except Exception:  # noqa: BLE001 - leaving matters more than the recovery write
        pass
    app.exit()


def _rest(show, rig, bus) -> bool:
    """Ease the servos from where they are to the rest pose, as ``play`` ends."""
    from animatronic.pipeline import render_show
    from animatronic.playback.audio import Transport
    from animatronic.playback.player import Player, bus_frames

    try:
        frames = bus_frames(show, rig, render_show(show, rig).frames, bus.units)
        player = Player(Transport(None, device=None), bus, frames)
        player.stop()  # stopped before it began: it only goes to rest
        player.start(0.0)
        player.wait(15)
        return bool(player.result.rested)
    except Exception:  # noqa: BLE001 - report, do not mask how the editor ended
        return False
