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

HELP = "servo bus tools: scan, monitor, set ids and baud rates, calibrate a show to the robot"

DESCRIPTION = """\
Talk to a servo bus: bring up a robot and fit a show to it.

  scan       list every servo that answers (id, model, firmware, position, limits)
  monitor    a live table of every servo: position, goal, load, voltage, temperature, errors
  set-id     give a servo a new id (one servo at a time: new servos all answer at id 1)
  set-baud   change a servo's baud rate
  calibrate  a guided screen per string: find taut, the pull direction and max pull,
             and write them into the show's [channels.X]
  sim        serve a virtual Dynamixel bus on a pseudo-terminal and show its servos live;
             use it from another terminal with --port PATH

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
    from animatronic.commands.common import baud, port

    p.add_argument("--port", type=port, required=default is None, default=default, metavar="PORT",
                   help="sim, a serial port (Dynamixel, e.g. /dev/ttyUSB0) or maestro:PATH")
    p.add_argument("--baud", type=baud, default=1_000_000, metavar="N", help="Dynamixel baud rate (default 1000000)")


def add_protocol_argument(p: argparse.ArgumentParser, help: str) -> None:
    """``--protocol 1|2``: which Dynamixel protocol the servos speak (default 2)."""
    p.add_argument("--protocol", type=int, choices=(1, 2), default=2, metavar="1|2", help=help)


#: Said when nothing answers in Protocol 2.0 (the servos may be AX/MX ones).
HINT_PROTOCOL_1 = "AX/MX servos speak Protocol 1.0: add --protocol 1"


def open_dynamixel(args: argparse.Namespace, *, what: str, sim_positions: dict[int, int] | None = None, strings=None):
    """Open ``args.port`` as a Dynamixel bus (``sim``: a virtual one with ``sim_positions``,
    default ids 1–9 at 2048, and ``strings`` on their spools).

    Raises :class:`UserError` for bad input (a Maestro, a rate no servo runs at, a port
    that does not exist) and :class:`BusError` for a port that exists but fails.
    """
    from animatronic.errors import UserError
    from animatronic.servo import parse_port
    from animatronic.servo.controltable import baud_code
    from animatronic.servo.dynamixel import DynamixelBus
    from animatronic.servo.simbus import SimBus

    kind, path = parse_port(args.port)
    if kind == "maestro":
        raise UserError(f"{what} needs Dynamixel servos (a Maestro has no control table to read back)")
    try:
        baud_code(args.baud)
    except ValueError as exc:
        raise UserError(f"--baud: {exc}") from None
    if kind == "sim":
        # A virtual bus of the protocol asked for: XL330-M288s, or AX-12As for Protocol 1.0.
        ax = getattr(args, "protocol", 2) == 1
        positions = sim_positions or {i: 512 if ax else 2048 for i in range(1, 10)}
        bus: DynamixelBus = SimBus(positions, baud=args.baud, strings=strings,
                                   models={i: 12 for i in positions} if ax else None)
    else:
        bus = DynamixelBus(path, args.baud)
    bus.open()  # a port that does not exist: UserError (exit 2)
    return bus


def _ping_progress():
    """The bar of a Protocol 1.0 sweep, id by id (seconds on a real bus, more on the
    virtual one): only on a terminal, only for a sweep of 20 ids or more."""
    from animatronic.commands.progress import AnalysisProgress

    return AnalysisProgress("pinging (Protocol 1.0)", min_total=20, unit="ids")


def _fault(exc: BaseException) -> int:
    from animatronic.servo import EXIT_FAULT

    print(f"animatronic: error: {exc}", file=sys.stderr)
    return EXIT_FAULT


def _with_bus(args: argparse.Namespace, what: str, fn):
    """Open the Dynamixel bus of ``args``, return ``(fn(bus), port)``, close it.
    Raises UserError (bad input) or BusError (the port or a servo failed)."""
    bus = open_dynamixel(args, what=what)
    try:
        return fn(bus), bus.port
    finally:
        bus.close()


def open_port(args: argparse.Namespace, *, sim_ids: list[int] | None = None, protocol: int = 2):
    """Open the bus of ``args.port`` (a virtual bus gets ``sim_ids``, default 1–9: XL330s,
    or AX-12As for ``protocol`` 1)."""
    from animatronic.servo import ServoChannel, make_bus

    ids = sim_ids or list(range(1, 10))
    channels = [ServoChannel(id=i, protocol=protocol, rest=512 if protocol == 1 else 2048) for i in ids]
    bus = make_bus(args.port, baud=args.baud, channels=channels)
    bus.open()
    return bus


# -- scan ---------------------------------------------------------------------------------


def _scan_arguments(p: argparse.ArgumentParser) -> None:
    add_port_arguments(p)
    add_protocol_argument(p, "2 (default): one broadcast ping finds every X-series servo; 1: AX/MX servos "
                             "with Protocol 1.0, pinged id by id (no broadcast ping in 1.0)")
    p.add_argument("--ids", metavar="LIST", help="only these ids, e.g. 1-20 (default: all, 0..252)")


def _scan(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from animatronic.servo import EXIT_FAULT, BusError
    from animatronic.servo.dynamixel import DynamixelBus, latency_advice, latency_timer

    ids = parse_ids(args.ids) if args.ids else None
    try:
        bus = open_port(args, protocol=args.protocol)
    except BusError as exc:
        print(f"animatronic: error: {exc}", file=sys.stderr)
        return EXIT_FAULT
    try:
        if not isinstance(bus, DynamixelBus):
            print("animatronic: error: scan needs a Dynamixel bus (a Maestro cannot list its servos)", file=sys.stderr)
            return EXIT_FAULT
        try:
            with _ping_progress() as bar:
                found = bus.scan(protocol=args.protocol, ids=ids, progress=bar)
        except BusError as exc:
            print(f"animatronic: error: {exc}", file=sys.stderr)
            return EXIT_FAULT
        console = Console(highlight=False)
        if not console.is_terminal:
            console.width = max(console.width, 120)
        console.print(f"{bus.describe()}: {len(found)} servo{'s' * (len(found) != 1)}")
        if not found:
            rate = "X-series servos leave the factory at 57600" if args.protocol == 2 else "AX/MX servos leave the factory at 1000000"
            console.print(f"none answered: another rate ({rate}; --baud)?"
                          + (f" {HINT_PROTOCOL_1}" if args.protocol == 2 else " X-series servos: leave out --protocol 1"))
        if found:
            t = Table()
            for col in ("id", "model", "firmware", "position", "torque", "mode", "limits", "volts", "°C"):
                t.add_column(col, justify="left" if col in ("model", "limits") else "right")
            for s in found:
                x = s.extra
                lo, hi = x.get("min_position_limit", x.get("cw_angle_limit")), x.get("max_position_limit", x.get("ccw_angle_limit"))
                mode = x.get("operating_mode", "" if "cw_angle_limit" not in x else "wheel" if lo == hi == 0 else "joint")
                volts = x.get("present_input_voltage", x.get("present_voltage"))
                t.add_row(
                    str(s.id), s.model_name, str(s.firmware), "" if s.position is None else str(s.position),
                    "on" if s.torque else "off", str(mode), "" if lo is None else f"{lo}..{hi}",
                    "" if volts is None else f"{volts / 10:.1f}", str(x.get("present_temperature", "")),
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
                   help="servo model (its control table from ROBOTIS's model files): XL330-M288, XL330-M077, "
                        "XL430-W250, 2XL430-W250, XM430-W350, XM430-W210, XM540-W270, XM540-W150; Protocol 1.0: "
                        "AX-12A, AX-18A, MX-28, MX-64, MX-106 (default XL330-M288)")
    from animatronic.commands.common import baud, number

    p.add_argument("--protocol", type=int, choices=(1, 2), metavar="1|2",
                   help="Protocol Type of X-series servos (1: they speak Protocol 1.0 with their X-series table)")
    p.add_argument("--position", type=number(0, 4095, integer=True), metavar="TICKS",
                   help="power-up position (default: the middle, 2048; 512 on an AX)")
    p.add_argument("--baud", type=baud, metavar="N",
                   help="the servos' baud rate; a client at another rate is not heard, as on a real bus (default: any rate is heard)")
    p.add_argument("--once", action="store_true", help="print the port and one snapshot, then keep serving without a live view")


def parse_ids(text: str) -> list[int]:
    """``"1-3,7"`` → ``[1, 2, 3, 7]``."""
    from animatronic.errors import UserError

    ids: list[int] = []
    shown = text if len(text) <= 40 else text[:37] + "..."
    try:
        for part in text.split(","):
            if "-" in part:
                a, _, b = part.partition("-")
                lo, hi = int(a), int(b)
                if not (0 <= lo <= 252 and 0 <= hi <= 252):
                    raise UserError(f"--ids: Dynamixel ids are 0..252, got {shown!r}")
                ids += list(range(lo, hi + 1))
            elif part.strip():
                ids.append(int(part))
    except ValueError:
        raise UserError(f"--ids: expected numbers like 1-9 or 1,2,5, got {shown!r}") from None
    bad = [i for i in ids if not 0 <= i <= 252]
    if bad or not ids:
        raise UserError(f"--ids: Dynamixel ids are 0..252, got {shown!r}")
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
    if args.baud is not None:
        from animatronic.servo.controltable import baud_code

        try:
            baud_code(args.baud)
        except ValueError as exc:
            raise UserError(f"--baud: {exc}") from None
    stop = threading.Event()
    # Ctrl-C is how it is meant to end (exit 0, as `servos monitor`); SIGTERM and SIGHUP
    # stop it like every other command (the CLI's handler: 143 / 129 and one line).
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    console = Console(highlight=False)
    if args.protocol == 1 and model.protocol == 2:
        protocols = {i: 1 for i in ids}
    elif args.protocol == 2 and model.protocol == 1:
        raise UserError(f"--protocol: the {model.name} speaks Protocol 1.0 only")
    else:
        protocols = {}
    proto = "1.0" if protocols or model.protocol == 1 else "2.0"
    positions = {i: args.position for i in ids} if args.position is not None else {}
    with VirtualBus({i: model.number for i in ids}, positions=positions, protocols=protocols,
                    baud=args.baud) as vb:
        rate = f" at {args.baud} baud" if args.baud else ""
        print(f"virtual Dynamixel bus on {vb.port}: {len(ids)} × {model.name} (Protocol {proto}), ids {args.ids}{rate}", flush=True)
        print(f"play on it with: animatronic play SHOW --port {vb.port}   (Ctrl-C here to stop)", flush=True)

        def table() -> Table:
            snap = vb.snapshot()
            counts = vb.counts()
            t = Table(title=f"{vb.port}: {counts['packets']} packets, {counts['corrupt_in']} corrupt", title_justify="left")
            for col in ("id", "model", "torque", "goal", "present", "moving", "baud"):
                t.add_column(col, justify="right")
            for i, s in snap.items():
                t.add_row(str(i), s["model"], "on" if s["torque"] else "off", str(s["goal"]), str(s["present"]),
                          "yes" if s["moving"] else "", str(s["baud"] or ""))
            return t

        if args.once or not console.is_terminal:
            console.print(table())
            stop.wait()
        else:
            with Live(table(), console=console, refresh_per_second=10) as live:
                while not stop.wait(0.1):
                    live.update(table())
    return 0


# -- monitor ------------------------------------------------------------------------------


def _monitor_arguments(p: argparse.ArgumentParser) -> None:
    from animatronic.commands.common import number

    add_port_arguments(p)
    p.add_argument("--ids", metavar="LIST", help="servo ids to watch, e.g. 1-9 or 1,2,5 (default: every servo that answers a ping)")
    add_protocol_argument(p, "2 (default): find the servos with a broadcast ping; with --ids, an id that does not "
                             "answer in 2.0 is asked in 1.0 too (a mixed bus); 1: AX/MX servos with Protocol 1.0, "
                             "pinged id by id")
    p.add_argument("--once", action="store_true",
                   help="print one table and exit (status 1 if a servo did not answer or reports a hardware error)")
    p.add_argument("--hz", type=number(0, 100, lo_open=True, unit="Hz"), default=5.0, metavar="HZ", help="refreshes per second of the live table (default 5)")


def _monitor(args: argparse.Namespace) -> int:
    import time

    from rich.console import Console
    from rich.live import Live

    from animatronic.servo import BusError
    from animatronic.servo.monitor import read_status, status_table

    ids = parse_ids(args.ids) if args.ids else None
    try:
        bus = open_dynamixel(args, what="monitor", sim_positions={i: 2048 for i in ids} if ids else None)
    except BusError as exc:
        return _fault(exc)
    try:
        proto = args.protocol
        if ids:  # unicast pings: quick; a broadcast ping waits ~0.8 s for every possible id
            models = {i: m for i in ids if (m := bus.ping(i, tries=2, protocol=proto)) is not None}
            if proto == 2:  # a mixed bus: the silent ones may speak 1.0
                models |= {i: m for i in ids if i not in models and (m := bus.ping(i, protocol=1)) is not None}
        else:
            with _ping_progress() as bar:
                models = {i: m for i, (m, _) in bus.find(protocol=proto, progress=bar).items()}
        watch = ids or sorted(models)
        if not watch:
            hint = ("another rate? try --baud 57600, the factory setting of X-series servos; " + HINT_PROTOCOL_1
                    if proto == 2 else "another rate? AX/MX servos leave the factory at 1000000")
            print(f"animatronic: error: no servo answered on {bus.port} at {bus.baud} baud ({hint})", file=sys.stderr)
            return 1
        console = Console(highlight=False)
        if not console.is_terminal:
            console.width = max(console.width, 100)

        def table():
            rows = read_status(bus, watch, models)
            return rows, status_table(rows, title=f"{bus.describe()} · {time.strftime('%H:%M:%S')}")

        if args.once:
            rows, t = table()
            console.print(t)
            return 0 if all(r.ok for r in rows) else 1
        period = 1.0 / args.hz
        try:
            with Live(table()[1], console=console, refresh_per_second=max(args.hz, 1.0)) as live:
                while True:
                    time.sleep(period)
                    live.update(table()[1])
        except KeyboardInterrupt:
            return 0
    except BusError as exc:
        return _fault(exc)
    finally:
        bus.close()


# -- set-id / set-baud ------------------------------------------------------------------------


def _set_id_arguments(p: argparse.ArgumentParser) -> None:
    add_port_arguments(p)
    add_protocol_argument(p, "2 (default): X-series servos; 1: AX/MX servos with Protocol 1.0")
    p.add_argument("old", metavar="OLD", help="the servo's id now (new servos: 1)")
    p.add_argument("new", metavar="NEW", help="its new id, 0..252, not used by another servo on the bus")


def _set_id(args: argparse.Namespace) -> int:
    from animatronic.servo import BusError
    from animatronic.servo.eeprom import change_id, check_id

    old, new = check_id(args.old, "OLD"), check_id(args.new, "NEW")
    try:
        done, _ = _with_bus(args, "set-id", lambda bus: change_id(bus, old, new, protocol=args.protocol))
    except BusError as exc:
        return _fault(exc)
    print(done.message)
    return 0


def _set_baud_arguments(p: argparse.ArgumentParser) -> None:
    add_port_arguments(p)
    add_protocol_argument(p, "2 (default): X-series servos; 1: AX/MX servos with Protocol 1.0 (to one of the "
                             "rates they share with the X series: 9600, 57600, 115200, 1000000)")
    p.add_argument("--id", required=True, metavar="N", help="the servo to change")
    p.add_argument("rate", metavar="BAUD", help="the new rate: 57600 (factory), 115200, 1000000 (recommended), 2000000, 3000000, 4000000, ...")


def _set_baud(args: argparse.Namespace) -> int:
    from animatronic.errors import UserError
    from animatronic.servo import BusError
    from animatronic.servo.eeprom import change_baud, check_id

    dxl_id = check_id(args.id, "--id")
    try:
        rate = int(args.rate)
    except ValueError:
        raise UserError(f"BAUD: expected a bit rate such as 1000000, got {args.rate!r}") from None
    old = args.baud
    try:
        done, port = _with_bus(args, "set-baud", lambda bus: change_baud(bus, dxl_id, rate, protocol=args.protocol))
    except BusError as exc:
        return _fault(exc)
    print(done.message)
    if rate != old:
        print(f"from now on use --baud {rate} (and baud = {rate} under [bus] in your show)")
        if done.others:
            print(f"note: these servos on {port} still run at {old} baud: {', '.join(map(str, sorted(done.others)))}; "
                  f"change them too, one bus runs at one rate")
    return 0


# -- calibrate ----------------------------------------------------------------------------


def _calibrate_arguments(p: argparse.ArgumentParser) -> None:
    from animatronic.commands.common import baud, number, port

    p.add_argument("show", metavar="SHOW", help="the show file (*.show) whose [channels.X] get the calibration")
    p.add_argument("--port", type=port, metavar="PORT",
                   help="sim (a virtual figure to try it on) or a serial port such as /dev/ttyUSB0 (default: the show's bus.port)")
    p.add_argument("--baud", type=baud, metavar="N", help="Dynamixel baud rate (default: the show's bus.baud, usually 1000000)")
    p.add_argument("--string", metavar="LIST", help="only these strings, e.g. e or a,b (default: every string of the rig, in order)")
    p.add_argument("--sweep-s", type=number(0.1, 600, unit="s"), default=1.5, metavar="S", help="seconds per leg of the confirming sweep (default 1.5)")
    p.add_argument("--fine", type=number(1, 4096, integer=True), default=4, metavar="TICKS", help="ticks per ←/→ jog (default 4, about 0.06 mm on a 10 mm spool)")
    p.add_argument("--coarse", type=number(1, 4096, integer=True), default=64, metavar="TICKS", help="ticks per ↑/↓ jog (default 64, about 1 mm)")
    p.add_argument("--torque-off-at-end", action="store_true", help="turn each servo's torque off once it is back at rest")


def _pick_strings(text: str | None, rig) -> list[str]:
    from animatronic.errors import UserError

    if not text:
        return list(rig.strings)
    picked = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in picked if s not in rig.strings]
    if bad or not picked:
        raise UserError(f"--string: {', '.join(bad) or repr(text)} is not a string of rig {rig.name!r} (its strings: {', '.join(rig.strings)})")
    return [s for s in rig.strings if s in picked]


def finish_calibration(show, text: str, result, *, out=None) -> int:
    """Report the flow's outcome and, if asked, write the calibrated channels (exit status)."""
    from animatronic.calibrate.showfile import write_channels
    from animatronic.servo import EXIT_FAULT

    err = out or sys.stderr
    name = show.path.name if show.path is not None else "the show"
    if result is None:
        print(f"animatronic: error: the calibration ended unexpectedly; {name} was not changed", file=err)
        return EXIT_FAULT
    for o in result.outcomes:
        print(o.line(), file=err)
    if result.action == "abort":
        print(f"{result.message or 'calibration interrupted'}", file=err)
        return 130
    if result.action == "fault":
        print(f"animatronic: error: {result.message}", file=err)
        return EXIT_FAULT
    chans = result.channels
    if result.action == "write" and chans:
        path = write_channels(show, text, chans)
        print(f"wrote {len(chans)} calibrated channel{'s' * (len(chans) != 1)} ({', '.join(chans)}) into {path}", file=err)
    else:
        print(f"{name} was not changed", file=err)
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    import signal
    from pathlib import Path

    from animatronic.calibrate.virtual import virtual_figure
    from animatronic.fileio import read_user_text
    from animatronic.render import channels_for
    from animatronic.servo import BusError, parse_port
    from animatronic.show.file import loads_show
    from animatronic.tui.calibrate import CalibrateApp

    from animatronic.commands.common import TerminalGone, require_terminal
    from animatronic.commands.play import STOP_SIGNALS, HangupSafe
    from animatronic.errors import UserError

    path = Path(args.show)
    text = read_user_text(path, what="show file")
    show, rig = loads_show(text, file=path)
    strings = _pick_strings(args.string, rig)
    channels = {ch.string: ch for ch in channels_for(show, rig)}
    args.port = args.port or show.bus.port
    args.baud = args.baud or show.bus.baud
    figure = None
    if parse_port(args.port)[0] == "sim":
        figure = virtual_figure(list(channels.values()), rig)
    positions = {ch.id: int(round(ch.zero)) for ch in channels.values()}
    try:
        bus = open_dynamixel(args, what="calibrate", sim_positions=positions, strings=figure)
    except BusError as exc:
        return _fault(exc)
    try:
        # A full-screen program: without a terminal it would draw into the pipe and wait.
        require_terminal("servos calibrate", file=path)
    except UserError:
        bus.close()
        raise
    app = CalibrateApp(rig, bus, strings, channels, show_name=path.name, leg_s=args.sweep_s,
                       fine=max(1, args.fine), coarse=max(1, args.coarse), torque_off_at_end=args.torque_off_at_end)
    # Ctrl-C, SIGTERM and SIGHUP (the terminal closed) all end it the same way: the
    # servo back to rest, torque as configured, the show unchanged, the report.
    gone = TerminalGone()

    def on_signal(signum: int, _frame: object) -> None:
        if signum == signal.SIGHUP:
            gone()
        app.request_abort()

    def terminal_gone() -> None:  # and no SIGHUP came (nohup, a killed tmux)
        gone()
        app.request_abort()

    old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        with gone.watch(terminal_gone):
            result = app.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        bus.close()
    return finish_calibration(show, text, result, out=HangupSafe(sys.stderr))


SUBCOMMANDS: list[Subcommand] = [
    Subcommand("scan", "list the servos on a bus (id, model, firmware, position, limits)",
               "Broadcast-ping a Dynamixel bus and read each servo's model, firmware, present "
               "position, torque, operating mode, position limits, voltage and temperature. "
               "--protocol 1 finds AX/MX servos with Protocol 1.0 instead, pinging id by id "
               "(about 1.5 s for all 253 ids with the latency timer at 1 ms; --ids narrows it).",
               _scan_arguments, _scan),
    Subcommand("monitor", "a live table of every servo: position, goal, load, voltage, temperature, errors",
               "Show what each Dynamixel servo is doing, refreshed live (Ctrl-C stops), or once "
               "with --once: torque, goal and present position, moving, present current (XL330, "
               "XM430; load in % on the XL430), input voltage, temperature and hardware error "
               "status (overload, overheating, input voltage, electrical shock, encoder). All of "
               "it comes from one Fast Sync Read per refresh (a Sync Read where a servo lacks it); "
               "a Protocol 1.0 servo (AX, MX) gets one READ each, its load in % (--protocol 1 "
               "finds them; with --ids both protocols are asked). A servo that does not answer is "
               "a red 'no answer' row, and the others go on.",
               _monitor_arguments, _monitor),
    Subcommand("set-id", "give a servo a new id (torque off first, checked by ping afterwards)",
               "Change the id of the servo at OLD to NEW. New servos all answer at id 1, so "
               "connect them one at a time and give each its own id (the show's [channels.X] "
               "id). The servo's torque is turned off first (the id lives in EEPROM, which "
               "is locked while torque is on), then the new id is written. A ping must find "
               "the servo at NEW and nothing at OLD. Then its torque is put back as it was. An "
               "id that another servo already uses is refused. --protocol 1 for AX/MX servos "
               "(Protocol 1.0; their factory rate is 1000000).",
               _set_id_arguments, _set_id),
    Subcommand("set-baud", "change a servo's baud rate (torque off first, checked by ping at the new rate)",
               "Set the baud rate of servo --id to BAUD. --baud is the rate it runs at now "
               "(factory servos: 57600). Its torque is turned off first (EEPROM), the rate is "
               "written, the adapter switches to BAUD, and a ping must find the servo there. "
               "All servos on one bus have to run at one rate: 1000000 is a good choice for a "
               "show at 100 frames/s. --protocol 1 for AX/MX servos (Protocol 1.0: they leave "
               "the factory at 1000000 and know fewer rates).",
               _set_baud_arguments, _set_baud),
    Subcommand("calibrate", "find each string's taut point, pull direction and max pull; write them into the show",
               "A guided screen, one string of the rig after another (or --string e). The servo "
               "holds where it is, torque on. Jog it with the arrow keys (←/→ fine, ↑/↓ coarse, g "
               "types a position) until the string is just taut and press t; jog on the way that "
               "pulls, as far as the figure may go without binding, and press m (the direction is "
               "the way from taut to max); press s to sweep taut → max → taut slowly and watch; "
               "enter keeps the values, esc leaves the string as it was. A servo that does not "
               "answer is skipped with a message. At the end a summary asks before writing: "
               "zero, direction and min..max go into each string's [channels.X] table (atomic; "
               "the rest of the file, comments included, is untouched). Each servo goes back to "
               "rest (its new zero, or where it was) with torque left on unless "
               "--torque-off-at-end; on Ctrl-C and on a fault too, and then the show is not "
               "changed. --port sim tries it on a made-up figure of virtual servos.",
               _calibrate_arguments, _calibrate),
    Subcommand("sim", "serve a virtual Dynamixel bus and show its servos live",
               "Serve a virtual Dynamixel bus (real Protocol 2.0, or 1.0 for AX/MX models and "
               "--protocol 1, on a pseudo-terminal) and show "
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
