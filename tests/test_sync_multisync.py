"""FPP MultiSync: the packets, the master's send schedule and the remote's clock, on a
fake clock (exact, no network)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from animatronic.playback.clock import FakeTimer, WallClock
from animatronic.sync.master import MultiSyncMaster
from animatronic.sync.packets import MEDIA, SEQ, START, STOP, SYNC, SyncPacket, decode, encode
from animatronic.sync.remote import RemoteClock


def test_sync_packet_bytes_as_fpp_builds_them():
    b = encode(SYNC, SEQ, "talk.fseq", 42, 0.42)
    assert b == (b"FPPD" + bytes([1]) + struct.pack("<H", 11 + 9) + bytes([2, 0]) + struct.pack("<I", 42)
                 + struct.pack("<f", 0.42) + b"talk.fseq\0")
    assert len(b) == 7 + 11 + 9
    p = decode(b)
    assert p == SyncPacket(SYNC, SEQ, 42, pytest.approx(0.42), "talk.fseq")


@pytest.mark.parametrize("data, why", [
    (b"", "garbage"),
    (b"hello world, not a sync packet", "garbage"),
    (encode(SYNC, SEQ, "a.fseq", 1, 0.01)[:-3], "truncated"),
    (b"FPPD" + bytes([1]) + struct.pack("<H", 5) + bytes(5), "truncated"),
    (b"FPPD" + bytes([4]) + struct.pack("<H", 3) + b"abc", "other type"),  # a ping
    (encode(SYNC, SEQ, "a.fseq")[:7] + bytes([9, 0]) + encode(SYNC, SEQ, "a.fseq")[9:], "other version"),  # action 9
    (encode(SYNC, SEQ, "a.fseq")[:8] + bytes([7]) + encode(SYNC, SEQ, "a.fseq")[9:], "other version"),  # file type 7
    (encode(SYNC, SEQ, "a.fseq") + b"xx", "other version"),  # longer than it says
])
def test_bad_packets_say_why(data, why):
    assert decode(data) == why


class Sent(list):
    def __call__(self, data: bytes) -> None:
        self.append((TIMER.now(), decode(data)))


TIMER = FakeTimer()


def test_master_sends_at_fpps_rates():
    global TIMER
    TIMER = timer = FakeTimer(10.0)
    clock = WallClock(timer)
    sent = Sent()
    master = MultiSyncMaster(_Src(clock), sent, seq_name="talk.fseq", media_name="talk.wav", rate=100, timer=timer)
    clock.start(0.0, now=10.0)
    nxt = 10.0
    while timer.now() < 12.0:
        nxt = master.pump(timer.now())
        timer.sleep_until(nxt)
    master.stop()
    seq = [(round((t - 10.0) * 100), p.frame) for t, p in sent if p.file_type == SEQ and p.action == SYNC]
    frames = [f for _, f in seq]
    assert frames[:12] == [0, 4, 8, 12, 16, 20, 24, 28, 32, 42, 52, 62]
    assert frames[-1] == 192 and all(b - a == 10 for a, b in zip(frames[9:], frames[10:]))
    assert all(at == f for at, f in seq)  # each sent at the moment of its frame
    media = [p.seconds for _, p in sent if p.file_type == MEDIA and p.action == SYNC]
    assert media == pytest.approx([0.0, 0.5, 1.0, 1.5])
    kinds = [(p.action, p.file_type) for _, p in sent]
    assert kinds[:4] == [(3, SEQ), (START, SEQ), (3, MEDIA), (START, MEDIA)]
    assert kinds[-2:] == [(STOP, SEQ), (STOP, MEDIA)]


class _Src:
    def __init__(self, clock):
        self.clock = clock

    def start(self, at=0.0, *, preroll=0.0):
        self.clock.start(at - preroll)

    def stop(self):
        self.clock.stop()

    def when(self, t):
        return self.clock.when(t)

    def position(self, now=None):
        p = self.clock.position(now)
        return 0.0 if p is None else p


def feed_syncs(remote, timer, *, start, until, master_at=0.0, delay=lambda i: 0.0, every=0.1, skew=0.0):
    """A master whose show time is ``master_at + (t − start) × (1 + skew)``, sending a Sync
    every ``every`` s; packet ``i`` arrives ``delay(i)`` late."""
    t, i = start, 0
    while t < until:
        pos = master_at + (t - start) * (1 + skew)
        timer.at(t + delay(i), lambda d=encode(SYNC, SEQ, "a.fseq", int(pos * 100), pos): remote.feed(d, timer.now()))
        t += every
        i += 1


def test_remote_locks_on_the_least_delayed_packet_and_never_jumps_for_small_offsets():
    timer = FakeTimer(100.0)
    remote = RemoteClock(["a.fseq"], timer=timer)
    assert remote.when(0.0) is None  # before the master: the player waits
    rng = np.random.default_rng(2)
    delays = rng.uniform(0.0, 0.004, 200)
    delays[::7] = 0.0002  # now and then a packet comes straight through
    feed_syncs(remote, timer, start=100.0, until=110.0, delay=lambda i: float(delays[i]))
    seen = []
    while timer.now() < 110.0:
        timer.advance(0.001)
        seen.append((timer.now(), remote.position()))
    t, p = np.array(seen).T
    true = t - 100.0
    late = t > 101.0
    assert np.abs(p[late] - true[late]).max() < 0.0006  # within the straight-through packets' delay
    # Slewing: the clock never runs more than 5 % fast or slow, never steps.
    rate = np.diff(p) / np.diff(t)
    assert rate.min() >= 0.95 - 1e-9 and rate.max() <= 1.05 + 1e-9
    assert remote.epoch == 1 and remote.jumps == 0
    assert remote.when(5.0) == pytest.approx(105.0, abs=0.0006)
    line = remote.report_lines()[0]
    assert line.startswith("offset to the master: mean ") and "over " in line


def test_remote_jumps_for_a_large_offset_and_stops_when_the_master_goes_silent():
    timer = FakeTimer(0.0)
    remote = RemoteClock(["a.fseq"], timer=timer, timeout=2.0)
    feed_syncs(remote, timer, start=0.0, until=3.0, master_at=10.0)
    feed_syncs(remote, timer, start=3.0, until=4.95, master_at=40.0)  # the master seeked to 40 s
    timer.sleep_until(2.99)
    assert remote.position() == pytest.approx(12.99, abs=1e-6)
    timer.sleep_until(3.01)
    assert remote.position() == pytest.approx(40.01, abs=1e-6) and remote.epoch == 2 and remote.jumps == 1
    timer.sleep_until(6.85)
    assert remote.when(41.0) is not None  # 1.95 s since the last packet (4.9 s)
    timer.sleep_until(6.95)
    assert remote.when(41.0) is None  # 2.05 s: the master is lost
    assert "nothing from the master for 2 s" in remote.report_lines()[-1]
    assert remote.position() == pytest.approx(41.9, abs=1e-5)  # held where it was last heard


def test_remote_counts_what_it_ignores_and_follows_start_stop():
    timer = FakeTimer(0.0)
    remote = RemoteClock(["a.fseq", "a.wav"], timer=timer)
    for data in (b"junk", encode(SYNC, SEQ, "other.fseq", 5, 0.05), encode(SYNC, SEQ, "a.fseq")[:-2],
                 b"FPPD\x04\x03\x00abc", encode(SYNC, SEQ, "a.fseq")[:7] + b"\x09" + encode(SYNC, SEQ, "a.fseq")[8:]):
        remote.feed(data, 0.0)
    assert remote.ignored == {"garbage": 1, "other sequence": 1, "truncated": 1, "other type": 1, "other version": 1}
    assert remote.when(0.0) is None
    remote.feed(encode(START, SEQ, "a.fseq"), 1.0)
    remote.feed(encode(SYNC, MEDIA, "a.wav", 0, 2.5), 1.0)  # media syncs of the show's audio count too
    timer.sleep_until(1.5)
    assert remote.position() == pytest.approx(3.0)
    remote.feed(encode(STOP, SEQ, "a.fseq"), 1.5)
    assert remote.when(3.0) is None and remote.stopped_by == "the master stopped"
    assert "ignored packets: 1 garbage, 1 other sequence, 1 other type, 1 other version, 1 truncated" in remote.report_lines()


def test_remote_frame_number_when_seconds_are_zero():
    timer = FakeTimer(0.0)
    remote = RemoteClock(["a.fseq"], rate=40, timer=timer)
    remote.feed(encode(SYNC, SEQ, "a.fseq", 80, 0.0), 0.0)  # an old master: frame only
    assert remote.position(0.0) == pytest.approx(2.0)


def kernel_stamps_on(timeout: float = 10.0):
    """A socket with SO_TIMESTAMPNS whose packets are stamped on arrival (kept open: the
    kernel keeps stamping while one socket asks)."""
    import socket
    import struct
    import time

    from animatronic.sync.remote import _SO_TIMESTAMPNS

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    probe.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        probe.sendto(b"probe", probe.getsockname())
        time.sleep(0.1)
        _data, anc, _flags, _addr = probe.recvmsg(64, 64)
        sec, nsec = struct.unpack_from("@ll", anc[0][2])
        if time.time() - (sec + nsec * 1e-9) > 0.05:  # stamped when it came, 0.1 s ago
            return probe
    probe.close()
    raise AssertionError(f"the kernel did not stamp packets on arrival within {timeout} s")


@pytest.mark.realtime
def test_listener_stamps_packets_when_they_arrived_not_when_read():
    import socket
    import time

    from animatronic.sync.remote import Listener

    remote = RemoteClock(["a.fseq"])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    listener = Listener(sock, remote)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # Linux turns receive stamps on for the whole machine a moment after the first socket
    # asks (a deferred kernel work item); until then a packet is stamped when it is read.
    # On a loaded machine that moment came after this test's packet (1 run of 6 at load 9):
    # wait until a probe socket's packets carry their arrival time, as a master's stream
    # does once it flows.
    probe = kernel_stamps_on()
    t0 = time.monotonic()
    out.sendto(encode(SYNC, SEQ, "a.fseq", 0, 0.0), sock.getsockname())
    time.sleep(0.5)  # the packet waits in the socket while the player is still setting up
    listener.start()
    try:
        wait = time.monotonic() + 5
        while remote.when(0.0) is None and time.monotonic() < wait:
            time.sleep(0.01)
        assert listener.kernel_stamps
        # Show time 0 was when the packet arrived (t0), not 0.5 s later when it was read.
        assert remote.when(0.0) == pytest.approx(t0, abs=0.02)
    finally:
        listener.close()
        out.close()
        probe.close()
