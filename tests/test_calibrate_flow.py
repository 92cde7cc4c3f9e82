"""The whole calibrate flow, driven by keys (App.run_test + Pilot) on the virtual bus with
strings on its servos: marks land in the show's channels and nowhere else, render
respects them, Esc / Ctrl-C / faults leave the show unchanged and the servos at rest.

The flows run on the in-process virtual bus (``SimBus(loopback=True)``) and its clock: the
session's sweeps and deadlines, the screen's polls (each one ``1 / poll_hz`` of bus time)
and the stall's duration are bus time, so what the servos do and what the screen says are
the same on a loaded machine; only the waits for the screen (:func:`until`) are wall-clock,
with generous timeouts. Two stay ``realtime``, end to end on the pseudo-terminal: the whole
flow, and a port that vanishes (a pty that closes)."""

from __future__ import annotations

import asyncio
import csv
import functools
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from animatronic.cli import main
from animatronic.commands.servos import finish_calibration
from animatronic.render import channels_for
from animatronic.servo.monitor import ServoStatus
from animatronic.servo.sim import SimString
from animatronic.servo.simbus import SimBus
from animatronic.show.file import loads_show
from animatronic.tui.calibrate import _STALL_S, CalibrateApp

SIZE = (110, 30)

SHOW = """\
format = "animatronic-show/1"
title = "calibrate me"   # keep this comment
rig = "head"
rate = 100
duration = 2.0

[bus]
port = "sim"

# the chin: guessed before the robot was built
[channels.e]
id = 5
zero = 2048   # a guess
direction = 1
spool_radius_mm = 10.0
min = 1984
max = 2300

[channels.c]
id = 3
zero = 2000
spool_radius_mm = 10.0
min = 1900
max = 2100

[[tracks]]
name = "jaw"
control = "jaw"
keys = [
  [0.0, 0.0, "linear"],   # closed
  [1.0, 1.0, "linear"],
  [2.0, 0.0, "linear"],
]

[[tracks]]
name = "tilt"
control = "tilt"
keys = [[0.0, 0.0, "linear"], [1.0, -1.0, "linear"], [2.0, 0.0, "linear"]]
"""

#: Servo 3 (string c) pulls toward smaller positions, servo 5 (string e) toward larger.
STRINGS = {3: SimString(taut=1900, bind=1500), 5: SimString(taut=2148, bind=2400)}


def aio(fn):
    @functools.wraps(fn)
    def run(*args, **kwargs):
        return asyncio.run(fn(*args, **kwargs))

    return run


async def until(pilot, cond, timeout: float = 8.0, what: str = "") -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            app = pilot.app
            raise AssertionError(f"timed out waiting for {what}: phase {app.phase}, last {app.last}, message {app.message!r}")
        await pilot.pause(0.02)


async def at(pilot, tick: int) -> None:
    await until(pilot, lambda: pilot.app.last is not None and pilot.app.last.present == tick and pilot.app._inflight == 0, what=f"present {tick}")


@dataclass(frozen=True)
class Said:
    t: float  # bus time
    text: str
    status: ServoStatus | None  # the reading it was about (the screen's last)


def transcript(app: CalibrateApp, clock) -> list[Said]:
    """Every message the screen shows through ``_say``, in order: what it said, not only
    what it says now (a message can give way to the next before a loaded machine looks)."""
    said: list[Said] = []
    say = app._say

    def recording(text: str) -> None:
        said.append(Said(clock.now(), text, app.last))
        say(text)

    app._say = recording
    return said


async def first_said(pilot, said: list[Said], text: str, what: str) -> Said:
    await until(pilot, lambda: any(text in s.text for s in said), what=what)
    return next(s for s in said if text in s.text)


@pytest.fixture
def show_path(tmp_path: Path) -> Path:
    p = tmp_path / "robot.show"
    p.write_text(SHOW, encoding="utf-8")
    return p


def open_flow(show_path: Path, strings: list[str], *, servos: dict[int, int], figure=STRINGS, loopback: bool = True, **kw):
    """The screen on a virtual bus: in this process on the bus's clock (``loopback``), or on a
    pseudo-terminal and the wall clock."""
    text = show_path.read_text(encoding="utf-8")
    show, rig = loads_show(text, file=show_path)
    chans = {c.string: c for c in channels_for(show, rig)}
    bus = SimBus(servos, strings={i: s for i, s in figure.items() if i in servos}, loopback=loopback)
    bus.open()
    kw.setdefault("leg_s", 0.15)
    if loopback:
        kw["timer"] = bus.clock
    app = CalibrateApp(rig, bus, strings, chans, show_name=show_path.name, **kw)
    return show, text, bus, app


async def calibrate_c(pilot) -> None:
    """Taut at 1900, max pull at 1644 (toward smaller positions), sweep, keep."""
    await until(pilot, lambda: pilot.app.phase == "taut", what="servo 3 ready")
    await pilot.press("down", *["left"] * 9)  # -64 - 9×4
    await at(pilot, 1900)
    await pilot.press("t", *["down"] * 4)
    await at(pilot, 1644)
    await pilot.press("m", "s")
    await until(pilot, lambda: pilot.app.phase == "swept", what="sweep of c")
    await pilot.press("enter")


def render_ticks(show_path: Path, tmp_path: Path) -> dict[str, list[int]]:
    out = tmp_path / "ticks.csv"
    assert main(["render", str(show_path), "--units", "ticks", "-o", str(out), "-q"]) == 0
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    return {k: [int(float(r[k])) for r in rows] for k in rows[0] if k != "time_s"}


@pytest.mark.parametrize("loopback", [pytest.param(True, id="loopback"), pytest.param(False, id="pty", marks=pytest.mark.realtime)])
@aio
async def test_whole_flow_writes_the_marks_and_nothing_else(show_path, tmp_path, capsys, loopback):
    show, text, bus, app = open_flow(show_path, ["c", "d", "e"], servos={3: 2000, 5: 2048}, loopback=loopback)  # no servo 4 (string d)
    try:
        async with app.run_test(size=SIZE) as pilot:
            await calibrate_c(pilot)
            # d's servo is missing: skipped with a message, on to e.
            await until(pilot, lambda: app.index == 2 and app.phase == "taut", what="string e")
            assert any("string d: servo 4 did not answer" in str(n.message) for n in app._notifications)
            await pilot.press("up", *["right"] * 9)
            await at(pilot, 2148)
            await pilot.press("t", "up", "up", "up", *["right"] * 5)
            await at(pilot, 2360)
            await pilot.press("m", "s")
            await until(pilot, lambda: app.phase == "swept", what="sweep of e")
            assert app.sweep_result.reached == 2360 and app.sweep_result.back == 2148
            await pilot.press("enter")
            await until(pilot, lambda: app.phase == "summary", what="summary")
            await pilot.pause(0.1)
            await pilot.press("enter")
        result = app.return_value
        vb = bus.virtual
        # Each servo at rest at its new zero, torque on, its new limits in EEPROM.
        assert [vb.get(3, k) for k in ("present_position", "torque_enable", "min_position_limit", "max_position_limit")] == [1900, 1, 1644, 1964]
        assert [vb.get(5, k) for k in ("present_position", "torque_enable", "min_position_limit", "max_position_limit")] == [2148, 1, 2084, 2360]
    finally:
        bus.close()
    assert [(o.string, o.status) for o in result.outcomes] == [("c", "calibrated"), ("d", "skipped"), ("e", "calibrated")]
    assert finish_calibration(show, text, result) == 0
    assert "wrote 2 calibrated channels (c, e)" in capsys.readouterr().err

    expected = (
        SHOW.replace("zero = 2048   # a guess", "zero = 2148   # a guess")
        .replace("min = 1984\nmax = 2300", "min = 2084\nmax = 2360")
        .replace("zero = 2000\nspool_radius_mm = 10.0\nmin = 1900\nmax = 2100\n",
                 "zero = 1900\nspool_radius_mm = 10.0\nmin = 1644\nmax = 1964\ndirection = -1\n")
    )
    assert show_path.read_text(encoding="utf-8") == expected  # every other byte as it was

    ticks = render_ticks(show_path, tmp_path)
    tpm = 4096 / (2 * 3.141592653589793 * 10.0)
    assert ticks["e"][0] == 2148 and ticks["e"][100] == 2148 + round(3.0 * tpm)  # jaw = 1: 3 mm of pull
    assert ticks["c"][0] == 1900 and min(ticks["c"]) == 1644  # tilt -1 asks 5 mm: clamped at the marked max
    assert all(1644 <= v <= 1964 for v in ticks["c"]) and all(2084 <= v <= 2360 for v in ticks["e"])
    assert "channel c (id 3)" in capsys.readouterr().err  # the clamp is reported


@aio
async def test_esc_leaves_the_string_as_it_was(show_path, capsys):
    show, text, bus, app = open_flow(show_path, ["e"], servos={5: 2048}, torque_off_at_end=True)
    try:
        bus.virtual.set(5, "min_position_limit", 1984)
        bus.virtual.set(5, "max_position_limit", 2300)
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: app.phase == "taut")
            assert bus.virtual.get(5, "max_position_limit") == 4095  # opened for jogging
            await pilot.press("up", "up", "up", "up", "up")  # beyond the old max 2300
            await at(pilot, 2368)
            await pilot.press("t", "escape")
            await until(pilot, lambda: app.phase == "summary")
            await pilot.pause(0.1)
            await pilot.press("enter")
        vb = bus.virtual
        assert [vb.get(5, k) for k in ("present_position", "torque_enable", "min_position_limit", "max_position_limit")] == [2048, 0, 1984, 2300]
    finally:
        bus.close()
    result = app.return_value
    assert [(o.string, o.status) for o in result.outcomes] == [("e", "left")]
    assert finish_calibration(show, text, result) == 0
    assert show_path.read_text(encoding="utf-8") == SHOW
    assert "robot.show was not changed" in capsys.readouterr().err


@aio
async def test_ctrl_c_leaves_the_show_unchanged_and_the_servo_at_rest(show_path, capsys):
    show, text, bus, app = open_flow(show_path, ["c", "e"], servos={3: 2000, 5: 2048})
    try:
        bus.virtual.set(3, "min_position_limit", 1900)
        bus.virtual.set(3, "max_position_limit", 2100)
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: app.phase == "taut")
            await pilot.press("down", "down", "down")
            await at(pilot, 1808)
            await pilot.press("t", "ctrl+c")
            await until(pilot, lambda: app.return_value is not None, what="exit")
        vb = bus.virtual
        assert [vb.get(3, k) for k in ("present_position", "torque_enable", "min_position_limit", "max_position_limit")] == [2000, 1, 1900, 2100]
        assert vb.get(5, "torque_enable") == 0  # never touched
    finally:
        bus.close()
    assert app.return_value.action == "abort"
    assert finish_calibration(show, text, app.return_value) == 130
    assert show_path.read_text(encoding="utf-8") == SHOW
    assert "the show was not changed" in capsys.readouterr().err


@aio
async def test_a_stall_past_the_bind_is_reported_and_an_overload_recovered(show_path):
    # The screen calls a stall when two polls (10 Hz) _STALL_S apart find the horn where it
    # was; the servo holds out 0.6 s longer. On the bus's clock the polls are 0.1 s of bus
    # time each however late the machine runs them, so the stall is said before the overload
    # (about 0.4 s of bus time after the horn stops, 4-6 polls ahead of it). app.message is
    # only what the screen says now, and the polls go on (10 Hz, wall clock) while the test
    # is held up: pilot.press alone took 0.6 s idle and 2-66 s beside three copies of the
    # suite, and the overload had replaced the stall message before it was looked at (2 of 4
    # runs). So the test reads what was said, in order, on the bus's clock.
    figure = {5: SimString(taut=2148, bind=2250, overload_s=_STALL_S + 0.6)}
    show, text, bus, app = open_flow(show_path, ["e"], servos={5: 2048}, figure=figure)
    said = transcript(app, bus.clock)
    limit = bus.virtual.get(5, "current_limit")
    try:
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: app.phase == "taut")
            await pilot.press("up", "up", "up", "up")  # goal 2304: past the bind at 2250
            stall = await first_said(pilot, said, "stalled at 2250", what="stall message")
            overload = await first_said(pilot, said, "shut down (overload) at 2250", what="overload message")
            await until(pilot, lambda: app.last.torque and not app.last.hardware_error and app.last.goal == 2250, what="recovery")
            threading.Thread(target=app.request_abort).start()  # as SIGTERM does
            await until(pilot, lambda: app.return_value is not None, what="exit")
        assert bus.virtual.get(5, "present_position") == 2048 and bus.virtual.get(5, "hardware_error_status") == 0
    finally:
        bus.close()
    assert app.return_value.action == "abort"
    assert said.index(stall) < said.index(overload) and stall.t < overload.t, said
    assert stall.status.present == 2250 and stall.status.current == limit and stall.status.torque, stall
    assert overload.status.hardware_error and not overload.status.torque, overload


@pytest.mark.realtime
@aio
async def test_a_port_that_vanishes_is_a_fault_and_the_show_stays(show_path, capsys):
    show, text, bus, app = open_flow(show_path, ["e"], servos={5: 2048}, loopback=False)
    try:
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: app.phase == "taut")
            await pilot.press("t")
            bus.virtual.close()
            await pilot.press("up")
            await until(pilot, lambda: app.return_value is not None, what="exit")
    finally:
        bus.close()
    assert app.return_value.action == "fault" and "went away" in app.return_value.message
    assert finish_calibration(show, text, app.return_value) == 1
    assert show_path.read_text(encoding="utf-8") == SHOW


# -- the session alone, on the bus's clock (no screen) ------------------------------------------


def session_on(servo: int, at: int, string: SimString, channel: str = "e"):
    """A StringSession for ``channel`` on a loopback bus whose servo ``servo`` starts at ``at``."""
    from animatronic.calibrate.session import StringSession

    show, rig = loads_show(SHOW)
    chan = {c.string: c for c in channels_for(show, rig)}[channel]
    bus = SimBus({servo: at}, strings={servo: string}, loopback=True)
    bus.open()
    return bus, StringSession(bus, chan, timer=bus.clock)


def test_a_sweep_reaches_both_ends_in_bus_time():
    bus, session = session_on(5, 2048, SimString(taut=2148, bind=2400))
    try:
        assert session.begin().present == 2048
        t0 = bus.clock.now()
        seen: list[int] = []
        result = session.sweep(2148, 2360, leg_s=0.5, on_status=lambda st: seen.append(st.present))
        took = bus.clock.now() - t0
    finally:
        bus.close()
    assert result.ok and (result.reached, result.back) == (2360, 2148), result
    # Jog to 2148 (100 ticks at 1400 ticks/s), two legs of 0.5 s at the sweep's speed,
    # a settle at each end: what the servo model takes, in bus time, not the machine's.
    assert 1.0 <= took <= 1.0 + 3 * 0.3 + 0.2, took
    assert max(seen) == 2360 and seen[-1] == 2148


def test_a_sweep_into_the_bind_stalls_at_the_deadline_of_bus_time():
    bus, session = session_on(5, 2148, SimString(taut=2148, bind=2250, overload_s=60.0))
    try:
        session.begin()
        t0 = bus.clock.now()
        result = session.sweep(2148, 2360, leg_s=0.5)
        took = bus.clock.now() - t0
    finally:
        bus.close()
    assert not result.ok and result.reached == 2250
    assert result.message == "the servo stalled at 2250 short of its goal 2360: the figure binds there; mark max pull before it"
    assert 2 * 0.5 + 1.0 <= took < 2 * 0.5 + 1.0 + 0.1, took  # the leg's deadline, exactly


def test_an_overload_at_the_bind_is_a_hardware_stop_then_recovered():
    bus, session = session_on(5, 2148, SimString(taut=2148, bind=2250, overload_s=0.4))
    try:
        session.begin()
        result = session.sweep(2148, 2360, leg_s=0.5)
        assert not result.ok and result.message.startswith("the servo shut down at 2250 (")
        st = session.recover()
        assert st.answered and st.torque and not st.hardware_error and (st.present, st.goal) == (2250, 2250)
        assert session.finish(None).startswith("servo 5 at rest (2148)")
        vb = bus.virtual
        assert (vb.get(5, "present_position"), vb.get(5, "hardware_error_status")) == (2148, 0)
    finally:
        bus.close()


@pytest.mark.parametrize("extra, message", [
    (["--string", "z"], "--string: z is not a string of rig 'head'"),
    (["--port", "/dev/no-such-adapter"], "serial port /dev/no-such-adapter not found"),
    (["--port", "maestro:/dev/ttyACM0"], "calibrate needs Dynamixel servos"),
    (["--baud", "5"], "--baud: Dynamixel X-series servos cannot run at 5"),
])
def test_bad_input_is_one_line(show_path, extra, message, capsys):
    assert main(["servos", "calibrate", str(show_path), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err, err
    assert show_path.read_text(encoding="utf-8") == SHOW


def test_missing_show_is_one_line(tmp_path, capsys):
    assert main(["servos", "calibrate", str(tmp_path / "none.show"), "--port", "sim"]) == 2
    assert "none.show" in capsys.readouterr().err
