"""OSC control of a player (python-osc): what QLab, Chataigne or TouchDesigner send.

:class:`OscServer` listens on a UDP port in a thread of its own and turns every message
under ``/animatronic/`` into a :class:`Command` on a queue, which the command layer carries
out on its own thread (nothing slow runs on the server's thread, and nothing of the
player's on it); the reply goes back to the sender's address from the server's port.

Messages (arguments in brackets are optional):

================================  =========================================================
``/animatronic/play [t]``         play from ``t`` s, else from where it is (the start, or
                                  where a seek or a stop left it); → ``/animatronic/ok play``
``/animatronic/stop``             stop; the servos ease to rest; back to 0 s
``/animatronic/pause``            stop where it is, servos holding; ``play`` goes on from there
``/animatronic/seek t``           go to ``t`` s (playing: on from there, easing into it)
``/animatronic/show name``        load another show (a path, or the name of one given on the
                                  command line); stops first
``/animatronic/status``           → ``/animatronic/status state position show duration``
``/animatronic/position``         → ``/animatronic/position t``
``/animatronic/state``            → ``/animatronic/state playing|idle|easing in|...``
``/animatronic/quit``             end the ``play`` process (servos to rest)
anything wrong                    → ``/animatronic/error address "what is wrong"``
================================  =========================================================
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field

__all__ = ["Command", "OscServer", "COMMANDS", "QUERIES", "reply_bytes"]

PREFIX = "/animatronic/"
#: Commands and the arguments they take: (name, types, required count).
COMMANDS = {"play": (float,), "stop": (), "pause": (), "seek": (float,), "show": (str,), "quit": ()}
REQUIRED = {"play": 0, "stop": 0, "pause": 0, "seek": 1, "show": 1, "quit": 0}
QUERIES = ("status", "position", "state")


@dataclass
class Command:
    """One message to carry out, and where to send the reply."""

    name: str
    args: tuple
    reply_to: tuple[str, int]
    done: threading.Event = field(default_factory=threading.Event)


def reply_bytes(address: str, *args) -> bytes:
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder(address=address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


class OscServer:
    """Listen on ``host:port``; commands go to :attr:`commands`, queries are answered at once
    from ``status()`` (a callable giving ``(state, position, show, duration)``)."""

    def __init__(self, port: int, status, *, host: str = "0.0.0.0") -> None:
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import ThreadingOSCUDPServer

        self.commands: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self.status = status
        self.counts = {"messages": 0, "errors": 0}
        d = Dispatcher()
        d.set_default_handler(self._on_message, needs_reply_address=True)
        self.server = ThreadingOSCUDPServer((host, port), d)
        self.port = self.server.server_address[1]
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="animatronic-osc", daemon=True)

    def start(self) -> "OscServer":
        self._thread.start()
        return self

    def reply(self, to: tuple[str, int], address: str, *args) -> None:
        try:
            self.server.socket.sendto(reply_bytes(address, *args), to)
        except OSError:
            pass  # the controller went away: nothing to tell

    def error(self, to: tuple[str, int], address: str, message: str) -> None:
        self.counts["errors"] += 1
        self.reply(to, PREFIX + "error", address, message)

    def _on_message(self, client: tuple[str, int], address: str, *args) -> None:
        self.counts["messages"] += 1
        if not address.startswith(PREFIX):
            self.error(client, address, f"unknown address {address!r}; messages start with {PREFIX}")
            return
        name = address[len(PREFIX):]
        if name in QUERIES:
            state, pos, show, duration = self.status()
            if name == "status":
                self.reply(client, address, state, float(pos), show, float(duration))
            elif name == "position":
                self.reply(client, address, float(pos))
            else:
                self.reply(client, address, state)
            return
        if name not in COMMANDS:
            known = ", ".join(PREFIX + n for n in (*COMMANDS, *QUERIES))
            self.error(client, address, f"unknown command {name!r}; known: {known}")
            return
        types = COMMANDS[name]
        if not REQUIRED[name] <= len(args) <= len(types):
            self.error(client, address, f"{address} takes {len(types)} argument{'s' if len(types) != 1 else ''}"
                       + (f" ({types[0].__name__})" if types else "") + f", got {len(args)}")
            return
        try:
            vals = tuple(t(a) for t, a in zip(types, args))
        except (TypeError, ValueError):
            self.error(client, address, f"{address} needs a {types[0].__name__}, got {args[0]!r}")
            return
        if any(isinstance(v, float) and not (v == v and abs(v) < 1e9) for v in vals):
            self.error(client, address, f"{address}: {args[0]!r} is not a usable time")
            return
        self.commands.put(Command(name, vals, client))

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(2)
