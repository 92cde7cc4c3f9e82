"""The virtual Dynamixel bus against the wire: round trips measured through the real SDK.

Runs the SDK (``PortHandler`` + ``PacketHandler``, unchanged) against ``VirtualBus`` on its
pseudo-terminal and prints, per exchange, the median round trip (and p10/p90) beside the
time the bytes need on a real wire at the line rate (10 bits a byte) plus the servos'
Return Delay Time: a reply must never come sooner than that, and should come within 10 %
of it (the rest is the pseudo-terminal and the scheduler).

Then the frame budget at 100 Hz (how many servos fit at 1 Mbps and 57 600 baud), and the
packets pypot loses to its flush before every packet on a pseudo-terminal.

    .venv/bin/python bench/bus.py            # 300 exchanges each
    .venv/bin/python bench/bus.py -n 1000
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler  # noqa: E402

from animatronic.servo.dynamixel import frame_budget, servos_that_fit  # noqa: E402
from animatronic.servo.sim import VirtualBus  # noqa: E402

IDS = list(range(1, 10))


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def timed(fn, n: int) -> np.ndarray:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        ok = fn()
        dt = time.perf_counter() - t
        if ok:
            out.append(dt)
    return np.array(out) * 1e3


def row(name: str, ms: np.ndarray, wire_ms: float, n: int) -> bool:
    if not len(ms):
        print(f"  {name:34s} no answers")
        return False
    med = float(np.median(ms))
    p10, p90 = np.percentile(ms, [10, 90])
    early = int(np.count_nonzero(ms < wire_ms * 0.999))
    ok = wire_ms <= med <= wire_ms * 1.1
    print(f"  {name:34s} median {med:7.3f} ms (p10 {p10:.3f}, p90 {p90:.3f}); wire {wire_ms:6.3f} ms; "
          f"ratio {med / wire_ms:5.2f}; answered {len(ms)}/{n}; sooner than the wire: {early}"
          f"  [{'within 10 %' if ok else 'NOT within 10 %'}]")
    return ok


def exchanges(baud: int, n: int, rdt: int) -> bool:
    with VirtualBus({i: 1200 for i in IDS}, baud=baud) as vb:
        for i in IDS:
            vb.set(i, "return_delay_time", rdt)
        port = PortHandler(vb.port)
        port.openPort()
        port.setBaudRate(baud)
        ph = PacketHandler(2.0)
        b = 10.0 / baud * 1e3
        delay = rdt * 2e-3
        print(f"{baud} baud, Return Delay Time {rdt} ({delay:.3f} ms), 9 × XL330-M288:")
        ok = row("ping", timed(lambda: ph.ping(port, 1)[1] == COMM_SUCCESS, n), (10 + 14) * b + delay, n)
        ok &= row("read Present Position", timed(lambda: ph.read4ByteTxRx(port, 1, 132)[1] == COMM_SUCCESS, n),
                  (14 + 15) * b + delay, n)
        gr = GroupSyncRead(port, ph, 132, 4)
        for i in IDS:
            gr.addParam(i)
        ok &= row("Sync Read of 9 (132, 4 bytes)", timed(lambda: gr.txRxPacket() == COMM_SUCCESS, n),
                  (14 + 9) * b + 9 * (15 * b + delay), n)
        ok &= row("Fast Sync Read of 9", timed(lambda: gr.fastSyncRead() == COMM_SUCCESS, n),
                  (14 + 9 + 8 + 9 * 8) * b + delay, n)
        port.closePort()
    return ok


def pypot_flush(n: int) -> None:
    try:
        import pypot.dynamixel as pd
    except ImportError:
        print("pypot: not installed (setup.sh installs it)")
        return
    with VirtualBus({1: 12, 2: 12, 3: 29}, baud=1_000_000) as vb:
        io = pd.DxlIO(vb.port, baudrate=1_000_000, timeout=0.05)
        io.enable_torque([1, 2, 3])
        for gap in (0.0, 0.001):
            before = vb.count()
            errors = 0
            for k in range(n):
                io.set_goal_position({1: 10.0 + k % 20, 2: -10.0, 3: 20.0})
                if gap:
                    time.sleep(gap)
                try:
                    io.get_present_position([1])
                except Exception:  # noqa: BLE001 - counted
                    errors += 1
            got = sum(1 for r in vb.records(before) if r.inst == 0x83)
            print(f"  pypot sync write then a read {'at once' if not gap else f'{gap * 1e3:g} ms later'}: "
                  f"{n - got} of {n} sync writes lost ({100 * (n - got) / n:.0f} %), {errors} reads failed")
        io.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-n", type=int, default=300, help="exchanges per row (default 300)")
    args = ap.parse_args()
    print(f"bus bench: the SDK against the virtual bus on a pseudo-terminal; {os.cpu_count()} cores")
    print(f"load before: {load()}")
    ok = exchanges(1_000_000, args.n, 0)
    ok &= exchanges(1_000_000, args.n, 250)
    ok &= exchanges(57_600, max(50, args.n // 5), 0)
    print(f"load after: {load()}")
    print("frame budget at 100 Hz (Sync Write of Goal Position every frame; read-back = one read in the gap after a frame):")
    for baud in (1_000_000, 57_600):
        b9 = frame_budget(9, baud=baud, rate=100)
        print(f"  {baud:>9} baud: 9 servos write {b9.write_ms:.2f} ms + read-back {b9.read_ms:.2f} ms of 10 ms; "
              f"servos that fit: {servos_that_fit(baud, 100, monitor=False)} without read-back, "
              f"{servos_that_fit(baud, 100)} with Fast Sync Read, {servos_that_fit(baud, 100, fast=False)} with Sync Read")
    print("a client's flush on the pseudo-terminal (pypot flushes before every packet):")
    pypot_flush(200)
    print("round trips within 10 % of the wire: " + ("all" if ok else "NOT all"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
