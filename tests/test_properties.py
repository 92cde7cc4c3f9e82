"""Property tests (Hypothesis) of issue 12's promise.

- Generated valid shows round-trip through save and load unchanged.
- Generated mutations of a show (types, ranges, nesting, sizes, raw text) never raise
  anything but :class:`UserError`.
- A small fuzz test of every command's options: parsing never raises anything but
  argparse's exit 2, and the cheap commands run through to 0 or 2.

Kept small (a few hundred examples in all, no deadline: the machine is shared) so that the
whole file runs in well under 30 s.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from animatronic.cli import build_parser, main
from animatronic.errors import UserError
from animatronic.rig import load_rig
from animatronic.show import Show, load_show, save_show
from animatronic.show.file import dumps_show, loads_show, show_to_dict
from animatronic.show.model import Bus, Channel, Key, Track

HEAD = load_rig("head")
BAUDS = [9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000]
EASES = ["step", "linear", "smooth", "ease-in", "ease-out"]
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=40)


@st.composite
def keys(draw, lo: float, hi: float) -> list[Key]:
    times = draw(st.lists(st.floats(0, 3600, allow_nan=False), min_size=0, max_size=8, unique=True))
    out = []
    for t in sorted(times):
        v = draw(st.floats(lo, hi, allow_nan=False))
        out.append(Key(float(t), float(v), draw(st.sampled_from(EASES))))
    return out


@st.composite
def tracks(draw) -> list[Track]:
    out = []
    for i in range(draw(st.integers(0, 4))):
        if draw(st.booleans()):
            c = HEAD.controls[draw(st.sampled_from(sorted(HEAD.controls)))]
            tr = Track(name=f"t{i} {draw(text)}", control=c.name, keys=draw(keys(c.lo, c.hi)))
        else:
            sid = draw(st.sampled_from(sorted(HEAD.strings)))
            tr = Track(name=f"t{i}", string=sid, keys=draw(keys(0.0, HEAD.strings[sid].travel_mm)))
        tr.gain = draw(st.floats(-100, 100, allow_nan=False))
        tr.mute = draw(st.booleans())
        out.append(tr)
    return out


@st.composite
def channels(draw) -> dict[str, Channel]:
    sids = draw(st.lists(st.sampled_from(sorted(HEAD.strings)), unique=True, max_size=4))
    ids = draw(st.lists(st.integers(0, 252), unique=True, min_size=len(sids), max_size=len(sids)))
    out = {}
    for sid, i in zip(sids, ids):
        lo = draw(st.floats(0, 2000, allow_nan=False))
        hi = lo + draw(st.floats(1, 2000, allow_nan=False))
        zero = draw(st.floats(lo, hi, allow_nan=False))
        out[sid] = Channel(string=sid, id=i, zero=zero, min=lo, max=hi, direction=draw(st.sampled_from([1, -1])),
                           spool_radius_mm=draw(st.floats(0.1, 1000, allow_nan=False)))
    return out


@st.composite
def shows(draw) -> Show:
    show = Show(
        title=draw(text), rig="head", rate=draw(st.floats(1, 1000, allow_nan=False)),
        duration=draw(st.none() | st.floats(0.01, 4 * 3600, allow_nan=False)),
        bus=Bus(port=draw(st.sampled_from(["sim", "/dev/ttyUSB0", "maestro:/dev/ttyACM0"])), baud=draw(st.sampled_from(BAUDS)),
                lead_ms=draw(st.floats(-1000, 1000, allow_nan=False))),
        channels=draw(channels()), tracks=draw(tracks()),
    )
    names = [t.name for t in show.tracks]
    if len(set(names)) != len(names):
        for i, t in enumerate(show.tracks):
            t.name = f"track {i}"
    return show


@FAST
@given(show=shows())
def test_valid_shows_round_trip_through_save_and_load(show, tmp_path_factory):
    path = tmp_path_factory.mktemp("rt") / "x.show"
    save_show(show, path)
    again, _ = load_show(path)
    assert show_to_dict(again) == show_to_dict(show)
    # And once more through the canonical text: a fixed point.
    assert dumps_show(again) == path.read_text(encoding="utf-8")


# -- mutations ---------------------------------------------------------------------------

BASE = """\
format = "animatronic-show/1"
title = "m"
rig = "head"
rate = 100.0

[bus]
port = "sim"
baud = 1000000
lead_ms = 0.0

[channels.e]
id = 5
zero = 2048.0
direction = 1
spool_radius_mm = 10.0
min = 1024.0
max = 3072.0

[[tracks]]
name = "jaw"
control = "jaw"
gain = 1.0
keys = [[0.0, 0.0, "linear"], [0.5, 1.0], [1.0, 0.0]]
"""

hostile_scalars = st.one_of(
    st.integers(), st.integers(min_value=10**15, max_value=10**400), st.floats(), finite,
    st.just(float("nan")), st.just(float("inf")), st.just(1e308), st.just(-1e308), st.just(1e-320),
    text, st.text(max_size=5000).map(lambda s: s * 3), st.booleans(),
)


def _nest(depth: int, leaf: object, kind: str) -> object:
    for _ in range(depth):
        leaf = [leaf] if kind == "array" else {"a": leaf}
    return leaf


hostile_values = st.one_of(
    hostile_scalars,
    st.lists(hostile_scalars, max_size=5),
    st.dictionaries(st.text(max_size=8), hostile_scalars, max_size=4),
    st.tuples(st.integers(1, 60), hostile_scalars, st.sampled_from(["array", "table"])).map(lambda a: _nest(*a)),
)

PATHS = [
    ("format",), ("title",), ("rig",), ("rate",), ("duration",), ("bus",), ("bus", "baud"), ("bus", "lead_ms"), ("bus", "port"),
    ("channels",), ("channels", "e"), ("channels", "e", "id"), ("channels", "e", "zero"), ("channels", "e", "min"),
    ("channels", "e", "spool_radius_mm"), ("channels", "e", "direction"), ("tracks",), ("tracks", 0), ("tracks", 0, "name"),
    ("tracks", 0, "control"), ("tracks", 0, "gain"), ("tracks", 0, "keys"), ("tracks", 0, "keys", 1),
    ("tracks", 0, "keys", 1, 0), ("tracks", 0, "keys", 1, 1), ("tracks", 0, "keys", 0, 2), ("tracks", 0, "generator"),
    ("tracks", 0, "generator", "lead_ms"), ("tracks", 0, "generator", "seed"), ("unknown",),
]


def _set(data: dict, path: tuple, value: object) -> None:
    node = data
    for p in path[:-1]:
        if isinstance(node, list):
            node = node[p]
        else:
            node = node.setdefault(p, {})
    node[path[-1]] = value


def _toml(data: object) -> str:
    """Any value as TOML text (tomlkit: the one writer), inline tables for nesting."""
    import tomlkit

    return tomlkit.dumps(data)


def _must_be_user_error(text_: str, tmp: Path) -> None:
    try:
        loads_show(text_, file=tmp / "m.show")
    except UserError as exc:
        assert "\n" not in str(exc), str(exc)  # the promise's one line
    # Anything else propagates and fails the test, with Hypothesis' shrunk example.


@FAST
@given(path=st.sampled_from(PATHS), value=hostile_values)
def test_mutated_shows_raise_nothing_but_the_user_error(path, value, tmp_path_factory):
    import tomllib

    data = tomllib.loads(BASE)
    if path[:3] == ("tracks", 0, "generator") and len(path) > 3:
        data["tracks"][0]["generator"] = {"kind": "jaw"}
    try:
        _set(data, path, value)
        text_ = _toml(data)
    except (ValueError, TypeError, RecursionError, IndexError, KeyError):
        return  # not writable as TOML at all: nothing a user could hand us
    _must_be_user_error(text_, tmp_path_factory.mktemp("m"))


@FAST
@given(cut=st.integers(0, len(BASE)), length=st.integers(0, 40), insert=st.binary(max_size=20))
def test_cut_and_spliced_text_raises_nothing_but_the_user_error(cut, length, insert, tmp_path_factory):
    raw = BASE.encode()
    mutated = raw[:cut] + insert + raw[cut + length:]
    p = tmp_path_factory.mktemp("t") / "m.show"
    p.write_bytes(mutated)
    try:
        load_show(p)
    except UserError as exc:
        assert "\n" not in str(exc), str(exc)


# -- the command line ----------------------------------------------------------------------


def _options() -> list[tuple[list[str], argparse.Action]]:
    """Every (subcommand path, option taking a value) of the CLI."""
    out: list[tuple[list[str], argparse.Action]] = []

    def walk(parser: argparse.ArgumentParser, prefix: list[str]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    if name == "analyze":  # an alias of analyse
                        continue
                    walk(sub, prefix + [name])
            elif action.option_strings and action.nargs != 0 and action.dest != "help":
                out.append((prefix, action))

    walk(build_parser(), [])
    return out


OPTIONS = _options()
option_text = st.one_of(
    st.sampled_from(["0", "-1", "1", "nan", "inf", "-inf", "1e9", "1e308", "1e-300", "9" * 400, "", " ", "abc", "1:2", "2:1",
                     "64x64", "0x0", "/dev/null", "/proc/version", "sim", "maestro:", "12345", "-0", "0x10", "1_000"]),
    st.text(max_size=12), st.integers().map(str), st.floats().map(repr),
)


def test_every_command_has_options_to_fuzz():
    commands = {tuple(p) for p, _ in OPTIONS}
    assert len(commands) >= 15 and len(OPTIONS) > 60  # every command and servos subcommand


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.integers(0, len(OPTIONS) - 1), value=option_text)
def test_option_values_parse_or_are_one_line_usage_errors(which, value, capsys):
    capsys.readouterr()  # shared by the examples
    prefix, action = OPTIONS[which]
    positional = {"new": ["x.show"], "regen": ["x.show"], "features": ["x.wav"], "edit": ["x.show"], "play": ["x.show"],
                  "info": ["x.show"], "check": ["x.show"], "render": ["x.show"], "simulate": ["x.show"],
                  "analyse": ["x.mp4"], "regions": ["x.mp4"], "calibrate": ["x.show"], "set-id": ["1", "2"],
                  "set-baud": ["57600"]}
    argv = [*prefix, *positional.get(prefix[-1], []), action.option_strings[-1], value]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and err.startswith("animatronic: error:"), err
        return
    got = getattr(args, action.dest)
    if isinstance(got, float):
        assert math.isfinite(got)  # no option lets NaN or infinity through


@pytest.fixture(scope="module")
def small_show(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("fuzz") / "s.show"
    p.write_text(BASE, encoding="utf-8")
    return p


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cmd=st.sampled_from(["render", "check", "info"]), opt=st.sampled_from(["--rate", "--start", "--end", "--units", None]),
       value=option_text)
def test_cheap_commands_end_in_0_or_2_whatever_the_option(cmd, opt, value, small_show, tmp_path, capsys):
    out = tmp_path / "o.csv"
    out.unlink(missing_ok=True)  # tmp_path is shared by the examples
    argv = [cmd, str(small_show)]
    if cmd == "render":
        argv += ["-o", str(tmp_path / "o.csv"), "-q"]
        if opt:
            argv += [opt, value]
    capsys.readouterr()
    status = main(argv)
    assert status in (0, 2)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if status == 2:
        assert not (tmp_path / "o.csv").exists()
