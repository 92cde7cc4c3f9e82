"""``play --osc PORT``: a figure waiting for cues from a show controller (QLab and friends).

The process opens the bus and the audio, then carries out OSC commands (see
:mod:`animatronic.sync.osc` for every message and its reply) until ``/animatronic/quit``,
Ctrl-C or SIGTERM: each play is a new :class:`~animatronic.playback.player.Player` on the
same bus and transport, easing from wherever the servos are into its first frame.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from animatronic.errors import UserError

if TYPE_CHECKING:
    from animatronic.playback.audio import Transport
    from animatronic.playback.player import BusFrames, Player
    from animatronic.servo import ServoBus
    from animatronic.show import Show


class Figure:
    """One show on one bus, played on cue."""

    # Set by :meth:`load` (the first in ``__init__``): the show on cue, its bus and audio.
    show_path: Path
    show: Show
    frames: BusFrames
    transport: Transport
    bus: ServoBus
    duration: float
    lead: float

    def __init__(self, args: argparse.Namespace, err: TextIO) -> None:
        self.args = args
        self.err = err
        self.paths = [Path(args.show)]
        self._loaded = False
        self.player: Player | None = None
        self.held = False
        self.pos = 0.0
        self.last_report: list[str] = []
        self.load(args.show)

    # -- set-up ---------------------------------------------------------------------------

    def load(self, path: str) -> None:
        from animatronic.commands.common import print_warnings
        from animatronic.commands.play import open_transport
        from animatronic.pipeline import render_show
        from animatronic.playback.player import bus_frames, servo_channels
        from animatronic.render import channels_for
        from animatronic.servo import BusError, make_bus, port_units
        from animatronic.show import load_show

        args = self.args
        show, rig = load_show(path)
        result = render_show(show, rig, rate=args.rate, leads=True)
        transport = open_transport(args, show, self.err)
        channels = channels_for(show, rig)
        bus: ServoBus | None = self.bus if self._loaded else None  # another show: same bus
        if bus is None:
            spec = args.port or show.bus.port
            bus = make_bus(spec, baud=args.baud or show.bus.baud, channels=servo_channels(channels, port_units(spec)))
            try:
                bus.open()
            except BusError:
                transport.close()
                raise
        frames = bus_frames(show, rig, result.frames, bus.units)
        print_warnings(result.warnings + frames.warnings)
        missing = bus.configure(frames.servos, speeds=frames.speeds, watchdog_ms=1000.0)
        for dxl_id in missing:
            print(f"warning: {bus.id_name(dxl_id)} did not answer on {bus.port}; the show goes on without it", file=self.err)
        if self._loaded:
            self.transport.close()
        self.show_path, self.show, self.frames, self.transport, self.bus = Path(path), show, frames, transport, bus
        self._loaded = True
        self.duration = result.duration
        self.lead = (args.lead_ms if args.lead_ms is not None else show.bus.lead_ms) / 1000.0
        self.pos = 0.0

    # -- state ----------------------------------------------------------------------------

    def status(self) -> tuple[str, float, str, float]:
        p = self.player
        if p is not None and p.running:
            st = p.status()
            return st.phase, min(max(st.position, 0.0), self.duration), self.show_path.name, self.duration
        return "idle", self.pos, self.show_path.name, self.duration

    def _finish(self, *, hold: bool) -> None:
        """Stop the player (easing to rest, or holding the pose) and wait for it."""
        p = self.player
        if p is None:
            return
        if p.running:
            if hold:
                p.rest_at_end = False
            p.stop()
        p.wait(15)
        self.held = not p.result.rested
        self.last_report = p.result.report_lines(self.bus)
        self.player = None

    def poll(self) -> None:
        """Notice a play that ended by itself (the end of the show)."""
        p = self.player
        if p is not None and p.done.is_set():
            self.pos = self.duration if not p.result.stopped else self.pos
            self._finish(hold=True)

    # -- commands ------------------------------------------------------------------------------

    def play(self, at: float | None = None) -> str:
        from animatronic.playback.player import Player

        self.poll()
        if self.player is not None:
            if at is None:
                return "already playing"
            return self.seek(at)
        start = self.pos if at is None else at
        if start >= self.duration - 1e-6:
            start = 0.0
        start = min(max(start, 0.0), self.duration)
        self.player = Player(self.transport, self.bus, self.frames, lead=self.lead, monitor_hz=self.args.monitor_hz)
        self.player.start(start)
        self.pos = start
        return f"playing from {start:.2f} s"

    def stop(self) -> str:
        from animatronic.playback.player import Player

        held = self.player is None and self.held
        self._finish(hold=False)
        if held:
            # Paused (servos holding a pose): one frame where they are, then the ease to rest.
            p = Player(self.transport, self.bus, self.frames, lead=self.lead, monitor_hz=0, end=self.pos + 1.0 / self.frames.rate)
            p.start(self.pos)
            p.wait(15)
        self.held = False
        self.pos = 0.0
        return "stopped at rest"

    def pause(self) -> str:
        if self.player is not None and self.player.running and self.transport.when(self.pos) is not None:
            self.pos = min(max(self.transport.position(), 0.0), self.duration)  # else still easing in: pos is its start
        self._finish(hold=True)
        return f"paused at {self.pos:.2f} s"

    def seek(self, t: float) -> str:
        t = min(max(t, 0.0), self.duration)
        playing = self.player is not None and self.player.running
        self._finish(hold=True)
        self.pos = t
        if playing:
            return self.play()
        return f"at {t:.2f} s"

    def switch(self, name: str) -> str:
        self._finish(hold=False)
        path = self._resolve(name)
        self.load(str(path))
        return f"loaded {path.name}"

    def _resolve(self, name: str) -> Path:
        for p in self.paths:
            if name in (p.name, p.stem, str(p)):
                return p
        cand = Path(name)
        # os.path.exists: a name from the network may be too long for a path (OSError).
        if not cand.is_absolute() and not os.path.exists(cand):
            cand = self.paths[0].parent / name
        if not os.path.exists(cand):
            raise UserError(f"no show {name!r} (give a path, or the name of one on the command line)")
        self.paths.append(cand)
        return cand

    def close(self) -> None:
        self._finish(hold=False)
        self.bus.close(torque_off=self.args.torque_off_at_end)
        self.transport.close()


def run_osc(args: argparse.Namespace) -> int:
    from animatronic.servo import EXIT_FAULT, BusError
    from animatronic.sync.osc import PREFIX, OscServer

    err = sys.stderr
    if args.sync is not None:
        raise UserError("--osc and --sync do not go together yet: a figure takes its cues from one place", where="--osc")
    if not 0 <= args.osc <= 65535:
        raise UserError(f"--osc must be a UDP port 1..65535 (0: any free port), got {args.osc}", where="--osc")
    try:
        fig = Figure(args, err)
    except BusError as exc:
        print(f"animatronic: error: {exc}", file=err)
        return EXIT_FAULT
    try:
        server = OscServer(args.osc, fig.status, host=args.osc_bind).start()
    except OSError as exc:
        fig.close()
        raise UserError(f"cannot listen on {args.osc_bind}:{args.osc} ({exc.strerror})", where="--osc") from None
    quit_sig: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        quit_sig.append(signum)

    from animatronic.commands.play import STOP_SIGNALS  # SIGHUP too: a closed terminal

    old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    print(f"waiting for OSC on {args.osc_bind}:{server.port} ({PREFIX}play, stop, pause, seek, show, status, quit); "
          f"show {fig.show_path.name} on {fig.bus.describe()}", file=err, flush=True)
    try:
        while not quit_sig:
            fig.poll()
            try:
                cmd = server.commands.get(timeout=0.1)
            except queue.Empty:
                continue
            address = PREFIX + cmd.name
            try:
                if cmd.name == "quit":
                    server.reply(cmd.reply_to, PREFIX + "ok", "quit", "bye")
                    break
                what = {"play": lambda: fig.play(*cmd.args), "stop": fig.stop, "pause": fig.pause,
                        "seek": lambda: fig.seek(*cmd.args), "show": lambda: fig.switch(*cmd.args)}[cmd.name]()
                server.reply(cmd.reply_to, PREFIX + "ok", cmd.name, what)
                if not args.quiet:
                    print(f"osc {address} {' '.join(map(str, cmd.args))}: {what}", file=err, flush=True)
            except (UserError, BusError) as exc:
                server.error(cmd.reply_to, address, str(exc))
                print(f"osc {address}: error: {exc}", file=err, flush=True)
        return 128 + quit_sig[0] if quit_sig else 0
    finally:
        server.close()
        fig.close()
        for line in fig.last_report:
            print(f"last play: {line}", file=err)
        for s, h in old.items():
            signal.signal(s, h)
