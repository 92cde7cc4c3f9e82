"""The default test suite, again and again, beside a CPU hog: does it pass on a loaded machine?

Starts ``stress-ng --cpu N`` (default 4) and runs ``python -m pytest -q -p no:cacheprovider
[ARGS]`` ``--runs`` times in a row (default 20), printing per run: passed/failed counts, the
duration, the load average; and at the end how many runs passed and the failing tests.
Stops stress-ng when done (or interrupted).

    .venv/bin/python bench/stress.py                         # 20 × the default suite beside stress-ng --cpu 4
    .venv/bin/python bench/stress.py --runs 20 -- tests/test_player_core.py tests/test_fseq.py
    .venv/bin/python bench/stress.py --runs 10 -- -m realtime   # only the real-clock tests
    .venv/bin/python bench/stress.py --runs 20 --copies 4 --cpu 0  # 4 copies of the suite load each other

With ``--copies N`` the runs are shared by N copies of the suite running side by side (each with
its own ``--basetemp``), so every run has N - 1 other copies beside it as its load — the issue's
"two parallel copies of itself" with N = 3 — and the waits of the real-clock tests overlap.

First it measures the round trip of a ping to the virtual bus on its pseudo-terminal
(``--pings``), the figure the pseudo-terminal reply slack (``PTY_SLACK_MS``) comes from.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _commit() -> str:
    r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return r.stdout.strip() or "?"


def pty_latency(n: int) -> str:
    """Round trips of a ping to the virtual bus on its pseudo-terminal, n times: the figure
    behind ``PTY_SLACK_MS`` (the bus answers when the OS runs its process)."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from animatronic.servo.protocol import make_packet
    from animatronic.servo.sim import VirtualBus
    from dynamixel_sdk import PortHandler

    with VirtualBus({1: 1200}) as vb:
        port = PortHandler(vb.port)
        port.openPort()
        ping, ms = make_packet(1, 0x01, b""), []
        for _ in range(n):
            t0, got = time.monotonic(), b""
            port.ser.write(ping)
            while len(got) < 14 and time.monotonic() - t0 < 5.0:
                got += port.ser.read(64)
            ms.append((time.monotonic() - t0) * 1e3)
            time.sleep(0.01)
        port.closePort()
    r = np.array(ms)
    return (f"pty ping round trip ({n}): median {np.median(r):.2f} ms, p99 {np.percentile(r, 99):.1f} ms, "
            f"max {r.max():.1f} ms; over the SDK's 34 ms: {np.mean(r > 34) * 100:.1f} %")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--cpu", type=int, default=4, help="stress-ng --cpu workers (0: none)")
    ap.add_argument("--stop-on-fail", action="store_true")
    ap.add_argument("--logs", type=Path, help="folder for the whole pytest output of each failed run")
    ap.add_argument("--pings", type=int, default=1000, help="pty round trips measured first (0: none)")
    ap.add_argument("--copies", type=int, default=1, help="copies of the suite run side by side, sharing --runs")
    ap.add_argument("pytest_args", nargs="*")
    args = ap.parse_args()
    hog = None
    if args.cpu:
        if not shutil.which("stress-ng"):
            print("bench: stress-ng is not installed (apt-get install stress-ng)", file=sys.stderr)
            return 2
        hog = subprocess.Popen(["stress-ng", "--cpu", str(args.cpu), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f"stress bench: {args.runs} runs of pytest {' '.join(args.pytest_args) or '(default suite)'} beside "
          f"{f'stress-ng --cpu {args.cpu}' if args.cpu else 'no stress-ng'}, {args.copies} copies side by side; {os.cpu_count()} cores; "
          f"load before {load()}; commit {_commit()}", flush=True)
    passed_runs, failures, durations = 0, {}, []
    lock, stop, counter = threading.Lock(), threading.Event(), iter(range(1, args.runs + 1))

    def worker(copy: int) -> None:
        nonlocal passed_runs
        basetemp = Path(f"/tmp/stress-{os.getpid()}-{copy}")
        while not stop.is_set():
            with lock:
                i = next(counter, None)
            if i is None:
                return
            extra = ["--basetemp", str(basetemp)] if args.copies > 1 else []
            t0 = time.monotonic()
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *extra, *args.pytest_args],
                               cwd=ROOT, capture_output=True, text=True)
            dt = time.monotonic() - t0
            tail = [ln for ln in r.stdout.splitlines() if re.search(r"\d+ (passed|failed)", ln)]
            summary = tail[-1].strip("= ") if tail else f"exit {r.returncode}"
            failed = re.findall(r"^FAILED (\S+)", r.stdout, re.M) + re.findall(r"^ERROR (\S+)", r.stdout, re.M)
            ok = r.returncode == 0
            with lock:
                durations.append(dt)
                for f in failed:
                    failures[f] = failures.get(f, 0) + 1
                if not ok and args.logs:
                    args.logs.mkdir(parents=True, exist_ok=True)
                    (args.logs / f"run{i:02d}.txt").write_text(r.stdout + r.stderr, encoding="utf-8")
                passed_runs += ok
                who = f" copy {copy}" if args.copies > 1 else ""
                print(f"run {i:2d}{who}: {'pass' if ok else 'FAIL'}  {summary}  ({dt:.0f} s, load {load()})"
                      + ("".join(f"\n        {f}" for f in failed)), flush=True)
            if not ok and args.stop_on_fail:
                stop.set()

    try:
        time.sleep(5 if hog else 0)  # let the hog reach full load
        if args.pings:
            print(pty_latency(args.pings) + f"; load {load()}", flush=True)
        threads = [threading.Thread(target=worker, args=(k,), daemon=True) for k in range(1, max(1, args.copies) + 1)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        if hog is not None:
            hog.terminate()
            hog.wait(10)
    n = len(durations)
    med = sorted(durations)[n // 2] if n else float("nan")
    print(f"{passed_runs} of {n} runs passed; median {med:.0f} s a run; load after {load()}")
    for f, c in sorted(failures.items(), key=lambda x: -x[1]):
        print(f"  failed {c}×: {f}")
    return 0 if passed_runs == n else 1


if __name__ == "__main__":
    raise SystemExit(main())
