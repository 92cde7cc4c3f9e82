"""Playback timing, measured where the frames land: the virtual bus's arrival times.

Plays a synthetic show (a numpy-made tone, keyframes on every control so every frame
changes) at 100 Hz on ``--port sim`` with the null audio device, then prints from what
the virtual bus recorded (its own process stamps every packet with ``time.monotonic()``
as it reads it off the pseudo-terminal):

* interval jitter: |arrival interval − 1/rate| between consecutive show frames, p50/p99/max;
* audio–servo offset: arrival − (moment the frame's sound is heard − lead), mean/max, where
  the moment a sound is heard is reconstructed offline from *all* the audio device's
  callbacks (per second the least-delayed one, a line fitted through them, plus the
  transport's latency) — not from the player's online estimate;
* drift: median offset over the last 5 s minus the first 5 s.

Each figure is printed per run and as the median of the runs, with the machine's load.
Targets: p99 interval error ≤ 1 ms, mean |offset| ≤ 2 ms, drift ≤ 2 ms.

    .venv/bin/python bench/playback.py              # 60 s, 3 runs
    .venv/bin/python bench/playback.py --long       # 10 minutes, 1 run
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from animatronic.pipeline import render_show  # noqa: E402
from animatronic.playback.audio import Transport, load_audio  # noqa: E402
from animatronic.playback.player import Player, bus_frames  # noqa: E402
from animatronic.render import channels_for  # noqa: E402
from animatronic.servo.simbus import SimBus  # noqa: E402
from animatronic.show import load_show  # noqa: E402

TARGETS = {"p99 interval error": 1.0, "mean |offset|": 2.0, "|drift|": 2.0}


def make_show(folder: Path, seconds: float, rate: float) -> Path:
    """A show of ``seconds`` with a synthetic tone and keyframes on every control."""
    import soundfile as sf

    sr = 22_050
    t = np.arange(int(seconds * sr)) / sr
    tone = 0.2 * np.sin(2 * np.pi * 220 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 3 * t))
    sf.write(folder / "tone.wav", tone.astype(np.float32), sr)
    keys = lambda f, lo, hi: ", ".join(  # noqa: E731
        f"[{x:.2f}, {lo + (hi - lo) * (0.5 + 0.5 * np.sin(f * x)):.3f}, \"smooth\"]" for x in np.arange(0, seconds + 0.01, 0.5)
    )
    text = f"""format = "animatronic-show/1"
title = "bench"
rig = "head"
rate = {rate}

[audio]
path = "tone.wav"

[[tracks]]
name = "jaw"
control = "jaw"
keys = [{keys(7.0, 0.0, 1.0)}]

[[tracks]]
name = "nod"
control = "nod"
keys = [{keys(1.3, -0.6, 0.6)}]

[[tracks]]
name = "tilt"
control = "tilt"
keys = [{keys(0.7, -0.5, 0.5)}]

[[tracks]]
name = "turn"
control = "turn"
keys = [{keys(0.4, -0.5, 0.5)}]
"""
    p = folder / "bench.show"
    p.write_text(text)
    return p


def heard_times(log: list[tuple[float, int]], samplerate: int, at: float, latency: float, show_t: np.ndarray) -> np.ndarray:
    """Monotonic time at which each show time in ``show_t`` is heard, from the callbacks.

    Per second of callbacks the least-delayed one (largest ``sample time − callback
    time``) is the truth of that second; a line through them allows for a device clock
    that runs at a slightly different rate from the system's.
    """
    a = np.asarray(log, dtype=float)
    tc, n = a[:, 0], a[:, 1]
    off = at + n / samplerate - tc
    sec = np.floor(tc - tc[0]).astype(int)
    keep = sec >= 1  # the first second holds the start-up burst
    idx = [np.flatnonzero(keep & (sec == s)) for s in np.unique(sec[keep])]
    best = np.array([i[np.argmax(off[i])] for i in idx if len(i)])
    slope, icpt = np.polyfit(tc[best], off[best], 1)
    # show time s is heard at T with s = T + off(T) - latency → T = (s + latency - icpt) / (1 + slope)
    return (show_t + latency - icpt) / (1.0 + slope)


PROBE = r"""
import os, sys, time
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(15))
except OSError:
    pass
out = []
end = time.monotonic() + float(sys.argv[1])
while True:
    t = time.monotonic()
    if t > end:
        break
    time.sleep(0.001)
    late = time.monotonic() - t - 0.001
    if late > 0.004:
        out.append(f"{t:.6f} {late:.6f}")
print("\n".join(out))
"""


def start_probe(seconds: float) -> subprocess.Popen:
    """An independent process that sleeps 1 ms at a time (real-time priority if allowed)
    and notes every wake-up more than 4 ms late: stalls of the machine itself."""
    return subprocess.Popen([sys.executable, "-c", PROBE, str(seconds)], stdout=subprocess.PIPE, text=True)


def probe_stalls(proc: subprocess.Popen) -> np.ndarray:
    out, _ = proc.communicate()
    rows = [line.split() for line in out.splitlines() if line.strip()]
    return np.array([[float(a), float(b)] for a, b in rows]).reshape(-1, 2)


def run_once(show_path: Path, *, spin_ms: float, realtime: bool, monitor_hz: float, lead_ms: float) -> dict[str, float]:
    show, rig = load_show(show_path)
    result = render_show(show, rig)
    samples, sr = load_audio(show.audio_path())
    channels = channels_for(show, rig)
    bus = SimBus({c.id: int(c.zero) for c in channels})
    bus.open()
    fr = bus_frames(show, rig, result.frames, bus.units)
    bus.configure(fr.servos, speeds=fr.speeds, watchdog_ms=1000)
    transport = Transport(samples, sr, device="null", record=True)
    lead = lead_ms / 1000.0
    player = Player(transport, bus, fr, lead=lead, monitor_hz=monitor_hz, spin_ms=spin_ms, realtime=realtime)
    records_before = bus.virtual.count()
    probe = start_probe(len(fr.t) / fr.rate + 2.0)
    player.start(0.0)
    player.wait()
    stalls = probe_stalls(probe)
    res = player.result
    ids = [c.id for c in channels]
    arrive, goals = bus.virtual.goal_frames(ids, records_before)
    bus.close()
    transport.close()
    if res.fault:
        raise SystemExit(f"bench: the play failed: {res.fault}")

    k, due, sent = res.log.view()
    i0 = res.sends_before_show
    arrive = arrive[i0 : i0 + len(k)]
    goals = goals[i0 : i0 + len(k)]
    wrong = int(np.count_nonzero(np.any(goals != fr.values[k], axis=1)))
    period = 1.0 / fr.rate
    consecutive = np.diff(k) == 1
    ierr = np.abs(np.diff(arrive)[consecutive] - period) * 1e3
    heard = heard_times(transport.callback_log, sr, transport.origin, transport.latency, fr.t[k])
    offset = (arrive - (heard - lead)) * 1e3
    tk = fr.t[k]
    first = offset[tk <= tk[0] + 5.0]
    last = offset[tk >= tk[-1] - 5.0]
    send_err = np.abs(np.diff(sent)[consecutive] - period) * 1e3
    transfer = (arrive - sent) * 1e3  # write returned → the virtual bus read it
    return {
        "frames": len(k), "of": len(fr.t), "skipped": res.skipped, "late": res.late, "wrong goals": wrong,
        "p50 interval error": float(np.percentile(ierr, 50)), "p99 interval error": float(np.percentile(ierr, 99)),
        "max interval error": float(ierr.max()),
        "mean offset": float(offset.mean()), "mean |offset|": float(np.abs(offset).mean()),
        "max |offset|": float(np.abs(offset).max()),
        "|drift|": float(abs(np.median(last) - np.median(first))),
        "send p99 interval error": float(np.percentile(send_err, 99)),
        "send max interval error": float(send_err.max()),
        "late after due p99": float(np.percentile((sent - due) * 1e3, 99)),
        "transfer p50": float(np.percentile(transfer, 50)), "transfer p99": float(np.percentile(transfer, 99)),
        "transfer max": float(transfer.max()),
        "realtime": float(res.realtime),
        "probe stalls": float(len(stalls)), "probe max stall": float(stalls[:, 1].max() * 1e3) if len(stalls) else 0.0,
        "sender stalls": float(np.count_nonzero(send_err > 4.0)),
        "sender stalls with probe": float(sum(
            1 for i in np.flatnonzero(np.diff(sent)[consecutive] - period > 0.004)
            if len(stalls) and np.any(np.abs(stalls[:, 0] - sent[:-1][consecutive][i]) < 0.05)
        )),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--long", action="store_true", help="10 minutes, one run")
    ap.add_argument("--repeat", type=int, default=None, help="runs (default 3; 1 with --long)")
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--spin-ms", type=float, default=1.0)
    ap.add_argument("--no-realtime", action="store_true", help="do not ask for SCHED_FIFO on the sending thread")
    ap.add_argument("--monitor-hz", type=float, default=10.0)
    ap.add_argument("--lead-ms", type=float, default=0.0)
    args = ap.parse_args()
    seconds = 600.0 if args.long else args.seconds
    repeat = args.repeat or (1 if args.long else 3)

    def load() -> str:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()

    print(f"playback bench: {seconds:g} s show at {args.rate:g} Hz, 9 servos on the virtual bus (own process), "
          f"null audio, spin {args.spin_ms:g} ms, monitor {args.monitor_hz:g} Hz, lead {args.lead_ms:g} ms, {repeat} run(s)")
    print(f"machine: {os.cpu_count()} cores; load before: {load()}")
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        show = make_show(Path(tmp), seconds, args.rate)
        for r in range(repeat):
            t0 = time.monotonic()
            m = run_once(show, spin_ms=args.spin_ms, realtime=not args.no_realtime, monitor_hz=args.monitor_hz, lead_ms=args.lead_ms)
            runs.append(m)
            print(f"run {r + 1}: {int(m['frames'])}/{int(m['of'])} frames, {int(m['skipped'])} skipped, {int(m['late'])} late, "
                  f"{int(m['wrong goals'])} with wrong goals, real-time priority: {'yes' if m['realtime'] else 'no'} "
                  f"({time.monotonic() - t0:.0f} s)")
            print("       interval error p50 {p50 interval error:.3f} / p99 {p99 interval error:.3f} / max {max interval error:.3f} ms; "
                  "offset mean {mean offset:+.3f}, mean |.| {mean |offset|:.3f}, max |.| {max |offset|:.3f} ms; "
                  "drift {|drift|:.3f} ms".format(**m))
            print("       where it goes: sender interval error p99 {send p99 interval error:.3f} / max {send max interval error:.3f} ms, "
                  "sent after due p99 {late after due p99:.3f} ms; pty transfer (write returned → virtual bus read) "
                  "p50 {transfer p50:.3f} / p99 {transfer p99:.3f} / max {transfer max:.3f} ms".format(**m))
            print("       stalls over 4 ms: sender {sender stalls:.0f} ({sender stalls with probe:.0f} of them while an independent "
                  "probe process also stalled); probe {probe stalls:.0f}, longest {probe max stall:.1f} ms".format(**m))
            print(f"       load: {load()}")
    print("median over runs:")
    ok = True
    for key in ("p50 interval error", "p99 interval error", "max interval error", "mean offset", "mean |offset|", "max |offset|", "|drift|"):
        v = float(np.median([m[key] for m in runs]))
        target = TARGETS.get(key)
        verdict = "" if target is None else (f"  (target ≤ {target:g} ms: {'met' if v <= target else 'NOT met'})")
        ok &= target is None or v <= target
        print(f"  {key:20s} {v:8.3f} ms{verdict}")
    print("all targets met" if ok else "some targets NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
