"""``animatronic servos calibrate``: a guided screen that finds each string's taut point,
pull direction and max pull on the real servo, one string after another.

Per string: the servo holds where it is with torque on; the arrow keys jog it (fine and
coarse, ``g`` types a position); ``t`` marks where the string is just taut (zero pull),
``m`` how far it may pull (the direction is the way from taut to max); ``s`` sweeps taut
→ max → taut at a slow speed to confirm; ``enter`` keeps the values, ``esc`` leaves the
string as it was. A missing servo is skipped with a message. At the end a summary asks
before anything is written.

All bus work runs on one thread of its own (a single-worker executor), in order; the
UI thread never waits for the bus. Ctrl-C (also ctrl+q, SIGINT, SIGTERM) ends the flow at
once: the servo being calibrated goes back to rest, torque is left as configured, and
the result says "abort" so nothing is written. A port that vanishes ends it with
"fault", the show unchanged as well.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.driver import Driver
from textual.message import Message
from textual.notifications import SeverityLevel
from textual.widgets import Footer, Header, Input, Static

from animatronic.calibrate.session import ServoLost, ServoMissing, StringSession, SweepResult
from animatronic.calibrate.showfile import calibrated_channel
from animatronic.playback.clock import MONOTONIC, Timer
from animatronic.rig import Rig
from animatronic.servo.bus import BusError, PortGone
from animatronic.servo.monitor import ServoStatus
from animatronic.show.model import Channel
from animatronic.tui.calibrate_view import Status, StringOutcome, SummaryScreen, gauge, load_bar, steps_text
from animatronic.tui.terminal import sturdy_driver

__all__ = ["CalibrateApp", "CalibrationResult", "StringOutcome"]

Action = Literal["write", "quit", "abort", "fault"]
#: Phases in which the servo is held and may be jogged.
_HOLDING = ("taut", "max", "ready", "swept")
#: Smallest distance (ticks) between the taut and max-pull marks.
MIN_SPAN = 8
#: Ticks between goal and present, with the horn still for this long (s), that mean a stall.
_STALL_TICKS, _STALL_S = 16, 0.3


@dataclass
class CalibrationResult:
    """What the flow ended with: ``action`` and one outcome per string visited."""

    action: Action
    outcomes: list[StringOutcome] = field(default_factory=list)
    message: str = ""

    @property
    def channels(self) -> dict[str, Channel]:
        """The new channels of the calibrated strings."""
        return {o.string: o.channel for o in self.outcomes if o.status == "calibrated" and o.channel is not None}


def _b(keys: str, action: str, desc: str, *, show: bool = True, key_display: str | None = None, priority: bool = False) -> Binding:
    return Binding(keys, action, desc, show=show, key_display=key_display, priority=priority)


class CalibrateApp(App[CalibrationResult]):
    """The calibrate screen.

    Parameters
    ----------
    rig : Rig
    bus : DynamixelBus
        Open, not configured for a show.
    strings : sequence of str
        The strings to calibrate, in order.
    channels : dict of str to Channel
        Each string's channel as the show has it now.
    show_name : str
        For titles.
    leg_s : float
        Seconds per leg of the confirming sweep.
    fine, coarse : int
        Jog steps in ticks.
    torque_off_at_end : bool
        Leave each servo's torque off once it is back at rest.
    poll_hz : float
        How often the screen reads the servo while it holds.
    timer : Timer
        The bus's clock: the sessions' deadlines, the stall's duration and the time between
        polls (each poll first waits on it until it is due). Default ``time.monotonic``;
        the bus's :class:`~animatronic.servo.sim.loopback.VirtualClock` on a loopback bus,
        where every poll is then ``1 / poll_hz`` of bus time, however late it runs.
    """

    TITLE = "animatronic calibrate"
    AUTO_FOCUS = None  # the keys jog the servo; only the go-to box takes focus, when asked
    CSS = """
    #where { height: auto; padding: 0 1; background: $primary-background; color: $text; }
    #steps { height: auto; padding: 1 1 0 1; }
    #live { height: auto; padding: 1 1; }
    #message { height: auto; min-height: 1; padding: 0 1; color: $warning; }
    #goto { display: none; width: 40; margin: 0 1; }
    #goto.shown { display: block; }
    """
    BINDINGS = [
        _b("left", "jog(-1, 0)", "fine", key_display="←/→"),
        _b("right", "jog(1, 0)", "fine +", show=False),
        _b("down,shift+left", "jog(-1, 1)", "coarse", key_display="↑/↓"),
        _b("up,shift+right", "jog(1, 1)", "coarse +", show=False),
        _b("g", "goto", "go to"),
        _b("t", "mark_taut", "taut"),
        _b("m", "mark_max", "max pull"),
        _b("s", "sweep", "sweep"),
        _b("r", "redo", "redo", show=False),
        _b("enter", "accept", "keep"),
        _b("escape", "leave", "leave as it was", key_display="esc"),
        _b("ctrl+c,ctrl+q", "abort", "abort", priority=True, key_display="^c"),
    ]

    def get_driver_class(self) -> type[Driver]:
        # Survives the terminal hanging up (animatronic.tui.terminal).
        return sturdy_driver(super().get_driver_class())

    def __init__(
        self, rig: Rig, bus: Any, strings: Sequence[str], channels: dict[str, Channel], *, show_name: str = "the show",
        leg_s: float = 1.5, fine: int = 4, coarse: int = 64, torque_off_at_end: bool = False, poll_hz: float = 10.0,
        timer: Timer = MONOTONIC,
    ) -> None:
        super().__init__()
        self.rig = rig
        self.bus = bus
        self.strings = list(strings)
        self.channels = dict(channels)
        self.show_name = show_name
        self.leg_s = leg_s
        self.fine, self.coarse = fine, coarse
        self.torque_off_at_end = torque_off_at_end
        self.poll_hz = poll_hz
        self.timer = timer
        self._poll_due = timer.now()
        self.outcomes: list[StringOutcome] = []
        self.index = -1
        self.phase = "starting"
        self.session: StringSession | None = None
        self.last: ServoStatus | None = None
        self.zero: int | None = None
        self.max_pull: int | None = None
        self.sweep_result: SweepResult | None = None
        self.message = ""
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="calibrate-bus")
        self._inflight = 0
        self._cancel = threading.Event()
        self._recovering = False
        self._stall: tuple[float, int] | None = None

    # -- layout ---------------------------------------------------------------------------

    def notify(self, message: str, *, title: str = "", severity: SeverityLevel = "information",
               timeout: float | None = None, markup: bool = True) -> None:
        """Show a toast; never as markup: messages carry names from the user's files (a track
        called ``[/]`` raised MarkupError) and error texts."""
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=False)

    def compose(self) -> ComposeResult:
        yield Header(show_clock=False, icon="◆")
        yield Static("", id="where")
        yield Static("", id="steps")
        yield Static("", id="live")
        yield Static("", id="message")
        yield Input(placeholder="go to position (ticks), or +N / -N", id="goto")
        yield Footer()

    def on_mount(self) -> None:
        self.sub_title = f"{self.show_name} on {self.bus.describe()}"
        self.set_interval(1.0 / self.poll_hz, self._poll)
        self._start(0)

    @property
    def channel(self) -> Channel:
        return self.channels[self.strings[self.index]]

    # -- the bus thread --------------------------------------------------------------------

    class BusDone(Message):
        """A bus task ended (posted from the bus thread; ``post_message`` is thread-safe)."""

        def __init__(self, run: Callable[[], None]) -> None:
            super().__init__()
            self.run = run

    def _bus(self, fn: Callable[[], Any], then: Callable[[Any], None] | None = None,
             on_error: Callable[[BaseException], None] | None = None) -> None:
        """Run ``fn`` on the bus thread; ``then(result)`` or ``on_error(exc)`` on the UI thread."""
        self._inflight += 1
        fut = self._pool.submit(fn)
        fut.add_done_callback(lambda f: self.post_message(self.BusDone(lambda: self._done(f, then, on_error))))

    def on_calibrate_app_bus_done(self, message: "CalibrateApp.BusDone") -> None:
        message.run()

    def _done(self, f: Future[Any], then: Callable[[Any], None] | None, on_error: Callable[[BaseException], None] | None) -> None:
        self._inflight -= 1
        exc = f.exception()
        if exc is None:
            if then is not None:
                then(f.result())
            return
        if isinstance(exc, PortGone):
            self._end("fault", f"{exc}; the show was not changed")
        elif on_error is not None:
            on_error(exc)
        elif isinstance(exc, ServoLost):
            self._lost(exc)
        elif isinstance(exc, BusError):
            self._say(str(exc))
        else:  # a bug: still try to leave the servo at rest before ending
            self._end_after_rest("fault", f"{type(exc).__name__}: {exc}; the show was not changed")

    def _from_thread(self, fn: Callable[..., None], *args: Any) -> None:
        self.post_message(self.BusDone(lambda: fn(*args)))

    def request_abort(self) -> None:
        """Thread- and signal-safe: end the flow as Ctrl-C does."""
        self._from_thread(self.action_abort)

    # -- one string after another -----------------------------------------------------------

    def _start(self, index: int) -> None:
        self.index = index
        if index >= len(self.strings):
            self._summary()
            return
        ch = self.channel
        self.session = StringSession(self.bus, ch, torque_off_at_end=self.torque_off_at_end, timer=self.timer)
        self.phase = "starting"
        self.zero = self.max_pull = None
        self.sweep_result = None
        self.last = None
        self._stall = None
        self._recovering = False
        self._cancel = threading.Event()
        self._draw()
        self._bus(self.session.begin, self._began, self._begin_failed)

    def _began(self, st: ServoStatus) -> None:
        if self.phase != "starting":
            return
        self.phase = "taut"
        self.message = ""
        self._status(st)

    def _begin_failed(self, exc: BaseException) -> None:
        if self.phase != "starting":
            return
        ch = self.channel
        if isinstance(exc, (ServoMissing, ServoLost)):
            note = f"{exc}; skipped"
            self.outcomes.append(StringOutcome(ch.string, ch.id, "skipped", str(exc)))
        elif isinstance(exc, BusError):
            note = f"servo {ch.id}: {exc}; skipped"
            self.outcomes.append(StringOutcome(ch.string, ch.id, "skipped", str(exc)))
            # It may have been half set up: put it back as it was.
            session = self.session
            if session is not None:
                self._bus(lambda: session.finish(None), lambda _: None, lambda _e: None)
        else:
            self._end("fault", f"{type(exc).__name__}: {exc}; the show was not changed")
            return
        self.notify(f"string {ch.string}: {note}", severity="warning", timeout=6)
        self.message = f"string {ch.string}: {note}"
        self._start(self.index + 1)

    def _lost(self, exc: BaseException) -> None:
        if self.phase in ("summary", "closing"):
            return
        ch = self.channel
        self._cancel.set()
        self.outcomes.append(StringOutcome(ch.string, ch.id, "lost", str(exc)))
        self.notify(f"string {ch.string}: {exc}; left as it was", severity="error", timeout=6)
        self.message = f"string {ch.string}: {exc}; left as it was"
        self._start(self.index + 1)

    def _finish(self, status: Status, new: Channel | None) -> None:
        """Rest the servo (new zero, or where it was found) and go to the next string."""
        ch = self.channel
        self._cancel.set()
        self.phase = "finishing"
        self._draw()
        note = "" if status == "calibrated" else "esc"

        def finished(msg: str) -> None:
            if self.phase != "finishing":
                return
            self.outcomes.append(StringOutcome(ch.string, ch.id, status, note, new))
            self.message = f"string {ch.string}: {'calibrated' if new else 'left as it was'}; {msg}"
            self._start(self.index + 1)

        session = self.session
        assert session is not None
        self._bus(lambda: session.finish(new), finished)

    def _summary(self) -> None:
        self.phase = "summary"
        self.session = None
        self._draw()

        def chosen(what: str | None) -> None:
            if self.phase == "summary":
                self._end("write" if what == "write" else "quit")

        self.push_screen(SummaryScreen(self.show_name, self.outcomes, {o.string: self.channels[o.string] for o in self.outcomes}), chosen)

    def _end(self, action: Action, message: str = "") -> None:
        if self.phase == "done":
            return
        self.phase = "done"
        self._cancel.set()
        self.exit(CalibrationResult(action, list(self.outcomes), message))

    def _end_after_rest(self, action: Action, message: str) -> None:
        """Put the servo being calibrated back to rest (as it was), then end."""
        if self.phase in ("closing", "done"):
            return
        # While starting, the finish queues behind begin() and undoes what it did.
        session = self.session if self.phase != "summary" else None
        self._cancel.set()
        self.phase = "closing"
        self._draw()
        if session is None:
            self._end(action, message)
            return
        self._bus(lambda: session.finish(None), lambda _m: self._end(action, message),
                  lambda e: self._end(action, f"{message}; servo {session.id} could not be sent to rest ({e})".lstrip("; ")))

    def on_unmount(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    # -- readings ---------------------------------------------------------------------------

    def _poll(self) -> None:
        if self.phase in _HOLDING and self._inflight == 0 and self.session is not None:
            session, timer, due = self.session, self.timer, self._poll_due
            # Real time has passed already (the interval); a virtual bus's time moves here.
            self._poll_due = max(due, timer.now()) + 1.0 / self.poll_hz

            def poll() -> ServoStatus:
                timer.sleep_until(due, spin=0.0)
                return session.status()

            self._bus(poll, self._status)

    def _status(self, st: ServoStatus) -> None:
        if not st.answered or st.present is None or st.goal is None:  # (an answered status has every value)
            return
        self.last = st
        if self.phase not in _HOLDING and self.phase != "sweeping":
            self._draw()
            return
        if st.hardware_error and not self._recovering and self.phase in _HOLDING and self.session is not None:
            self._recovering = True
            self._say(f"the servo shut down ({st.error_text()}) at {st.present}: it was pushed past where the figure binds. "
                      f"Rebooting it; it holds where it stands. Back off before marking.")

            def recovered(s: ServoStatus) -> None:
                self._recovering = False
                self._status(s)

            self._bus(self.session.recover, recovered)
        now = self.timer.now()
        if self._stall is None or self._stall[1] != st.present:
            self._stall = (now, st.present)  # when the horn last moved
        stalled = (self.phase in _HOLDING and st.torque and abs(st.goal - st.present) > _STALL_TICKS
                   and now - self._stall[0] >= _STALL_S)
        if stalled:
            self._say(f"stalled at {st.present} short of the goal {st.goal}: the figure binds here. Back off (← or ↓); "
                      f"mark max pull before this point.")
        elif self.message.startswith("stalled"):
            self.message = ""
        self._draw()

    def _say(self, text: str) -> None:
        self.message = text
        self._draw()

    # -- drawing ----------------------------------------------------------------------------

    def _draw(self) -> None:
        try:
            where, steps, live, msg = (self.query_one(f"#{n}", Static) for n in ("where", "steps", "live", "message"))
        except Exception:  # noqa: BLE001 - not composed yet, or a dialog is on top
            return
        msg.update(Text(self.message))
        if self.index >= len(self.strings) or self.index < 0:
            where.update(Text(f"{len(self.outcomes)} string(s) done"))
            steps.update("")
            live.update("")
            return
        ch = self.channel
        spec = self.rig.strings.get(ch.string)
        desc = spec.description if spec is not None and spec.description else ""
        w = Text()
        w.append(f"string {ch.string}", style="bold")
        if desc:
            w.append(f" · {desc}")
        model = self.last.model_name if self.last is not None else ""
        w.append(f" · servo {ch.id}{' (' + model + ')' if model else ''} · {self.index + 1} of {len(self.strings)}")
        w.append(f"\nin the show now: zero {ch.zero:g}, direction {ch.direction:+d}, limits {ch.min:g}..{ch.max:g}", style="dim")
        where.update(w)
        if self.phase == "starting":
            steps.update(Text(f" finding servo {ch.id} …", style="dim"))
            live.update("")
            return
        swept = self.sweep_result.message if self.sweep_result is not None and self.sweep_result.ok else None
        travel = spec.travel_mm if spec is not None else 0.0
        steps.update(steps_text(self.phase, self.zero, self.max_pull, swept, ch, travel))
        st = self.last
        if st is None:
            live.update("")
            return
        t = Text()
        t.append(f" present {st.present:>5}   goal {st.goal:>5}   ")
        t.append("moving " if st.moving else "       ", style="cyan")
        t.append("torque on " if st.torque else "torque OFF", style="" if st.torque else "bold red")
        t.append("   ")
        t.append_text(load_bar(st, self.session.current_limit if self.session else 0))
        if self.zero is not None and st.present is not None:
            pull = st.present - self.zero
            t.append(f"\n from taut: {pull:+d} ticks = {abs(pull) / ch.ticks_per_mm_eff():.2f} mm")
        if self.phase in ("sweeping", "finishing", "closing"):
            t.append(f"   {self.phase} …", style="bold cyan")
        t.append("\n ")
        t.append_text(gauge(64, st.present, st.goal, self.zero, self.max_pull))
        live.update(t)

    # -- actions ----------------------------------------------------------------------------

    def action_jog(self, sign: int, coarse: int) -> None:
        if self.phase not in _HOLDING or self.session is None or self._recovering:
            return
        step = sign * (self.coarse if coarse else self.fine)
        session = self.session
        self._bus(lambda: session.jog(step), lambda _g: self._poll_now())

    def _poll_now(self) -> None:
        if self.phase in _HOLDING and self.session is not None:
            self._bus(self.session.status, self._status)

    def action_goto(self) -> None:
        if self.phase not in _HOLDING:
            return
        box = self.query_one("#goto", Input)
        box.add_class("shown")
        box.value = ""
        box.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        box = event.input
        text = event.value.strip()
        box.remove_class("shown")
        self.set_focus(None)
        if self.phase not in _HOLDING or self.session is None or not text:
            return
        try:
            value = int(text)
        except ValueError:
            self._say(f"not a position: {text!r} (ticks 0..4095, or +N / -N to move by N)")
            return
        session = self.session
        if text[0] in "+-":
            self._bus(lambda: session.jog(value), lambda _g: self._poll_now())
        elif not 0 <= value <= 4095:
            self._say(f"position {value} is outside 0..4095")
        else:
            self._bus(lambda: session.goto(value), lambda _g: self._poll_now())

    def action_mark_taut(self) -> None:
        if self.phase not in _HOLDING or self.last is None:
            return
        self.zero = self.last.present
        self.max_pull = None
        self.sweep_result = None
        self.phase = "max"
        self._say(f"taut marked at {self.zero}; now jog the way that pulls the string")

    def action_mark_max(self) -> None:
        if self.phase not in ("max", "ready", "swept") or self.last is None or self.zero is None:
            return
        p = self.last.present
        if p is None:  # (never: only answered statuses are kept)
            return
        if abs(p - self.zero) < MIN_SPAN:
            self._say(f"max pull has to be at least {MIN_SPAN} ticks from taut ({self.zero}); jog further first")
            return
        self.max_pull = p
        self.sweep_result = None
        self.phase = "ready"
        self._say(f"max pull marked at {p} (direction {1 if p > self.zero else -1:+d}); press s to sweep")

    def action_redo(self) -> None:
        if self.phase in _HOLDING:
            self.zero = self.max_pull = None
            self.sweep_result = None
            self.phase = "taut"
            self._say("marks cleared")

    def action_sweep(self) -> None:
        if self.phase not in ("ready", "swept") or self.session is None or self.zero is None or self.max_pull is None:
            return
        self.phase = "sweeping"
        self.sweep_result = None
        self._cancel = cancel = threading.Event()
        session, zero, max_pull = self.session, self.zero, self.max_pull
        self._say(f"sweeping {zero} → {max_pull} → {zero} …")

        def run() -> SweepResult:
            return session.sweep(zero, max_pull, leg_s=self.leg_s, on_status=lambda s: self._from_thread(self._status, s), cancel=cancel)

        self._bus(run, self._swept)

    def _swept(self, result: SweepResult) -> None:
        if self.phase != "sweeping":
            return
        self.sweep_result = result
        self.phase = "swept" if result.ok else "ready"
        self._say(result.message + (f"; enter keeps the values for string {self.channel.string}" if result.ok else ""))

    def action_accept(self) -> None:
        if self.phase != "swept" or self.sweep_result is None or not self.sweep_result.ok:
            if self.phase in _HOLDING:
                self._say("mark taut (t) and max pull (m), and sweep (s), before keeping the values")
            return
        assert self.zero is not None and self.max_pull is not None
        self._finish("calibrated", calibrated_channel(self.channel, self.zero, self.max_pull))

    def action_leave(self) -> None:
        box = self.query_one("#goto", Input)
        if box.has_class("shown"):
            box.remove_class("shown")
            self.set_focus(None)
            return
        if self.phase in _HOLDING or self.phase == "sweeping":
            self._finish("left", None)

    def action_abort(self) -> None:
        self._end_after_rest("abort", "calibration interrupted; the show was not changed")
