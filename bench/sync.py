"""Many figures, one clock: a MultiSync master and two remote ``play`` processes, each on its
own virtual bus, on loopback (127.0.0.1 only). Their frames are compared where they land:
the arrival times the virtual buses record (one machine, one monotonic clock).

Scenarios (each printed with its figures and the machine's load):

1. together: master and both remotes from the start, ``--seconds`` (default 60) long;
   remote − master arrival of every frame: mean, p50, p99, max (target p99 ≤ 2 ms);
2. late: remote 2 starts ``--late`` (5) s after the master: the frame it joins at, and how
   well it agrees from then on;
3. killed: the master is killed (SIGKILL) at ``--kill-at`` (10) s: when each remote's servos
   are back at rest, counted from the kill (target: within the sync timeout + the ease).

    .venv/bin/python bench/sync.py
    .venv/bin/python bench/sync.py --seconds 20 --only together
"""

from __future__ import annotations

import argparse
import csv
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from animatronic.pipeline import render_show  # noqa: E402
from animatronic.playback.player import bus_frames  # noqa: E402
from animatronic.render import channels_for  # noqa: E402
from animatronic.servo.simbus import SimBus  # noqa: E402
from animatronic.servo.sim import VirtualBus  # noqa: E402
from animatronic.show import load_show  # noqa: E402
from animatronic.sync.measure import agreement, frame_arrivals  # noqa: E402

TIMEOUT = 2.0


def make_show(folder: Path, seconds: float) -> Path:
    keys = lambda f, lo, hi: ", ".join(  # noqa: E731
        f"[{x:.2f}, {lo + (hi - lo) * (0.5 + 0.5 * np.sin(f * x)):.3f}, \"smooth\"]" for x in np.arange(0, seconds + 0.01, 0.25)
    )
    text = f'format = "animatronic-show/1"\nrig = "head"\nrate = 100\nduration = {seconds}\n'
    for name, f, lo, hi in (("jaw", 7.0, 0.0, 1.0), ("nod", 1.3, -0.6, 0.6), ("tilt", 0.7, -0.5, 0.5), ("turn", 0.4, -0.5, 0.5)):
        text += f'\n[[tracks]]\nname = "{name}"\ncontrol = "{name}"\nkeys = [{keys(f, lo, hi)}]\n'
    p = folder / "fig.show"
    p.write_text(text)
    return p


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip().split("load average: ")[-1]


def play(show: Path, port: str, log: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "animatronic", "play", str(show), "--port", port, "--no-audio", "-q", "--log", str(log), *extra],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )


def logged_frames(log: Path) -> np.ndarray:
    if not log.exists():
        return np.zeros(0, int)
    with open(log) as fh:
        return np.array([int(r["frame"]) for r in csv.DictReader(fh)], int)


def run(show: Path, tmp: Path, *, late: float = 0.0, kill_at: float | None = None) -> dict:
    s, rig = load_show(show)
    channels = channels_for(s, rig)
    values = bus_frames(s, rig, render_show(s, rig).frames, SimBus.units).values
    ids = [c.id for c in channels]
    rest = bus_frames(s, rig, render_show(s, rig).frames, "ticks").rest
    buses = [VirtualBus(ids, positions={c.id: int(c.zero) for c in channels}).start() for _ in range(3)]
    ports = [free_port(), free_port()]
    logs = [tmp / f"log{i}.csv" for i in range(3)]
    for lg in logs:
        lg.unlink(missing_ok=True)
    procs: list[subprocess.Popen | None] = [None, None, None]
    killed_at = None
    try:
        common = ["--sync-bind", "127.0.0.1", "--sync-name", "fig.fseq", "--sync-timeout", str(TIMEOUT)]
        procs[1] = play(show, buses[1].port, logs[1], "--sync", "remote", "--sync-port", str(ports[0]), *common)
        if not late:
            procs[2] = play(show, buses[2].port, logs[2], "--sync", "remote", "--sync-port", str(ports[1]), *common)
        time.sleep(3.0)  # the remotes are set up and waiting
        procs[0] = play(show, buses[0].port, logs[0], "--sync", "master", "--sync-to",
                        *(f"127.0.0.1:{p}" for p in ports))
        t_master = time.monotonic()
        if late:
            time.sleep(late)
            procs[2] = play(show, buses[2].port, logs[2], "--sync", "remote", "--sync-port", str(ports[1]), *common)
        if kill_at is not None:
            # Kill once the master's show is kill_at s in (its first show frame as the bus saw it).
            while buses[0].count() < 10 and time.monotonic() - t_master < 30:
                time.sleep(0.05)
            time.sleep(kill_at + 1.0)
            procs[0].send_signal(signal.SIGKILL)
            killed_at = time.monotonic()
        errs = []
        for p in procs:
            _, e = p.communicate(timeout=len(values) / 100 + 60)
            errs.append(e)
        recs = [b.goal_frames(ids) for b in buses]
    finally:
        for p in procs:
            if p is not None and p.poll() is None:
                p.kill()
        for b in buses:
            b.close()
    out = {"errs": errs, "returncodes": [p.returncode for p in procs]}
    if kill_at is not None:
        out["rest_after_kill"] = []
        for (t, g) in recs[1:]:
            at_rest = np.flatnonzero(np.all(g == rest, axis=1))
            last = t[at_rest[-1]] if len(at_rest) else np.nan
            out["rest_after_kill"].append(last - killed_at)
        return out
    arrivals = [frame_arrivals(t, g, values, logged_frames(lg)) for (t, g), lg in zip(recs, logs)]
    out["arrivals"] = arrivals
    out["agree"] = [agreement(arrivals[0], arrivals[i]) for i in (1, 2)]
    first = np.flatnonzero(~np.isnan(arrivals[2]))
    out["joined_frame"] = int(first[0]) if len(first) else -1
    if len(first):
        k = first[0]
        out["joined_vs_master_ms"] = (arrivals[2][k] - arrivals[0][k]) * 1e3
    return out


def line(name: str, a: dict) -> str:
    return (f"  {name}: {a['frames']} frames, remote − master mean {a['mean']:+.3f} ms, |.| p50 {a['p50']:.3f}, "
            f"p99 {a['p99']:.3f}, max {a['max']:.3f} ms  (target p99 ≤ 2 ms: {'met' if a['p99'] <= 2.0 else 'NOT met'})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--late", type=float, default=5.0)
    ap.add_argument("--kill-at", type=float, default=10.0)
    ap.add_argument("--only", choices=["together", "late", "killed"])
    args = ap.parse_args()
    print(f"sync bench: a master and two remotes on loopback, each on its own virtual bus (9 servos), 100 Hz, "
          f"no audio; {os.cpu_count()} cores; load {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        show = make_show(tmp, args.seconds)
        if args.only in (None, "together"):
            t0 = time.monotonic()
            r = run(show, tmp)
            print(f"1. together, {args.seconds:g} s ({time.monotonic() - t0:.0f} s, load {load()})")
            for i, a in enumerate(r["agree"], 1):
                print(line(f"remote {i}", a))
            for i, e in enumerate(r["errs"]):
                rep = [x for x in e.splitlines() if x.startswith(("frames sent", "offset to the master", "ignored", "sync:"))]
                print(f"  {'master' if i == 0 else f'remote {i}'} says: " + " | ".join(rep))
        if args.only in (None, "late"):
            t0 = time.monotonic()
            r = run(show, tmp, late=args.late)
            print(f"2. remote 2 starts {args.late:g} s late ({time.monotonic() - t0:.0f} s, load {load()})")
            print(f"  remote 2 joined at frame {r['joined_frame']} ({r['joined_frame'] / 100:.2f} s); that frame arrived "
                  f"{r.get('joined_vs_master_ms', float('nan')):+.3f} ms from the master's")
            print(line("remote 2 after joining", r["agree"][1]))
            print(line("remote 1", r["agree"][0]))
        if args.only in (None, "killed"):
            t0 = time.monotonic()
            r = run(show, tmp, kill_at=args.kill_at)
            print(f"3. master killed {args.kill_at:g} s into the show ({time.monotonic() - t0:.0f} s, load {load()})")
            for i, dt in enumerate(r["rest_after_kill"], 1):
                print(f"  remote {i}: at rest {dt:.2f} s after the kill (sync timeout {TIMEOUT:g} s + ease); exit {r['returncodes'][i]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
