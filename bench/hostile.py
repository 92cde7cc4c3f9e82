"""Run the hostile-input corpus of issue 12 and print what broke the promise.

    .venv/bin/python bench/hostile.py [--jobs N] [--filter TEXT] [--list] [-v]

Every case runs in a fresh process (``python -m animatronic ...``) with a timeout, so a
hang, a signal or a special file is real. Prints counts per kind of failure (traceback,
hang, wrong exit status, partial file, servos not at rest, no one-line message) and, with
-v, each failing case with the last lines of its stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from hostile import FAILURES, build, run_case, summarise  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--filter", default="")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("-v", "--verbose", action="store_true")
    ap.add_argument("--dir", help="fixture folder (default: a temporary one)")
    args = ap.parse_args()

    folder = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="hostile-"))
    env = dict(os.environ, ANIMATRONIC_CACHE=str(folder / "cache"), COLUMNS="120")
    os.environ.update(env)
    cases = [c for c in build(folder) if args.filter in c.name]
    if args.list:
        for c in cases:
            print(c.name, " ".join(c.argv)[:150])
        return 0
    print(f"load before: {os.popen('uptime').read().strip()}")
    t0 = time.monotonic()
    # Signal cases are timing-sensitive: run them alone, after the rest.
    plain = [c for c in cases if c.signal is None]
    timed = [c for c in cases if c.signal is not None]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        outcomes = list(pool.map(lambda c: run_case(c, cwd=folder, env=env), plain))
    outcomes += [run_case(c, cwd=folder, env=env) for c in timed]
    took = time.monotonic() - t0
    bad = [o for o in outcomes if not o.ok]
    for o in bad:
        print(f"FAIL {o.case.name}: {', '.join(o.failures)} (exit {o.status}, {o.seconds:.1f} s)")
        if args.verbose:
            tail = [ln for ln in o.stderr.strip().splitlines() if ln.strip()][-3:]
            for ln in tail:
                print(f"     {ln[:200]}")
    counts = summarise(outcomes)
    print(f"\ncorpus: {len(outcomes)} runs, {len(bad)} broke the promise ({took:.0f} s, {args.jobs} jobs)")
    print("  " + ", ".join(f"{k} {counts[k]}" for k in FAILURES))
    print(f"load after: {os.popen('uptime').read().strip()}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
