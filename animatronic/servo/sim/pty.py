"""Serving a :class:`~animatronic.servo.sim.server.SimServer` on a pseudo-terminal.

The real ``dynamixel-sdk`` (or any serial client) opens the pseudo-terminal's slave path
like any ``/dev/ttyUSB0``. Behind the master end the server process reads every byte the
moment it arrives, stamps it with ``time.monotonic()`` (the same clock in every process on
Linux), and writes each reply back at the moment its last byte would have crossed the wire
(:class:`~animatronic.servo.sim.server.Reply`): it sleeps in ``select`` until shortly
before, then spins the last fraction of a millisecond.

With a ``baud`` the bus also checks the line rate: the client's pseudo-terminal speed
(set by pyserial through termios, read back on the master end) must equal a servo's Baud
Rate, or the servo does not hear it, as on a real bus. The wire time is always counted at
the client's line rate, from when the client wrote (:func:`pty_latency`).

A client's flush and a real adapter
-----------------------------------
``tcflush(TCOFLUSH)`` on the client's end (pypot calls ``flushOutput`` before every
packet) throws away what the pseudo-terminal has not yet moved to the bus process: on
Linux, written bytes reach the master end through a kernel work queue, so a packet
written and flushed a few tens of microseconds later can be lost in part or whole. A USB
adapter (FTDI, U2D2) hands the bytes of a write to the USB driver at once; a flush there
discards only what the driver still holds, which for a packet written before is normally
nothing. The bus cannot get such bytes back; its reader drops what is left of a packet
after a servo's receive timeout and finds the next header inside a broken one, so one
flush costs at most the packet it hit (:class:`~animatronic.servo.protocol.PacketReader`).

:class:`VirtualBus` runs the server in a separate process by default, so its reading loop
never competes for the GIL with the player's sending thread. Every control call (fault
injection, reading the servos' memory, the received packets) goes through one generic,
whitelisted :meth:`VirtualBus.call`.
"""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Iterable, Mapping
from multiprocessing.connection import Connection
from typing import Any

from animatronic.servo import controltable as ct
from animatronic.servo.sim.model import SimServo, SimString
from animatronic.servo.sim.server import CONTROL, Reply, SimServer

__all__ = ["VirtualBus", "line_rate", "make_server", "pty_latency"]

#: termios speed constants → bit rates (what pyserial set on the pseudo-terminal).
_RATES = sorted({*ct.BAUD_CODES.values(), *ct.BAUD_CODES_1.values()})
_TERMIOS_RATES = {getattr(termios, f"B{r}"): r for r in _RATES if hasattr(termios, f"B{r}")}
#: Spin (instead of sleeping) this long before a reply is due.
_SPIN_S = 0.0003


def line_rate(fd: int) -> int | None:
    """The bit rate the client set on a pseudo-terminal (``None``: unknown or custom)."""
    try:
        return _TERMIOS_RATES.get(termios.tcgetattr(fd)[4])
    except termios.error:
        return None


def make_server(config: Mapping[str, Any], now: float | None = None) -> SimServer:
    """A :class:`SimServer` from a :class:`VirtualBus` config (also used in-process)."""
    now = time.monotonic() if now is None else now
    positions = config.get("positions", {})
    protocols = config.get("protocols", {})
    baud = config.get("baud")
    strings = config.get("strings", {})
    servos = []
    for i, m in config["servos"].items():
        s = SimServo(int(i), int(m), positions.get(i), now=now, protocol=protocols.get(i))
        if baud is not None:
            s.set("baud_rate", ct.baud_code(baud, s.model.protocol))
        if i in strings:
            s.string = SimString(*strings[i])
        servos.append(s)
    server = SimServer(servos, baud=baud or 1_000_000, wire=config.get("wire", True))
    server.check_baud = baud is not None
    return server


def pty_latency(master: int, slave: int, n: int = 60) -> tuple[float, float]:
    """A lower bound (s) of the time bytes take through the pseudo-terminal, slave → master
    (a client's write reaching the bus) and master → slave (a reply reaching the client).

    The kernel moves pty bytes through a work queue, tens of microseconds even on an idle
    machine. The bus counts a packet's wire time from when it was written (read time minus
    the inward bound) and writes each reply that much before it is due (the outward
    bound), so a reply reaches the client about when its last byte would have crossed the
    wire. Each direction is timed by spinning on a non-blocking read, as the SDK reads;
    half the least of ``n`` samples is kept, so that a reply is not early.
    """
    best = [float("inf"), float("inf")]
    for fd in (master, slave):
        os.set_blocking(fd, False)
    try:
        for _ in range(n):
            for k, (w, r) in enumerate(((slave, master), (master, slave))):
                t = time.monotonic()
                os.write(w, b"\x00")
                while time.monotonic() - t < 0.01:
                    try:
                        if os.read(r, 64):
                            break
                    except BlockingIOError:
                        pass
                best[k] = min(best[k], time.monotonic() - t)
    finally:
        for fd in (master, slave):
            os.set_blocking(fd, True)
    return best[0] / 2, best[1] / 2


def _serve(master: int, conn: Any, server: SimServer, latency: tuple[float, float] = (0.0, 0.0)) -> None:
    """Answer the pseudo-terminal and the control channel until told to stop.

    Blocks in ``select`` while nothing is due: the loop costs nothing while the bus is
    idle. Replies go out in order, each at its :attr:`Reply.at` less the pseudo-terminal's
    outward latency (:func:`pty_latency`).
    """
    inward, outward = latency
    pending: deque[Reply] = deque()
    cfd = conn.fileno()
    while True:
        timeout = None
        if pending:
            due = pending[0].at - outward
            timeout = due - time.monotonic()
            if timeout <= _SPIN_S:
                while time.monotonic() < due:
                    pass
                os.write(master, pending.popleft().data)
                continue
            timeout -= _SPIN_S
        ready, _, _ = select.select([master, cfd], [], [], timeout)
        if master in ready:
            try:
                data = os.read(master, 65536)
            except OSError:
                return
            now = time.monotonic()
            server.line_baud = line_rate(master)
            pending.extend(server.receive(data, now, sent=now - inward))
        if cfd in ready:
            name, args = conn.recv()  # EOFError/OSError: the parent went (see _child_main)
            if name == "stop":
                conn.send(("ok", None))
                return
            try:
                reply = ("ok", server.call(name, args, time.monotonic()))
            except Exception as exc:  # noqa: BLE001 - report to the parent, keep serving
                reply = ("error", f"{type(exc).__name__}: {exc}")
            conn.send(reply)


def _open_pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


def _child_entry(fd: int, realtime: bool = False) -> None:
    """Entry point of the virtual-bus process (``fd``: its end of the control socket)."""
    import signal

    if realtime:
        # Real servos answer from their own microcontroller; a virtual one should not
        # wait behind whatever else the machine runs, or its arrival times would
        # measure the scheduler instead of the player. Above the player's sender (10).
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        except (AttributeError, PermissionError, OSError):
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _child_main(Connection(fd))


def _child_main(conn: Any) -> None:
    """Serve one virtual bus: read the config, open the pty, report its path, serve."""
    import gc

    config = conn.recv()
    master, slave, path = _open_pty()
    server = make_server(config)
    latency = pty_latency(master, slave) if config.get("wire", True) else (0.0, 0.0)
    gc.freeze()  # what exists now never needs collecting: keep collections short
    try:
        conn.send(("ready", path))
        _serve(master, conn, server, latency)
    except (EOFError, OSError):
        # The parent went (a signal ended it between its request and our reply): nobody is
        # left to serve, and a traceback would land on its terminal.
        pass
    finally:
        # Closing the master is what a vanished port looks like to the client (EIO).
        os.close(master)
        os.close(slave)


class VirtualBus:
    """A virtual Dynamixel bus: servos behind a pseudo-terminal path the SDK can open.

    Parameters
    ----------
    servos : mapping of id to model number, or iterable of ids
        The servos on the bus (model XL330-M288 when only ids are given). Protocol 1.0
        models (AX-12A 12, AX-18A 18, MX-28 29, MX-64 310, MX-106 320) speak 1.0.
    positions : mapping of id to int, optional
        Power-up present positions (default: the middle of each servo's range).
    protocols : mapping of id to {1, 2}, optional
        Protocol Type of X-series servos that should speak 1.0 (a mixed bus).
    process : bool
        Serve from a separate process (default) so that the server never takes the GIL
        from the caller's threads; ``False`` serves from a thread (quicker to start).
    realtime : bool
        Ask for real-time (SCHED_FIFO) priority for the server process, as a servo's own
        microcontroller would have; silently refused without the privilege.
    baud : int, optional
        The servos' Baud Rate at power-up; the bus then checks the client's line rate
        (a servo at another rate does not hear it). ``None``: any line rate works.
    strings : mapping of id to SimString, optional
        Strings on the servos' spools (a stall past the bind, load past taut).
    wire : bool
        Replies wait for the wire time and Return Delay Time (default); ``False``
        answers at once.

    Every name in :data:`~animatronic.servo.sim.server.CONTROL` is a method of a running
    bus (``vb.remove(2)``, ``vb.get(1, "goal_position")``, ``vb.records()``), carried out
    by :meth:`call` in the serving process.

    Examples
    --------
    >>> with VirtualBus(range(1, 10)) as vb:          # doctest: +SKIP
    ...     port = PortHandler(vb.port)               # the real SDK, unchanged
    """

    def __init__(
        self,
        servos: Mapping[int, int] | Iterable[int],
        *,
        positions: Mapping[int, int] | None = None,
        protocols: Mapping[int, int] | None = None,
        process: bool = True,
        realtime: bool = True,
        baud: int | None = None,
        strings: Mapping[int, SimString] | None = None,
        wire: bool = True,
    ) -> None:
        table = dict(servos) if isinstance(servos, Mapping) else {int(i): ct.DEFAULT_MODEL for i in servos}
        for dxl_id in table:
            if not 0 <= dxl_id <= 252:
                raise ValueError(f"Dynamixel ids are 0..252, got {dxl_id}")
        if baud is not None:
            ct.baud_code(baud)  # ValueError for a rate the servos cannot run at
        self.config = {
            "servos": table, "positions": dict(positions or {}), "protocols": dict(protocols or {}), "baud": baud,
            "strings": {int(i): (st.taut, st.bind, st.overload_s) for i, st in (strings or {}).items()}, "wire": wire,
        }
        self.process = process
        self.realtime = realtime
        self.port = ""
        self._conn: Any = None
        self._worker: Any = None
        self._lock = threading.Lock()

    def start(self) -> "VirtualBus":
        a, b = socket.socketpair()
        if self.process:
            # A fresh interpreter (not fork: the caller may run audio threads; not
            # multiprocessing's spawn: that re-imports the caller's __main__). Its own
            # session, so a Ctrl-C meant for the player does not kill the servos first.
            fd = b.fileno()
            self._worker = subprocess.Popen(
                [sys.executable, "-c", f"from animatronic.servo.sim.pty import _child_entry; _child_entry({fd}, {self.realtime})"],
                pass_fds=(fd,), stdin=subprocess.DEVNULL, start_new_session=True,
            )
            b.close()
        else:
            self._worker = threading.Thread(target=_child_main, args=(Connection(b.detach()),), daemon=True, name="animatronic-sim")
            self._worker.start()
        conn = Connection(a.detach())
        conn.send(self.config)
        if not conn.poll(30):
            conn.close()
            raise RuntimeError("the virtual bus did not start")
        _, self.port = conn.recv()
        self._conn = conn
        return self

    def __enter__(self) -> "VirtualBus":
        return self.start() if self._conn is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        return self._conn is not None

    def call(self, name: str, *args: Any) -> Any:
        """Run control call ``name`` in the serving process and return its result."""
        if name not in CONTROL and name != "stop":
            raise AttributeError(f"the virtual bus has no call {name!r}; known: {', '.join(sorted(CONTROL))}")
        if self._conn is None:
            raise RuntimeError("the virtual bus is not running")
        with self._lock:
            self._conn.send((name, args))
            tag, value = self._conn.recv()
        if tag == "error":
            raise RuntimeError(value)
        return value

    def __getattr__(self, name: str) -> Any:
        if name in CONTROL:
            return lambda *args: self.call(name, *args)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def close(self) -> None:
        """Stop serving; the pseudo-terminal goes away (clients see the port vanish)."""
        if self._conn is None:
            return
        try:
            self.call("stop")
        except (OSError, EOFError, RuntimeError):
            pass
        self._conn.close()
        self._conn = None
        if self.process:
            try:
                self._worker.wait(5)
            except subprocess.TimeoutExpired:
                self._worker.kill()
                self._worker.wait()
        else:
            self._worker.join(5)
