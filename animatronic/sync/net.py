"""UDP sockets for MultiSync: where a master sends, where a remote listens."""

from __future__ import annotations

import socket
import struct

from animatronic.errors import UserError
from animatronic.sync.packets import MULTICAST, PORT

__all__ = ["resolve_targets", "sender_socket", "listener_socket"]


def resolve_targets(specs: list[str] | None, *, where: str = "--sync-to") -> list[tuple[str, int]]:
    """``HOST`` or ``HOST:PORT`` (port 32320 by default) → addresses; none: FPP's multicast group.

    Raises
    ------
    UserError
        A host that does not resolve, or a bad port (exit status 2).
    """
    if not specs:
        return [(MULTICAST, PORT)]
    out = []
    for spec in specs:
        host, sep, port_s = spec.rpartition(":") if spec.count(":") == 1 else (spec, "", "")
        if not sep:
            host, port_s = spec, str(PORT)
        try:
            port = int(port_s)
            if not 1 <= port <= 65535:
                raise ValueError
        except ValueError:
            raise UserError(f"{spec!r}: the port must be 1..65535", where=where) from None
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as exc:
            raise UserError(f"{host!r} does not resolve ({exc.strerror if hasattr(exc, 'strerror') else exc})", where=where) from None
        out.append((str(infos[0][4][0]), port))  # AF_INET: (host, port)
    return out


def sender_socket(targets: list[tuple[str, int]]) -> socket.socket:
    """A UDP socket for the master (multicast TTL 1 and loopback on, broadcast allowed)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
    return s


def listener_socket(port: int = PORT, bind: str = "0.0.0.0", *, multicast: bool = True) -> tuple[socket.socket, str | None]:
    """A UDP socket a remote listens on (and FPP's multicast group joined, best effort).

    Returns the socket and a warning when the group could not be joined (unicast still works).

    Raises
    ------
    UserError
        The port cannot be bound (in use without SO_REUSEADDR, no permission).
    """
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((bind, port))
    except OSError as exc:
        s.close()
        raise UserError(f"cannot listen on {bind}:{port} ({exc.strerror})", where="--sync-port") from None
    warning = None
    if multicast and not bind.startswith("127."):
        try:
            mreq = struct.pack("4s4s", socket.inet_aton(MULTICAST), socket.inet_aton("0.0.0.0"))
            s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
        except OSError as exc:
            warning = f"could not join the MultiSync multicast group {MULTICAST} ({exc.strerror}); unicast packets still work"
    return s, warning
