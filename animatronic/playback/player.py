"""The player: servo frames on a bus, in step with the sound.

:class:`Player` runs one sending thread that

1. reads where the servos are and eases them into the first frame (at half their speed
   limit, on the wall clock), so a show never starts with a jump;
2. starts the :class:`~animatronic.playback.audio.Transport` and, on a fixed period in
   show time (the show's rate), sends frame *k* at the monotonic moment the audio clock
   says its sound is heard, minus the lead — so frames never drift from the sound, and
   a frame that is late is sent late, never early, while frames more than a period
   behind are skipped (counted) instead of sent in a burst;
3. between frames, when there is time, polls the bus (a Sync Read of Present Position
   on Dynamixel) to notice a servo that stopped answering;
4. at the end, on :meth:`Player.stop` and on any fault, eases to the rest pose.

Nothing slow (rendering, printing, the UI) runs on that thread: it writes numbers into a
preallocated :class:`~animatronic.playback.sender.SendLog` and messages into
:attr:`Player.events`.

Time
----
Every "now" and every wait goes through a :class:`~animatronic.playback.clock.Timer`
(default: ``time.monotonic``). Tests give a
:class:`~animatronic.playback.clock.FakeTimer` and call :meth:`Player.run` on their own
thread: the frame logic then runs in simulated time, exactly and at once.

For the terminal editor
-----------------------
``Player(transport, bus=None)`` plays audio alone; with a bus it drives live servos too.
All methods return at once: ``start(at=)``, ``stop()``, ``position()`` (the audio
clock: draw the playhead from it), ``status()`` for a status line, ``wait()``; the result
is in :attr:`Player.result` once :attr:`Player.done` is set. A Player plays once; make a
new one (on the same transport and bus) for the next start.
"""

from __future__ import annotations

import gc
import math
import queue
import sys
import threading
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from animatronic.errors import ShowWarning
from animatronic.playback.clock import MONOTONIC, Timer
from animatronic.playback.sender import SendLog, interval_errors, summary_ms, try_realtime
from animatronic.render import Frames, Units, channels_for, to_units
from animatronic.rig import Rig
from animatronic.servo.bus import BusError, PortGone, ServoBus, ServoChannel, ServoErrors
from animatronic.show.model import Channel, Show

__all__ = ["BusFrames", "bus_frames", "servo_channels", "Player", "PlayResult", "PlayStatus", "Source"]


class Source(Protocol):
    """The clock a :class:`Player` follows, whoever drives it (see the module docstring).

    :class:`~animatronic.playback.audio.Transport` is one (the audio device's clock, or the
    system clock without audio); :mod:`animatronic.sync` has others (a MultiSync master's
    clock as a remote hears it). ``when`` is ``None`` while the clock does not run: before
    it started, after it stopped (a master that stopped or went silent).

    Optional attributes the player reads when present: ``epoch`` (an int that changes
    when the clock jumps, so the player finds its frame again), ``samples`` and
    ``samplerate`` (the audio's length, for playing without a bus).
    """

    def start(self, at: float = 0.0, *, preroll: float = 0.0) -> None: ...

    def stop(self) -> None: ...

    def when(self, t: float) -> float | None: ...

    def position(self, now: float | None = None) -> float: ...


@dataclass
class BusFrames:
    """A show's frames in one bus's units, with what the player needs for safety.

    Attributes
    ----------
    t : np.ndarray, shape=(n,)
        Show times of the frames (s).
    values : np.ndarray, shape=(n, k)
        Per channel, in ``units`` (int64 ticks or float µs), clamped to each channel.
    rest : np.ndarray, shape=(k,)
        The rest pose (zero pull) in ``units``.
    speeds : np.ndarray, shape=(k,)
        Speed limit per channel in ``units`` per second.
    channels : list of Channel
    units : {"ticks", "us"}
    rate : float
    warnings : list of ShowWarning
    servos : list of ServoChannel
        What the bus needs of each channel, in its units (:func:`servo_channels`).
    """

    t: np.ndarray
    values: np.ndarray
    rest: np.ndarray
    speeds: np.ndarray
    channels: list[Channel]
    units: Units
    rate: float
    warnings: list[ShowWarning] = field(default_factory=list)
    servos: list[ServoChannel] = field(default_factory=list)


def servo_channels(channels: list[Channel], units: Units, rest: np.ndarray | None = None) -> list[ServoChannel]:
    """The servo layer's view of show channels: id, limits and rest in bus ``units``,
    protocol and model (``rest``: the rest pose if already converted, else each zero)."""
    out = []
    for j, c in enumerate(channels):
        us = units == "us"
        lo, hi, zero = (c.min_us, c.max_us, c.zero_us) if us else (c.min, c.max, c.zero)
        out.append(ServoChannel(
            id=c.id, name=c.string, min=float(lo), max=float(hi), rest=float(zero if rest is None else rest[j]),
            protocol=c.protocol, model=c.model,
        ))
    return out


def bus_frames(show: Show, rig: Rig, frames: Frames, units: Units) -> BusFrames:
    """Convert rendered frames to a bus's units (see :func:`animatronic.render.to_units`)."""
    channels = channels_for(show, rig)
    values, warnings = to_units(frames, channels, units)
    zero = Frames(t=np.zeros(1), pulls=np.zeros((1, len(channels))), strings=frames.strings, rate=frames.rate)
    rest, _ = to_units(zero, channels, units)
    per_mm = np.array([c.ticks_per_mm_eff() if units == "ticks" else c.us_per_mm_eff() for c in channels])
    mm_s = np.array([
        min(rig.strings[c.string].max_speed_mm_s, c.max_speed_mm_s or math.inf) for c in channels
    ])
    return BusFrames(
        t=frames.t, values=values, rest=rest[0], speeds=mm_s * per_mm, channels=channels,
        units=units, rate=frames.rate, warnings=warnings, servos=servo_channels(channels, units, rest[0]),
    )


@dataclass
class PlayStatus:
    """What a live status line shows."""

    phase: str
    position: float
    frame: int
    frames: int
    late: int
    skipped: int
    offset_ms: float


@dataclass
class PlayResult:
    """What happened during a play (see :meth:`PlayResult.report_lines`)."""

    frames_sent: int = 0
    frames_total: int = 0
    late: int = 0
    skipped: int = 0
    jitter_ms: dict[str, float] = field(default_factory=dict)
    offset_ms: dict[str, float] = field(default_factory=dict)
    errors: dict[int, ServoErrors] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    fault: str | None = None
    port_gone: bool = False
    stopped: bool = False
    rested: bool = False
    realtime: bool = False
    log: SendLog | None = None
    t_ref: float = 0.0
    #: Frames written before the first show frame (ease-in, holding while audio starts).
    sends_before_show: int = 0
    #: Show time of the first frame played when the clock was already running at the
    #: start (a remote joining a master mid-show), else ``None``.
    joined_at: float | None = None
    #: Times the clock jumped (a seek, a remote catching up) and the player followed.
    jumps: int = 0
    #: The clock stopped before the show's end (the master stopped or went silent).
    clock_stopped: bool = False

    def report_lines(self, bus: ServoBus | None = None) -> list[str]:
        lines = [
            f"frames sent: {self.frames_sent} of {self.frames_total}"
            + (f", {self.skipped} skipped" if self.skipped else "") + f", late: {self.late}",
        ]
        if self.joined_at is not None:
            lines.append(f"joined the running clock at {self.joined_at:.2f} s")
        if self.jumps:
            lines.append(f"followed {self.jumps} clock jump{'s' if self.jumps != 1 else ''}")
        if self.clock_stopped:
            lines.append("the clock stopped before the end of the show")
        j, o = self.jitter_ms, self.offset_ms
        if j and not math.isnan(j["p50"]):
            lines.append(f"interval jitter: p50 {j['p50']:.3f} ms, p99 {j['p99']:.3f} ms, max {j['max']:.3f} ms")
        if o and not math.isnan(o["mean"]):
            lines.append(f"audio–servo offset (send − due): mean {o['mean']:+.3f} ms, max {o['max']:+.3f} ms")
        bad = {i: e for i, e in self.errors.items() if e.total or e.missing_since is not None}
        if self.errors:
            if bad:
                for i, e in sorted(bad.items()):
                    name = bus.id_name(i) if bus else f"servo {i}"
                    what = ", ".join(f"{v} {k}" for k, v in (("timeouts", e.timeouts), ("corrupt", e.corrupt), ("hardware errors", e.hardware)) if v)
                    lines.append(f"errors: {name}: {what or 'no answer'}")
            else:
                lines.append("errors: none")
        return lines


def _smoothstep(u: np.ndarray) -> np.ndarray:
    return u * u * (3.0 - 2.0 * u)


class Player:
    """Play frames on a bus in step with a transport (see the module docstring).

    Parameters
    ----------
    transport : Source
        The clock to follow: a :class:`~animatronic.playback.audio.Transport` (audio, or
        the wall clock), or a sync source.
    bus : ServoBus, optional
        Configured bus; ``None`` plays audio alone.
    frames : BusFrames, optional
        Required with a bus.
    lead : float
        Seconds the servos run ahead of the sound (the show's ``bus.lead_ms``).
    end : float, optional
        Show time to stop at (default: the last frame; without frames, the audio's end).
    monitor_hz : float
        How often to read back from the bus (0: never).
    ease_min : float
        Shortest ease into the first frame and out to the rest pose (s).
    rest_at_end : bool
        Ease to the rest pose at the end and on :meth:`stop`; ``False`` holds the last
        pose instead (the editor pausing). After a fault the servos rest regardless.
    spin_ms : float
        How long before each deadline the thread stops sleeping and spins.
    realtime : bool
        Ask the OS for real-time priority for the sending thread (silently refused
        without the privilege; see :attr:`PlayResult.realtime`).
    preroll : float
        Seconds of silence the audio starts with (plus the lead), so the audio clock
        has settled before the first frame is due.
    timer : Timer
        "Now" and waiting (default ``time.monotonic``; a FakeTimer in tests).
    clock_timeout : float or None
        How long to wait for the clock to run after starting it (an audio device's first
        callback); ``None`` waits until stopped (a remote waiting for its master).
    """

    def __init__(
        self,
        transport: Source,
        bus: ServoBus | None = None,
        frames: BusFrames | None = None,
        *,
        lead: float = 0.0,
        end: float | None = None,
        monitor_hz: float = 10.0,
        ease_min: float = 0.3,
        rest_at_end: bool = True,
        spin_ms: float = 1.0,
        realtime: bool = True,
        preroll: float = 0.1,
        timer: Timer = MONOTONIC,
        clock_timeout: float | None = 5.0,
    ) -> None:
        if bus is not None and frames is None:
            raise ValueError("a Player with a bus needs frames")
        self.transport = transport
        self.bus = bus
        self.frames = frames
        self.lead = float(lead)
        self.end = end
        self.monitor_hz = monitor_hz
        self.ease_min = ease_min
        self.rest_at_end = rest_at_end
        self.spin = spin_ms / 1000.0
        self.realtime = realtime
        self.preroll = preroll
        self.timer = timer
        self.clock_timeout = clock_timeout
        self.events: queue.SimpleQueue[str] = queue.SimpleQueue()
        self.result = PlayResult()
        self.done = threading.Event()
        self._stop = threading.Event()
        self._abort = threading.Event()
        self._thread: threading.Thread | None = None
        self._phase = "idle"
        self._k = 0
        self._last_offset = 0.0
        self._last_sent: np.ndarray | None = None
        self._sends = 0  # every frame written, ease and rest included
        n = 0 if frames is None else len(frames.t)
        self._log = SendLog.empty(n + 16)

    # -- control (any thread) ------------------------------------------------------------

    def start(self, at: float = 0.0) -> None:
        """Begin: ease in, start the audio at show time ``at``, play. Returns at once."""
        if self._thread is not None:
            raise RuntimeError("a Player plays once; make a new one to play again")
        self._at = float(at)
        self._thread = threading.Thread(target=self._run, name="animatronic-sender", daemon=True)
        self._thread.start()

    def run(self, at: float = 0.0) -> PlayResult:
        """Play on the calling thread until the end (what :meth:`start` runs on its own
        thread); with a FakeTimer this is the whole show in simulated time."""
        if self._thread is not None:
            raise RuntimeError("a Player plays once; make a new one to play again")
        self._at = float(at)
        self._thread = threading.current_thread()
        self._run()
        return self.result

    def stop(self, *, abort: bool = False) -> None:
        """Ask the show to stop; the servos ease to the rest pose (``abort``: go there at
        once, no easing), or hold where they are with ``rest_at_end=False``. Returns at
        once; :meth:`wait` for the end."""
        if abort:
            self._abort.set()
        self._stop.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the end; ``True`` when done."""
        return self.done.wait(timeout)

    @property
    def started(self) -> bool:
        return self._thread is not None

    @property
    def running(self) -> bool:
        return self._thread is not None and not self.done.is_set()

    def position(self) -> float:
        """Show time heard now (the audio clock)."""
        return self.transport.position()

    def status(self) -> PlayStatus:
        n = 0 if self.frames is None else len(self.frames.t)
        return PlayStatus(
            phase=self._phase, position=self.transport.position(), frame=self._k, frames=n,
            late=self.result.late, skipped=self.result.skipped, offset_ms=self._last_offset * 1e3,
        )

    # -- the sending thread ------------------------------------------------------------------

    def _event(self, msg: str) -> None:
        self.result.events.append(msg)
        self.events.put(msg)

    def _run(self) -> None:
        old_switch = sys.getswitchinterval()
        # Other Python threads give the GIL back within 1 ms instead of 5 ms.
        sys.setswitchinterval(min(old_switch, 0.001))
        # A full garbage collection walks every object of the process (numba alone
        # brings hundreds of thousands) while holding the GIL: tens of ms. Freezing what
        # exists now keeps collections during the show to the objects made since.
        host_froze = gc.get_freeze_count() > 0  # the host app froze its own objects: leave them
        gc.freeze()
        res = self.result
        try:
            res.realtime = self.realtime and try_realtime()
            if self.bus is None:
                self._play_audio_only()
            else:
                self._play()
        except PortGone as exc:
            res.fault, res.port_gone = str(exc), True
        except BusError as exc:
            res.fault = str(exc)
            self._rest_safely()
        except Exception as exc:  # noqa: BLE001 - a fault must still rest the servos
            res.fault = f"unexpected fault on the sending thread: {type(exc).__name__}: {exc}"
            self._rest_safely()
        finally:
            try:
                self.transport.stop()
            except Exception:  # noqa: BLE001
                pass
            self._finish()
            if not host_froze:
                gc.unfreeze()
            sys.setswitchinterval(old_switch)
            self._phase = "done"
            self.done.set()

    def _play_audio_only(self) -> None:
        self._phase = "playing"
        self.transport.start(self._at)
        end = self.end
        samples: np.ndarray | None = getattr(self.transport, "samples", None)  # optional (see Source)
        if end is None and samples is not None:
            rate: int = getattr(self.transport, "samplerate")
            end = len(samples) / rate
        timer = self.timer
        while not self._stop.is_set():
            if end is not None and self.transport.position() >= end:
                break
            timer.sleep_until(timer.now() + 0.01, spin=0.0, stop=self._stop)
        self.result.stopped = self._stop.is_set()

    def _on_bus(self) -> tuple[ServoBus, BusFrames]:
        """The bus and its frames: the methods below run only when playing on a bus."""
        if self.bus is None or self.frames is None:
            raise RuntimeError("this Player plays audio alone (no bus)")
        return self.bus, self.frames

    def _play(self) -> None:
        (bus, fr), res, timer = self._on_bus(), self.result, self.timer
        period = 1.0 / fr.rate
        t = fr.t
        values = fr.values
        # The clock starts a preroll (≥ the lead) before ``at``: every frame from ``at`` on
        # is still ahead of its moment minus the lead.
        k = int(np.searchsorted(t, self._at - 1e-9))
        k_end = len(t) if self.end is None else int(np.searchsorted(t, self.end + 1e-9, side="right"))
        res.frames_total = max(0, k_end - k)  # what this run is due to send (--start/--end)
        if k >= k_end:
            return
        self._phase = "easing in"
        present = bus.present()
        if not self._ease(present, values[k].astype(float), period):
            self._finish_stop()
            return

        self._phase = "starting clock"
        tr = self.transport
        # A little silence first: the first frame is then due after the clock settled.
        tr.start(self._at, preroll=max(0.0, self.lead) + self.preroll)
        if not self._hold_until_clock(values[k], period, t[k]):
            self._finish_stop()
            return
        res.t_ref = tr.when(self._at) or 0.0
        lead = self.lead
        when = tr.when
        # The clock was already running (a remote joining its master mid-show): ease into
        # the frame that is due when the ease ends, instead of jumping to it.
        pos = tr.position(timer.now()) + lead
        if pos > t[k] + 2 * period:
            k = self._join(pos, k, k_end, period)
            if k < 0:
                self._finish_stop()
                return

        self._phase = "playing"
        late_after = 0.5 * period
        poll_every = max(1, round(fr.rate / self.monitor_hz)) if self.monitor_hz > 0 and bus.can_monitor else 0
        log = self._log
        stop = self._stop
        spin = self.spin
        epoch = getattr(tr, "epoch", 0)
        while k < k_end and not stop.is_set():
            now = timer.now()
            ep = getattr(tr, "epoch", 0)
            if ep != epoch:
                # The clock jumped (a seek, a remote catching up): find our frame again.
                epoch = ep
                pos = tr.position(now) + lead
                k_new = min(k_end - 1, max(0, int(np.searchsorted(t, pos + 1e-9, side="right")) - 1))
                if k_new != k:
                    res.jumps += 1
                    k = k_new
            due = when(t[k] - lead)
            if due is None:  # the clock stopped (the master stopped or was lost)
                res.clock_stopped = True
                break
            if now - due > period:
                # More than a period behind: jump to the newest frame that is due.
                pos = tr.position(now) + lead
                k_new = min(k_end - 1, int(np.searchsorted(t, pos + 1e-9, side="right")) - 1)
                if k_new > k:
                    res.skipped += k_new - k
                    k = k_new
                    due = when(t[k] - lead)
                    if due is None:
                        res.clock_stopped = True
                        break
            if not timer.sleep_until(due, spin=spin, stop=stop):
                break
            due = when(t[k] - lead)  # the clock may have been refined while we slept
            if due is None:
                res.clock_stopped = True
                break
            if timer.now() - due > period and k < k_end - 1:
                # Overslept (the thread was held up): skip from the top, no burst. The last
                # frame has nothing newer to skip to: it is sent late (else this loops forever).
                continue
            if due > timer.now() + 0.0005:
                timer.sleep_until(due, spin=spin, stop=stop)
            bus.send(values[k])
            sent = timer.now()
            if log.n == 0:
                res.sends_before_show = self._sends
            self._sends += 1
            log.add(k, due, sent)
            self._last_sent = values[k]
            self._last_offset = sent - due
            if sent - due > late_after:
                res.late += 1
            self._k = k
            k += 1
            if poll_every and k % poll_every == 0 and k < k_end:
                nxt = when(t[k] - lead)
                if nxt is not None and nxt - timer.now() > 0.004:
                    for msg in bus.poll(timer.now(), nxt - spin - 0.0005):
                        self._event(msg)
        res.stopped = stop.is_set()
        tr.stop()
        self._phase = "resting"
        self._rest(period)

    def _hold_until_clock(self, hold: np.ndarray, period: float, t_first: float) -> bool:
        """Hold the pose ``hold`` (feeding the Bus Watchdog) until the clock runs; ``False``
        if stopped first. Raises BusError when an audio device never starts."""
        timer, tr = self.timer, self.transport
        t_wait = None if self.clock_timeout is None else timer.now() + self.clock_timeout
        next_hold = 0.0
        while tr.when(t_first) is None:  # the first audio callback (or sync packet) sets the clock
            now = timer.now()
            if t_wait is not None and now > t_wait:
                raise BusError(f"the clock did not start (the audio device gave no callback in {self.clock_timeout:g} s)")
            if now >= next_hold:
                self._send(hold)
                next_hold = now + period
            if not timer.sleep_until(now + 0.0005, spin=0.0, stop=self._stop):
                return False
        return True

    def _join(self, pos: float, k: int, k_end: int, period: float) -> int:
        """Ease from the held pose into the frame due when the ease ends; returns that
        frame's index (``-1`` if stopped on the way)."""
        (_, fr), tr, res = self._on_bus(), self.transport, self.result
        start = self._last_sent.astype(float) if self._last_sent is not None else fr.values[k].astype(float)
        guess = min(k_end - 1, int(np.searchsorted(fr.t, pos + self.ease_min)))
        d = self._ease_duration(start, fr.values[guess].astype(float))
        k_j = min(k_end - 1, int(np.searchsorted(fr.t, pos + d + period)))
        due = tr.when(fr.t[k_j] - self.lead)
        if due is None:
            return k_j
        self._phase = "joining"
        if not self._ease(start, fr.values[k_j].astype(float), period, until=due):
            return -1
        res.joined_at = float(fr.t[k_j])
        res.frames_total = k_end - k_j
        return k_j

    def _send(self, values: np.ndarray) -> None:
        self._on_bus()[0].send(values)
        self._sends += 1
        self._last_sent = values

    def _ease_duration(self, a: np.ndarray, target: np.ndarray) -> float:
        """Seconds to go from ``a`` to ``target`` at half the speed limit (``ease_min``..10 s)."""
        dist = np.abs(target - a)
        with np.errstate(divide="ignore", invalid="ignore"):
            need = np.where(dist > 0, dist / (0.5 * self._on_bus()[1].speeds), 0.0)
        return float(np.clip(np.nan_to_num(need, nan=0.0, posinf=10.0).max(initial=0.0), self.ease_min, 10.0))

    def _ease(self, start: np.ndarray, target: np.ndarray, period: float, *, until: float | None = None) -> bool:
        """Move from ``start`` (``nan``: unknown, go straight) to ``target`` at half the speed
        limit (or by monotonic time ``until``), sending a frame every period; ``False`` if
        stopped on the way."""
        (_, fr), timer = self._on_bus(), self.timer
        a = np.where(np.isnan(start), target, start)
        t0 = timer.now()
        duration = self._ease_duration(a, target) if until is None else max(until - t0, period)
        steps = max(1, int(math.ceil(duration / period)))
        step = duration / steps
        integer = np.issubdtype(fr.values.dtype, np.integer)

        def stopped() -> bool:
            return self._abort.is_set() or (self._stop.is_set() and self._phase in ("easing in", "joining"))

        def send(i: int) -> None:
            v = a + (target - a) * _smoothstep(np.array(i / steps))
            self._send(np.rint(v).astype(np.int64) if integer else v)

        if until is not None:
            # Frames 1..steps-1 one step apart; the caller's own frame lands at ``until``.
            for i in range(1, steps):
                if not timer.sleep_until(t0 + i * step, spin=self.spin, stop=self._stop) or stopped():
                    return False
                send(i)
            return not stopped()
        for i in range(1, steps + 1):
            if stopped():
                return False
            send(i)
            if not timer.sleep_until(t0 + i * step, spin=self.spin):
                return False
        return True

    def _rest(self, period: float, *, force: bool = False) -> None:
        if not (self.rest_at_end or force):
            return
        bus, fr = self._on_bus()
        start = self._last_sent.astype(float) if self._last_sent is not None else bus.present()
        if self._abort.is_set():
            self._send(fr.rest)
        else:
            self._phase = "resting"
            if not self._ease(start, fr.rest.astype(float), period):
                self._send(fr.rest)
        self.result.rested = True

    def _finish_stop(self) -> None:
        """Stopped before the show began: still go to rest."""
        self.result.stopped = True
        self._rest(1.0 / self._on_bus()[1].rate)

    def _rest_safely(self) -> None:
        if self.bus is None or self.frames is None:
            return
        try:
            self._abort.clear()
            self._stop.set()
            self._rest(1.0 / self.frames.rate, force=True)
        except Exception:  # noqa: BLE001 - nothing more can be done for the servos here
            pass

    def _finish(self) -> None:
        res = self.result
        res.log = self._log
        if self.bus is not None:
            res.errors = self.bus.errors
        if self.frames is None:
            return
        frame, due, sent = self._log.view()
        res.frames_sent = len(frame)
        res.jitter_ms = summary_ms(interval_errors(sent, frame, 1.0 / self.frames.rate))
        off = sent - due
        o = summary_ms(off)
        if len(off):
            o["max"] = float(off[np.argmax(np.abs(off))]) * 1e3  # signed, largest magnitude
        res.offset_ms = o
