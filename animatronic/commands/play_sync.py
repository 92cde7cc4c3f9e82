"""``play --sync master|remote``: the MultiSync options of ``play`` and the clock they give."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from animatronic.commands.common import number, udp_port

EPILOG = """\
Many figures, one clock (FPP MultiSync, UDP port 32320):
  --sync master    play as usual and send FPP MultiSync Start/Sync/Stop packets (the
                   sequence SHOW.fseq and the audio's name), at FPP's rates, to FPP's
                   multicast group 239.70.80.80 or to --sync-to HOST[:PORT] ...
  --sync remote    wait for a master's Start/Sync of the same sequence (--sync-name, default
                   SHOW.fseq; or the show's audio file name) and follow its clock: small
                   offsets slewed (at most 5 % fast or slow), large ones (> 0.25 s) jumped,
                   no packet for --sync-timeout s ends the show at rest. A remote plays no
                   audio (the master does). Joining late eases into the frame now due.
  --sync ltc       chase SMPTE linear timecode read from --ltc-file (an LTC recording,
                   taken in real time as an input would deliver it): show time = timecode
                   - --ltc-offset; slewed, jumped and lost like a remote's clock.
"""


def register(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("MultiSync (FPP)")
    g.add_argument("--sync", choices=["master", "remote", "ltc"], help="be a MultiSync master, follow one, or chase LTC (see below)")
    g.add_argument("--sync-to", nargs="+", metavar="HOST[:PORT]",
                   help="master: send to these hosts (default: multicast 239.70.80.80:32320)")
    g.add_argument("--sync-port", type=udp_port, default=32320, metavar="PORT", help="remote: UDP port to listen on (default 32320)")
    g.add_argument("--sync-bind", default="0.0.0.0", metavar="ADDR", help="remote: address to listen on (default: all)")
    g.add_argument("--sync-name", metavar="NAME", help="sequence name sent/followed (default: the show's name + .fseq)")
    g.add_argument("--sync-timeout", type=number(0, 3600, lo_open=True, unit="s"), default=2.0, metavar="S",
                   help="remote, ltc: end at rest after S seconds without a packet or timecode (default 2)")
    g.add_argument("--ltc-file", metavar="AUDIO", help="ltc: the LTC recording to chase (wav, flac, ...)")
    g.add_argument("--ltc-offset", default="0", metavar="HH:MM:SS[:FF]",
                   help="ltc: the timecode of show time 0 (default 0; FF counted at 30 fps)")


@dataclass
class SyncSetup:
    """What ``play`` needs from the sync options: the source to play on and the report."""

    source: Any
    role: str | None = None
    remote: Any = None
    master: Any = None
    closers: list = field(default_factory=list)
    description: str = ""

    def report_lines(self) -> list[str]:
        if self.remote is not None:
            return self.remote.report_lines()
        if self.master is not None:
            m = self.master
            return [f"MultiSync master: sent {m.sent['sync']} syncs, {m.sent['media sync']} media syncs"
                    + (f", {m.send_errors} send errors" if m.send_errors else "")]
        return []

    def close(self) -> None:
        for c in reversed(self.closers):
            try:
                c()
            except Exception:  # noqa: BLE001 - closing must not hide the show's own result
                pass


def validate(args: argparse.Namespace) -> None:
    """Bad sync options are usage errors (exit 2), found before anything is opened."""
    from animatronic.errors import UserError
    from animatronic.sync.net import resolve_targets

    if args.sync is None:
        for opt in ("sync_to", "sync_name"):
            if getattr(args, opt):
                raise UserError(f"--{opt.replace('_', '-')} needs --sync master or remote", where=f"--{opt.replace('_', '-')}")
        return
    if not 1 <= args.sync_port <= 65535:
        raise UserError(f"--sync-port must be 1..65535, got {args.sync_port}", where="--sync-port")
    if args.sync == "master":
        args.sync_targets = resolve_targets(args.sync_to)
    elif args.sync_to:
        raise UserError("--sync-to is for a master; a remote listens on --sync-port", where="--sync-to")
    if args.sync == "ltc":
        from animatronic.sync.ltc import parse_timecode

        if not args.ltc_file:
            raise UserError("--sync ltc needs --ltc-file AUDIO (the timecode to chase)", where="--ltc-file")
        try:
            args.ltc_offset_s = parse_timecode(args.ltc_offset)
        except ValueError as exc:
            raise UserError(str(exc), where="--ltc-offset") from None


def seq_name(args: argparse.Namespace, show_path: str) -> str:
    return args.sync_name or (Path(show_path).stem + ".fseq")


def make_source(args: argparse.Namespace, show, transport, rate: float) -> SyncSetup:
    """The clock the player follows: the transport itself, wrapped by a master, or a remote."""
    if args.sync is None:
        return SyncSetup(transport)
    name = seq_name(args, args.show)
    audio = show.audio_path()
    media = audio.name if audio is not None else None
    if args.sync == "master":
        from animatronic.sync.master import MultiSyncMaster
        from animatronic.sync.net import sender_socket

        targets = args.sync_targets
        sock = sender_socket(targets)

        def send(data: bytes) -> None:
            for addr in targets:
                sock.sendto(data, addr)

        master = MultiSyncMaster(transport, send, seq_name=name, media_name=media, rate=rate)
        where = ", ".join(f"{h}:{p}" for h, p in targets)
        return SyncSetup(master, "master", master=master, closers=[sock.close, master.close],
                         description=f"MultiSync master of {name!r} to {where}")
    if args.sync == "ltc":
        from animatronic.playback.audio import load_audio
        from animatronic.sync.ltc import LtcChase
        from animatronic.sync.remote import RemoteClock

        samples, sr = load_audio(args.ltc_file)
        clock = RemoteClock([], rate=rate, timeout=args.sync_timeout)
        clock.source_name = "the timecode"
        chase = LtcChase(samples, sr, clock, offset=args.ltc_offset_s)
        clock.on_start = chase.start  # the recording comes in once the servos wait for it
        return SyncSetup(clock, "remote", remote=clock, closers=[chase.close],
                         description=f"chasing LTC from {args.ltc_file} (show 0 = {args.ltc_offset})")
    from animatronic.sync.net import listener_socket
    from animatronic.sync.remote import Listener, RemoteClock

    names = [name] + ([media] if media else [])
    remote = RemoteClock(names, rate=rate, timeout=args.sync_timeout)
    sock, warning = listener_socket(args.sync_port, args.sync_bind)
    listener = Listener(sock, remote).start()
    setup = SyncSetup(remote, "remote", remote=remote, closers=[listener.close],
                      description=f"MultiSync remote following {name!r} on {args.sync_bind}:{args.sync_port}")
    if warning:
        setup.description += f" ({warning})"
    return setup
