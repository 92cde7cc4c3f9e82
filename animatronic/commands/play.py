"""``animatronic play SHOW``: play a show on servos in sync with its audio."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from animatronic.commands.common import (
    add_show_argument, baud, check_span, frame_rate, lead_ms, number, port, print_warnings, show_time, udp_port,
)
from animatronic.fileio import HangupSafe

HELP = "play a show: audio out and servo frames in sync (Dynamixel, Maestro, or the virtual bus)"

DESCRIPTION = """\
Play SHOW's audio and send its frames to the servos, one frame every 1/rate s (100 Hz
by default). The audio device's clock is the master: each frame goes out when the
listener hears its moment (minus the lead), so the servos never drift from the sound.

Ports (--port, default: the show's [bus] port, usually 'sim'):
  sim             a virtual Dynamixel bus (one XL330 per string) served on a
                  pseudo-terminal; the real Dynamixel code drives it
  PATH            Dynamixel X-series servos (Protocol 2.0) on a serial port,
                  e.g. /dev/ttyUSB0 (set the FTDI latency timer to 1 ms)
  maestro:PATH    a Pololu Maestro (Mini Maestro 12/18/24), e.g. maestro:/dev/ttyACM0

Audio: the default device; --audio-device NAME (or part of a name); --audio-device null
for miniaudio's null device (silent, real time); without a sound card it falls back to
null with a warning. --no-audio plays the servos on the system clock.

Safety: frames are clamped to each channel's limits and speed; the servos ease from
where they are into the first frame and, at the end, on Ctrl-C, SIGTERM or SIGHUP (the
terminal or the SSH session closed) and on any fault, ease to the rest pose (a second Ctrl-C goes there at once). Torque stays on
unless --torque-off-at-end. A servo missing at start is reported and left out (or the
show stops, with --strict); a servo that stops answering is reported once; a port that
disappears ends the show (exit status 1).

At the end a report: frames sent, late frames, interval jitter, audio–servo offset,
errors per servo. --log FILE.csv writes every frame sent with its send time.
"""

#: A Bus Watchdog that outlasts a hiccup but stops the servos soon after a crash.
WATCHDOG_MS = 1000.0

#: Signals that end a show like Ctrl-C: ease to rest, torque as configured, the report.
#: SIGHUP is a closed terminal or a lost SSH session, the common end on a Pi.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

__all__ = ["STOP_SIGNALS", "HangupSafe", "WATCHDOG_MS", "register"]


def register(sub: argparse._SubParsersAction) -> None:
    from animatronic.commands import play_sync

    p = sub.add_parser("play", help=HELP, description=DESCRIPTION, epilog=play_sync.EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.add_argument("more_shows", nargs="*", metavar="SHOW",
                   help="more figures: each show on its own bus (its [bus] port), all on the first show's clock")
    p.add_argument("--port", type=port, metavar="PORT", help="sim, a serial port (Dynamixel), or maestro:PATH (default: the show's bus.port)")
    p.add_argument("--baud", type=baud, metavar="N", help="Dynamixel baud rate (default: the show's bus.baud, usually 1000000)")
    audio = p.add_mutually_exclusive_group()
    audio.add_argument("--audio-device", "--audio", dest="audio_device", metavar="NAME", default="default",
                       help="audio output: 'default', 'null', or a device name (default: default)")
    audio.add_argument("--no-audio", action="store_true", help="no sound: servos on the system clock")
    p.add_argument("--start", type=show_time, metavar="S", help="start at this show time (s)")
    p.add_argument("--end", type=show_time, metavar="S", help="stop at this show time (s)")
    p.add_argument("--lead-ms", type=lead_ms, metavar="N", help="servos run N ms ahead of the sound (default: the show's bus.lead_ms)")
    p.add_argument("--audio-latency-ms", type=number(0, 2000, unit="ms"), metavar="N",
                   help="output latency of the audio device (default: what miniaudio buffers, 20 ms)")
    p.add_argument("--log", metavar="FILE.csv", help="write every frame sent, with its send time, to a CSV file")
    p.add_argument("--strict", action="store_true", help="stop (exit 1) if a servo is missing at start")
    p.add_argument("--torque-off-at-end", action="store_true", help="turn torque off after reaching the rest pose")
    p.add_argument("--monitor-hz", type=number(0, 1000, unit="Hz"), default=10.0, metavar="HZ",
                   help="read back positions this often to notice lost servos (0: never; default 10)")
    p.add_argument("--rate", type=frame_rate, metavar="HZ", help="frame rate (default: the show's, usually 100 Hz)")
    p.add_argument("-q", "--quiet", action="store_true", help="no live status line")
    play_sync.register(p)
    p.add_argument("--osc", type=udp_port, metavar="PORT",
                   help="wait for OSC commands on this UDP port (/animatronic/play, /stop, /seek, /show, status queries; see README)")
    p.add_argument("--osc-bind", default="0.0.0.0", metavar="ADDR", help="address the OSC port listens on (default: all)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from animatronic.commands import play_sync
    from animatronic.fileio import check_output_path
    from animatronic.playback.player import Player, bus_frames, servo_channels
    from animatronic.servo import EXIT_FAULT, BusError, make_bus, port_units
    from animatronic.show import load_show

    play_sync.validate(args)
    if args.osc is not None:
        from animatronic.commands.play_osc import run_osc

        return run_osc(args)
    if args.more_shows:
        from animatronic.commands.play_many import run_many

        return run_many(args)
    show, rig = load_show(args.show)
    log_path = None
    if args.log:
        protect = tuple(p for p in (Path(args.show), show.audio_path()) if p is not None)
        log_path = check_output_path(args.log, protect=protect)
    from animatronic.commands.progress import render_with_progress

    result = render_with_progress(show, rig, rate=args.rate, leads=True)
    check_span(args.start, args.end, result.duration, file=args.show)
    at = args.start or 0.0
    lead = (args.lead_ms if args.lead_ms is not None else show.bus.lead_ms) / 1000.0
    # A closed terminal (SIGHUP) makes every write to it fail: the show must still end at rest.
    err = HangupSafe(sys.stderr)

    transport = open_transport(args, show, err)

    try:
        sync = play_sync.make_source(args, show, transport, result.frames.rate)
    except BaseException:
        transport.close()
        raise
    channels = result.channels
    spec = args.port or show.bus.port
    bus = make_bus(spec, baud=args.baud or show.bus.baud, channels=servo_channels(channels, port_units(spec)))
    try:
        bus.open()
    except BaseException as exc:
        sync.close()
        transport.close()
        if not isinstance(exc, BusError):
            raise
        print(f"animatronic: error: {exc}", file=err)
        return EXIT_FAULT
    frames = bus_frames(show, rig, result.frames, bus.units)
    print_warnings(result.warnings + frames.warnings)

    interrupted: list[int] = []
    player = Player(sync.source, bus, frames, lead=lead, end=args.end, monitor_hz=args.monitor_hz,
                    clock_timeout=None if sync.role == "remote" else 5.0)

    from animatronic.commands.common import TerminalGone

    gone = TerminalGone()

    def on_signal(signum: int, _frame: object) -> None:
        if signum == signal.SIGHUP:
            gone()  # the terminal is gone: the report goes nowhere rather than failing
        interrupted.append(signum)
        player.stop(abort=len(interrupted) > 1)

    # Under nohup SIGHUP is ignored on purpose: then the show goes on after a logout.
    old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        try:
            missing = bus.configure(frames.servos, speeds=frames.speeds, watchdog_ms=WATCHDOG_MS)
        except BusError as exc:
            print(f"animatronic: error: {exc}", file=err)
            return EXIT_FAULT
        advice = _latency_advice(bus)
        if advice:
            print(f"tip: {advice}", file=err)
        _check_budget(bus, frames.rate, args.monitor_hz, err)
        for dxl_id in missing:
            print(f"{'error' if args.strict else 'warning'}: {bus.id_name(dxl_id)} did not answer on {bus.port}"
                  + ("" if args.strict else "; the show goes on without it"), file=err)
        if missing and args.strict:
            return EXIT_FAULT
        if not bus.active.any():
            print(f"animatronic: error: no servo answered on {bus.port}", file=err)
            return EXIT_FAULT
        audio_desc = "no audio" if transport.device_name is None else f"audio: {transport.backend}"
        print(f"playing {args.show} on {bus.describe()}, {audio_desc}, {frames.rate:g} Hz, lead {lead * 1e3:g} ms", file=err)
        if sync.description:
            print(sync.description, file=err)
        player.start(at)
        live = err.isatty() and not args.quiet
        while not player.wait(0.25):
            _drain(player, err, live)
            if live:
                s = player.status()
                err.write(f"\r{s.phase:>14}  t {s.position:7.2f} s  frame {s.frame + 1}/{s.frames}  late {s.late}  offset {s.offset_ms:+.2f} ms\x1b[K")
                err.flush()
        _drain(player, err, live)
        if live:
            err.write("\r\x1b[K")
        res = player.result
        for line in res.report_lines(bus) + sync.report_lines():
            print(line, file=err)
        if interrupted:
            print(f"stopped by {signal.Signals(interrupted[0]).name}; servos {'at rest' if res.rested else 'NOT at rest'}", file=err)
        if log_path is not None:
            _write_log(log_path, res, frames)
        if res.fault:
            print(f"animatronic: error: {res.fault}" + ("" if res.rested else "; the servos could not be sent to rest"), file=err)
            return EXIT_FAULT
        if interrupted:
            return 128 + interrupted[0]
        return 0
    finally:
        if player.started:
            player.stop()
            player.wait(15)
        sync.close()
        bus.close(torque_off=args.torque_off_at_end)
        transport.close()
        for signum, handler in old.items():
            signal.signal(signum, handler)


def open_transport(args: argparse.Namespace, show, err):
    """The audio transport ``play`` plays on (the system clock without audio or as a remote)."""
    from animatronic.playback.audio import Transport, load_audio

    if args.no_audio or args.sync in ("remote", "ltc"):
        return Transport(None, device=None)
    if show.audio_path() is None:
        print("note: the show has no audio; the servos play on the system clock", file=err)
        return Transport(None, device=None)
    repaired: list[str] = []  # NaN/inf samples replaced by silence
    samples, sr = load_audio(show.audio_path(), warnings=repaired)
    transport = Transport(samples, sr, device=args.audio_device, latency_ms=args.audio_latency_ms)
    transport.open()
    for w in repaired + transport.warnings:
        print(f"warning: {w}", file=err)
    return transport


def _check_budget(bus, rate: float, monitor_hz: float, err) -> None:
    """Refuse a show whose frames cannot cross the wire in time; warn when the read-back
    that notices lost servos does not fit between frames."""
    from animatronic.errors import UserError

    budget = getattr(bus, "budget", None)
    if budget is None or not bus.active.any():
        return
    b = budget(rate, monitor=monitor_hz > 0)
    n = int(bus.active.sum())
    if not b.fits:
        raise UserError(
            f"one frame for {n} servos takes {b.write_ms:.2f} ms on the wire at {bus.baud} baud, longer than the "
            f"{b.period_ms:.2f} ms between frames at {rate:g} Hz; raise the servos' baud rate "
            f"(animatronic servos set-baud) or lower --rate", where="--rate")
    if monitor_hz > 0 and not b.read_fits:
        print(f"warning: at {bus.baud} baud the read-back of {n} servos ({b.read_ms:.2f} ms) does not fit between "
              f"frames ({b.period_ms - b.write_ms:.2f} ms free); a lost servo may go unnoticed (--monitor-hz 0 "
              f"turns the read-back off, a higher baud rate makes room)", file=err)


def _latency_advice(bus) -> str | None:
    from animatronic.servo.dynamixel import DynamixelBus, latency_advice

    if isinstance(bus, DynamixelBus) and bus.kind != "sim":
        return latency_advice(bus.port)
    return None


def _drain(player, err, live: bool) -> None:
    while not player.events.empty():
        msg = player.events.get()
        err.write(("\r\x1b[K" if live else "") + f"warning: {msg}\n")
    err.flush()


def _write_log(path: Path, res, frames) -> None:
    """Every frame sent: index, show time, due and send time (s since the show started),
    how late (ms), and the values sent per string."""
    import numpy as np

    from animatronic.csvout import write_csv
    from animatronic.fileio import atomic_write

    k, due, sent = res.log.view()
    values = frames.values[k]
    header = ["frame", "time_s", "due_s", "sent_s", "late_ms", *[c.string for c in frames.channels]]
    cols = [k, frames.t[k], due - res.t_ref, sent - res.t_ref, (sent - due) * 1e3, *values.T]
    dec = 0 if frames.units == "ticks" else 2
    with atomic_write(path, "wb") as fh:
        write_csv(fh, header, [np.asarray(c) for c in cols], [0, 3, 6, 6, 3] + [dec] * len(frames.channels))
