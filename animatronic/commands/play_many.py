"""``play A.show B.show ...``: several figures, each show on its own bus, on one clock."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from animatronic.errors import UserError


def run_many(args: argparse.Namespace) -> int:
    from animatronic.commands.common import print_warnings
    from animatronic.commands.play import WATCHDOG_MS, open_transport
    from animatronic.pipeline import render_show
    from animatronic.playback.player import Player, bus_frames, servo_channels
    from animatronic.playback.shared import SharedSource
    from animatronic.render import channels_for
    from animatronic.servo import EXIT_FAULT, BusError, ServoBus, make_bus, port_units
    from animatronic.show import load_show

    err = sys.stderr
    for opt, given in (("--sync", args.sync), ("--log", args.log), ("--port", args.port)):
        if given:
            raise UserError(f"{opt} is for one show; with several, each plays on its own [bus] port", where=opt)
    paths = [args.show, *args.more_shows]
    figures = []
    for path in paths:
        show, rig = load_show(path)
        result = render_show(show, rig, rate=args.rate, leads=True)
        figures.append((path, show, rig, result))
    first = figures[0][1]
    transport = open_transport(args, first, err)
    shared = SharedSource(transport, len(figures))
    buses: list[ServoBus] = []
    players: list[Player] = []
    interrupted: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        interrupted.append(signum)
        for p in players:
            p.stop(abort=len(interrupted) > 1)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for path, show, rig, result in figures:
            channels = channels_for(show, rig)
            bus = make_bus(show.bus.port, baud=args.baud or show.bus.baud, channels=servo_channels(channels, port_units(show.bus.port)))
            bus.open()
            buses.append(bus)
            frames = bus_frames(show, rig, result.frames, bus.units)
            print_warnings(result.warnings + frames.warnings)
            missing = bus.configure(frames.servos, speeds=frames.speeds, watchdog_ms=WATCHDOG_MS)
            for dxl_id in missing:
                print(f"warning: {Path(path).name}: {bus.id_name(dxl_id)} did not answer on {bus.port}", file=err)
            lead = (args.lead_ms if args.lead_ms is not None else show.bus.lead_ms) / 1000.0
            players.append(Player(shared, bus, frames, lead=lead, end=args.end, monitor_hz=args.monitor_hz, clock_timeout=30.0))
            print(f"figure {Path(path).name} on {bus.describe()}", file=err)
        audio = "no audio" if transport.device_name is None else f"audio of {Path(paths[0]).name}: {transport.backend}"
        print(f"playing {len(players)} figures on one clock ({audio})", file=err)
        for p in players:
            p.start(args.start or 0.0)
        for p in players:
            while not p.wait(0.25):
                pass
        fault = False
        for path, p, bus in zip(paths, players, buses):
            for line in p.result.report_lines(bus):
                print(f"{Path(path).name}: {line}", file=err)
            if p.result.fault:
                fault = True
                print(f"animatronic: error: {Path(path).name}: {p.result.fault}", file=err)
        if interrupted:
            return 128 + interrupted[0]
        return EXIT_FAULT if fault else 0
    except BusError as exc:
        print(f"animatronic: error: {exc}", file=err)
        return EXIT_FAULT
    finally:
        for p in players:
            if p.started:
                p.stop()
                p.wait(15)
        for bus in buses:
            bus.close(torque_off=args.torque_off_at_end)
        transport.close()
        for s, h in old.items():
            signal.signal(s, h)
