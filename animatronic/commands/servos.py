"""``animatronic servos ...``: talk to a servo bus directly.

A command group: each subcommand is a ``(name, help, description, add_arguments, run)``
entry in :data:`SUBCOMMANDS`, so another one (calibrate, monitor, set-id, set-baud) is
one more function pair and one more line. :func:`add_port_arguments` and
:func:`open_port` give every subcommand the same ``--port``/``--baud`` handling.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass

HELP = "servo bus tools: scan a bus, serve a virtual bus"

DESCRIPTION = """\
Talk to a servo bus without a show.

  scan   list every servo that answers (id, model, firmware, position, limits)
  sim    serve a virtual Dynamixel bus on a pseudo-terminal and show its servos live;
         play a show on it from another terminal with --port PATH

Ports: 'sim' (a virtual bus), a serial port such as /dev/ttyUSB0 (Dynamixel), or
maestro:PATH. USB-serial adapters (FTDI, U2D2) hold every reply for their latency timer,
16 ms by default: set it to 1 ms
(echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer).
"""


@dataclass(frozen=True)
class Subcommand:
    name: str
    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def add_port_arguments(p: argparse.ArgumentParser, *, default: str | None = None) -> None:
    """The ``--port`` and ``--baud`` options every subcommand shares."""
    p.add_argument("--port", required=default is None, default=default, metavar="PORT",
                   help="sim, a serial port (Dynamixel, e.g. /dev/ttyUSB0) or maestro:PATH")
    p.add_argument("--baud", type=int, default=1_000_000, metavar="N", help="Dynamixel baud rate (default 1000000)")


def open_port(args: argparse.Namespace, *, sim_ids: list[int] | None = None):
    """Open the bus of ``args.port`` (a virtual bus gets ``sim_ids``, default 1–9)."""
    from animatronic.servo import make_bus
    from animatronic.show.model import Channel

    ids = sim_ids or list(range(1, 10))
    channels = [Channel(string=str(i), id=i) for i in ids]
    bus = make_bus(args.port, baud=args.baud, channels=channels)
    bus.open()
    return bus


# -- scan ---------------------------------------------------------------------------------


def _scan_arguments(p: argparse.ArgumentParser) -> None:
    add_port_arguments(p)


def _scan(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from animatronic.servo import EXIT_FAULT, BusError
    from animatronic.servo.dynamixel import DynamixelBus, latency_advice, latency_timer

    try:
        bus = open_port(args)
    except BusError as exc:
        print(f"animatronic: error: {exc}", file=sys.stderr)
        return EXIT_FAULT
    try:
        if not isinstance(bus, DynamixelBus):
            print("animatronic: error: scan needs a Dynamixel bus (a Maestro cannot list its servos)", file=sys.stderr)
            return EXIT_FAULT
        try:
            found = bus.scan()
        except BusError as exc:
            print(f"animatronic: error: {exc}", file=sys.stderr)
            return EXIT_FAULT
        console = Console(highlight=False)
        if not console.is_terminal:
            console.width = max(console.width, 120)
        console.print(f"{bus.describe()}: {len(found)} servo{'s' * (len(found) != 1)}")
        if found:
            t = Table()
            for col in ("id", "model", "firmware", "position", "torque", "mode", "limits", "volts", "°C"):
                t.add_column(col, justify="left" if col in ("model", "limits") else "right")
            for s in found:
                x = s.extra
                limits = f"{x['min_position_limit']}..{x['max_position_limit']}" if "min_position_limit" in x else ""
                t.add_row(
                    str(s.id), s.model_name, str(s.firmware), "" if s.position is None else str(s.position),
                    "on" if s.torque else "off", str(x.get("operating_mode", "")), limits,
                    f"{x['present_input_voltage'] / 10:.1f}" if "present_input_voltage" in x else "",
                    str(x.get("present_temperature", "")),
                )
            console.print(t)
        if bus.kind != "sim":
            lt = latency_timer(bus.port)
            advice = latency_advice(bus.port)
            if advice:
                console.print(f"tip: {advice}")
            elif lt is not None:
                console.print(f"USB latency timer: {lt} ms (good)")
            else:
                console.print("tip: on a USB-serial adapter (FTDI, U2D2) set the latency timer to 1 ms "
                              "(/sys/bus/usb-serial/devices/ttyUSB*/latency_timer); the default 16 ms delays every reply")
        return 0
    finally:
        bus.close()


# -- sim ----------------------------------------------------------------------------------


def _sim_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ids", default="1-9", metavar="LIST", help="servo ids, e.g. 1-9 or 1,2,5 (default 1-9)")
    p.add_argument("--model", default="XL330-M288", metavar="NAME",
                   help="servo model: XL330-M288, XL330-M077, XL430-W250, XM430-W350, XM430-W210")
    p.add_argument("--position", type=int, default=2048, metavar="TICKS", help="power-up position (default 2048)")
    p.add_argument("--once", action="store_true", help="print the port and one snapshot, then keep serving without a live view")


def parse_ids(text: str) -> list[int]:
    """``"1-3,7"`` → ``[1, 2, 3, 7]``."""
    from animatronic.errors import UserError

    ids: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-", 1)
                ids += list(range(int(a), int(b) + 1))
            elif part.strip():
                ids.append(int(part))
    except ValueError:
        raise UserError(f"--ids: expected numbers like 1-9 or 1,2,5, got {text!r}") from None
    bad = [i for i in ids if not 0 <= i <= 252]
    if bad or not ids:
        raise UserError(f"--ids: Dynamixel ids are 0..252, got {text!r}")
    return sorted(set(ids))


def _sim(args: argparse.Namespace) -> int:
    import signal
    import threading

    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    from animatronic.errors import UserError
    from animatronic.servo.controltable import MODEL_BY_NAME
    from animatronic.servo.sim import VirtualBus

    ids = parse_ids(args.ids)
    model = MODEL_BY_NAME.get(args.model.lower())
    if model is None:
        raise UserError(f"--model: unknown model {args.model!r}; known: {', '.join(m.name for m in MODEL_BY_NAME.values())}")
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    console = Console(highlight=False)
    with VirtualBus({i: model.number for i in ids}, positions={i: args.position for i in ids}) as vb:
        print(f"virtual Dynamixel bus on {vb.port}: {len(ids)} × {model.name}, ids {args.ids}", flush=True)
        print(f"play on it with: animatronic play SHOW --port {vb.port}   (Ctrl-C here to stop)", flush=True)

        def table() -> Table:
            snap = vb.snapshot()
            counts = vb.counts()
            t = Table(title=f"{vb.port}: {counts['packets']} packets, {counts['corrupt_in']} corrupt", title_justify="left")
            for col in ("id", "model", "torque", "goal", "present", "moving"):
                t.add_column(col, justify="right")
            for i, s in snap.items():
                t.add_row(str(i), s["model"], "on" if s["torque"] else "off", str(s["goal"]), str(s["present"]), "yes" if s["moving"] else "")
            return t

        if args.once or not console.is_terminal:
            console.print(table())
            stop.wait()
        else:
            with Live(table(), console=console, refresh_per_second=10) as live:
                while not stop.wait(0.1):
                    live.update(table())
    return 0


SUBCOMMANDS: list[Subcommand] = [
    Subcommand("scan", "list the servos on a bus (id, model, firmware, position, limits)",
               "Broadcast-ping a Dynamixel bus and read each servo's model, firmware, present "
               "position, torque, operating mode, position limits, voltage and temperature.",
               _scan_arguments, _scan),
    Subcommand("sim", "serve a virtual Dynamixel bus and show its servos live",
               "Serve a virtual Dynamixel bus (real Protocol 2.0 on a pseudo-terminal) and show "
               "each servo's goal and present position live. In another terminal: "
               "animatronic play SHOW --port PATH (the path it prints).",
               _sim_arguments, _sim),
]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("servos", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    group = p.add_subparsers(dest="servos_command", metavar="SUBCOMMAND")
    for sc in SUBCOMMANDS:
        q = group.add_parser(sc.name, help=sc.help, description=sc.description)
        sc.add_arguments(q)
        q.set_defaults(func=sc.run)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
