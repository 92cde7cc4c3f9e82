"""A corpus of hostile inputs for every command: the promise of issue 12.

Bad input never gives a traceback: one line naming the file and the place, exit status 2,
nothing written; every playback exit at rest. :func:`build` writes the fixture files into
a folder and returns the cases; :func:`run_case` runs one in a fresh process (so hangs,
signals and special files are real) and says what went wrong, if anything.

Used by ``tests/test_hostile.py`` (a fast in-process subset, and the subprocess cases) and
by ``bench/hostile.py`` (the whole corpus, counts per kind of failure).
"""

from __future__ import annotations

import math
import os
import re
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: Kinds of failure, in the order the bench prints them.
FAILURES = ("traceback", "hang", "exit", "partial", "not-at-rest", "message")


@dataclass
class Case:
    """One run of the command line.

    Attributes
    ----------
    name : str
        ``group/what``: unique, used as the test id.
    argv : list of str
        Arguments after ``animatronic``.
    expect : set of int
        Exit statuses that keep the promise (2 for bad input).
    outputs : list of Path
        Files that must not exist afterwards when the exit status is not 0.
    mentions : str or None
        Text the error line must contain (the file name, a key path).
    signal : (float, int) or None
        Send this signal after this many seconds (after the 'playing' line, for play).
    rest : bool
        The run drives servos: its report must say they ended at rest.
    subprocess_only : bool
        Cannot run in-process (hangs, signals, terminals).
    timeout : float
        Seconds before the run counts as a hang.
    unchanged : list of Path
        Files that must be byte for byte the same afterwards (a save in place that fails).
    env : dict
        Extra environment variables (subprocess only).
    wait_for : str or None
        With ``signal``: the text on stderr after which the delay starts (None: from the start).
    keys : tuple of bytes
        Run on a pseudo-terminal of 120×32 (stdin, stdout and stderr, as in a terminal) and
        type these, one every 0.3 s, once the screen has drawn; the last should quit.
    """

    name: str
    argv: list[str]
    expect: set[int] = field(default_factory=lambda: {2})
    outputs: list[Path] = field(default_factory=list)
    mentions: str | None = None
    signal: tuple[float, int] | None = None
    rest: bool = False
    subprocess_only: bool = False
    timeout: float = 60.0
    keys: tuple[bytes, ...] = ()
    unchanged: list[Path] = field(default_factory=list)
    env: dict[str, str] = field(default_factory=dict)
    wait_for: str | None = "playing "


@dataclass
class Outcome:
    case: Case
    status: int | None
    stderr: str
    seconds: float
    failures: list[str]

    @property
    def ok(self) -> bool:
        return not self.failures


# -- fixture files --------------------------------------------------------------------

OK_SHOW = """\
format = "animatronic-show/1"
title = "ok"
rig = "head"
rate = 100

[bus]
port = "sim"
baud = 1000000
lead_ms = 0.0

[channels.e]
id = 5
zero = 2048
direction = 1
spool_radius_mm = 10.0
min = 1024
max = 3072

[[tracks]]
name = "jaw"
control = "jaw"
keys = [
  [0.0, 0.0, "linear"],
  [0.5, 1.0, "linear"],
  [1.0, 0.0, "linear"],
]
"""

#: Fields of OK_SHOW and the hostile values to put there (TOML text).
BIG = "9" * 400
HUGE = "9" * 5000
NUMBER_MUTATIONS: dict[str, list[str]] = {
    "rate": [BIG, HUGE, "1e308", "-1", "0", "nan", "inf", "1e9", '"100"', "true", "[100]"],
    "duration": [BIG, "1e7", "1e300", "0", "-5", "nan", "inf", "1e-300"],
    "baud": [BIG, "9223372036854775807", "18446744073709551616", "12345", "0", "-1", "1e6", "1.5"],
    "lead_ms": [BIG, "nan", "1e12", "-1e12"],
    "id": [BIG, "-1", "253", "1e3", "5.5", "9223372036854775808"],
    "zero": [BIG, "1e308", "-1e308", "nan"],
    "spool_radius_mm": [BIG, "1e-300", "1e-320", "1e308", "0", "-1"],
    "key_t": [BIG, "1e6", "1e7", "1e300", "-0.0", "nan"],
    "key_v": [BIG, "1e308", "-1e308", "nan", "inf"],
    "gain": [BIG, "1e308", "-1e308", "1e-320", "nan", HUGE],
}


def show_with(field_name: str, value: str) -> str:
    """OK_SHOW with one number replaced by ``value`` (TOML text)."""
    text = OK_SHOW
    if field_name == "rate":
        return text.replace("rate = 100", f"rate = {value}")
    if field_name == "duration":
        return text.replace("rate = 100", f"rate = 100\nduration = {value}")
    if field_name in ("baud", "lead_ms"):
        return text.replace(f"{field_name} = {'1000000' if field_name == 'baud' else '0.0'}", f"{field_name} = {value}", 1)
    if field_name == "id":
        return text.replace("id = 5", f"id = {value}")
    if field_name == "zero":
        return text.replace("zero = 2048", f"zero = {value}")
    if field_name == "spool_radius_mm":
        return text.replace("spool_radius_mm = 10.0", f"spool_radius_mm = {value}")
    if field_name == "key_t":
        return text.replace('[1.0, 0.0, "linear"]', f'[{value}, 0.0, "linear"]')
    if field_name == "key_v":
        return text.replace('[0.5, 1.0, "linear"]', f'[0.5, {value}, "linear"]')
    if field_name == "gain":
        return text.replace('control = "jaw"', f'control = "jaw"\ngain = {value}')
    raise KeyError(field_name)


def nested(depth: int, kind: str) -> str:
    if kind == "array":
        return "[" * depth + "1" + "]" * depth
    return "{ a = " * depth + "1" + " }" * depth


def _speechlike(sr: int = 16000, seconds: float = 1.5) -> np.ndarray:
    """Voiced bursts (a 140 Hz pulse train through two formant-ish bands) with pauses."""
    t = np.arange(int(sr * seconds)) / sr
    f0 = 140 * (1 + 0.05 * np.sin(2 * np.pi * 1.3 * t))
    phase = 2 * np.pi * np.cumsum(f0) / sr
    voice = sum(np.sin(k * phase) / k for k in range(1, 25))
    env = np.clip(np.sin(2 * np.pi * 2.0 * t), 0, None) ** 0.5
    return (0.3 * voice * env / np.max(np.abs(voice))).astype(np.float32)


def write_fixtures(folder: Path) -> dict[str, Path]:
    """Write every input the corpus needs into ``folder``; return them by name."""
    import soundfile as sf

    folder.mkdir(parents=True, exist_ok=True)
    f: dict[str, Path] = {}

    def put(name: str, text: str) -> Path:
        p = folder / name
        p.write_text(text, encoding="utf-8")
        f[name] = p
        return p

    put("ok.show", OK_SHOW)
    voice = _speechlike()
    f["voice.wav"] = folder / "voice.wav"
    sf.write(f["voice.wav"], voice, 16000)
    put("voiced.show", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "voice.wav"'))
    bad = voice.copy()
    bad[1000:1010] = np.nan
    bad[5000] = np.inf
    f["nan.wav"] = folder / "nan.wav"
    sf.write(f["nan.wav"], bad, 16000, subtype="FLOAT")
    allnan = np.full(16000, np.nan, np.float32)
    f["allnan.wav"] = folder / "allnan.wav"
    sf.write(f["allnan.wav"], allnan, 16000, subtype="FLOAT")
    put("nanaudio.show", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "nan.wav"'))
    put("bunny.show", OK_SHOW.replace('rig = "head"', f'rig = "{ROOT / "shows" / "bunny.rig"}"')
        .replace('control = "jaw"', 'string = "a"').split("[channels.e]")[0]
        + '[[tracks]]\nname = "a"\nstring = "a"\nkeys = [[0.0, 0.0], [1.0, 1.0]]\n')
    put("regions.toml", (ROOT / "shows" / "head.regions.toml").read_text(encoding="utf-8"))
    put("labels.txt", "0.0\t0.5\tAA1\n0.5\t1.0\tM\n")

    # Special files.
    fifo = folder / "fifo"
    if not fifo.exists():
        os.mkfifo(fifo)
    f["fifo"] = fifo
    loop = folder / "loop.wav"
    if not loop.is_symlink():
        os.symlink(loop.name, loop)
    f["loop.wav"] = loop
    dangling = folder / "dangling.show"
    if not dangling.is_symlink():
        os.symlink("nowhere.show", dangling)
    f["dangling.show"] = dangling
    for name, minor in (("devnull", 3), ("devfull", 7)):
        node = folder / name
        try:
            if not node.exists():
                os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, minor))
            f[name] = node
        except OSError:
            pass  # not root: those cases are left out
    (folder / "adir.show").mkdir(exist_ok=True)
    f["adir.show"] = folder / "adir.show"
    put("fifo_rig.show", OK_SHOW.replace('rig = "head"', f'rig = "{fifo}"'))
    put("zero_rig.show", OK_SHOW.replace('rig = "head"', 'rig = "/dev/zero"'))
    put("loop_audio.show", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "loop.wav"'))
    put("fifo_audio.show", OK_SHOW.replace('rate = 100', f'rate = 100\n\n[audio]\npath = "{fifo}"'))
    put("zero_audio.show", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "/dev/zero"'))
    put("dir_audio.show", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "adir.show"'))

    # Video: a short simulated head with its regions (made once).
    video = folder / "head.avi"
    if not video.exists():
        from animatronic.cli import main

        main(["simulate", str(f["ok.show"]), "-o", str(video), "--fps", "10", "--size", "128x96", "-q"])
    f["head.avi"] = video
    gen = folder / "gen.show"
    if not gen.exists():
        from animatronic.cli import main

        main(["new", str(gen), "--audio", str(f["voice.wav"]), "-q"])
    f["gen.show"] = gen
    f["head.regions.toml"] = folder / "head.regions.toml"
    long = put("long30.show", OK_SHOW.replace("rate = 100", "rate = 100\nduration = 30"))
    # A full disk and a read-only one (small tmpfs mounts: root only), each with a show
    # and its audio on it.
    for name in ("full", "ro"):
        d = folder / name
        if _small_disk(d, "1m"):
            for src in (f["ok.show"], f["gen.show"], f["voice.wav"], long):
                (d / src.name).write_bytes(src.read_bytes())
            if name == "full":
                _fill(d)
            else:
                subprocess.run(["mount", "-o", "remount,ro", str(d)], check=True, capture_output=True)
            f[name] = d
    return f


def _small_disk(path: Path, size: str) -> bool:
    """Mount a fresh tmpfs of ``size`` at ``path`` (unmounted at exit); False if we cannot.
    The disks of earlier runs that were killed (no exit handler ran) are unmounted first."""
    import atexit

    path.mkdir(exist_ok=True)
    if os.geteuid() != 0 or sys.platform != "linux":
        return False
    unmount_stale_disks()
    if os.path.ismount(path):
        subprocess.run(["umount", "-l", str(path)], capture_output=True)
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True).returncode:
        return False
    (path.parent / f".{path.name}.owner").write_text(_me(), encoding="ascii")
    atexit.register(subprocess.run, ["umount", "-l", str(path)], capture_output=True)
    return True


#: A corpus disk of a run that left no owner file (before they were written) is stale
#: after this long without a write: the corpus is done with its disks in minutes.
_STALE_S = 3600


def _me(pid: int | None = None) -> str:
    """``pid start-time``: names a process for good (a pid alone is reused)."""
    pid = os.getpid() if pid is None else pid
    with open(f"/proc/{pid}/stat", "rb") as fh:
        return f"{pid} {fh.read().rsplit(b')', 1)[1].split()[19].decode()}"


def unmount_stale_disks() -> list[str]:
    """Unmount the full and read-only disks (``.../hostile*/full``, ``/ro``) of corpus runs
    that were killed: those whose owner file names a process that is gone, or, without
    one, mounted more than :data:`_STALE_S` ago. Another run's live disks are left alone.
    Returns the mount points unmounted."""
    import time

    try:
        with open("/proc/mounts", encoding="utf-8") as fh:
            mounts = [line.split()[1] for line in fh if line.split()[0] == "tmpfs"]
    except OSError:
        return []
    gone = []
    for where in mounts:
        point = Path(where.replace("\\040", " "))
        if point.name not in ("full", "ro") or not point.parent.name.startswith("hostile"):
            continue
        owner = point.parent / f".{point.name}.owner"
        try:
            pid, started = owner.read_text(encoding="ascii").split()
            try:
                stale = _me(int(pid)) != f"{pid} {started}"
            except OSError:
                stale = True  # no such process
        except (OSError, ValueError):
            try:
                stale = time.time() - point.stat().st_mtime > _STALE_S
            except OSError:
                stale = True
        if stale and not subprocess.run(["umount", "-l", str(point)], capture_output=True).returncode:
            gone.append(str(point))
    return gone


def _fill(folder: Path) -> None:
    """Fill the file system of ``folder`` to the last byte."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        for chunk in (65536, 512, 1):
            try:
                while True:
                    os.write(fd, b"\0" * chunk)
            except OSError:
                pass
    finally:
        os.close(fd)


# -- the cases --------------------------------------------------------------------------


def build(folder: Path) -> list[Case]:
    """Write the fixtures into ``folder`` and return every case."""
    fx = write_fixtures(folder)
    out = folder / "out"
    out.mkdir(exist_ok=True)
    cases: list[Case] = []
    for maker in (_show_content, _special_files, _output_paths, _cli_numbers, _messages, _tune_reports, _audio, _signals,
                  _interactive, _small_disks, _unicode, _odd_audio_cases):
        cases.extend(maker(folder, fx, out))
    names = [c.name for c in cases]
    assert len(names) == len(set(names)), "duplicate case names"
    return cases


def _show_content(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    d = folder / "shows"
    d.mkdir(exist_ok=True)

    lenient = {"duration-7", "gain-3", "baud-6", "key_t-4"}  # odd but valid values: 0 or 2 keep the promise

    big = {"title-10mb", "comment-30mb", "comment-40mb", "tracks-20000", "keys-300k", "name-5mb"}  # seconds each: slow suite

    def show(name: str, text: str, *, commands=("check",), expect=None, mentions: str | None = "") -> Iterator[Case]:
        p = d / f"{name}.show"
        p.write_text(text, encoding="utf-8")
        for cmd in commands:
            argv = [cmd, str(p)]
            outputs: list[Path] = []
            if cmd == "render":
                o = out / f"{name}.csv"
                argv += ["-o", str(o)]
                outputs = [o]
            exp = expect or ({0, 2} if name in lenient else {2})
            yield Case(f"show/{name}/{cmd}", argv, expect=exp, outputs=outputs, mentions=p.name if mentions == "" else mentions,
                       subprocess_only=name in big)

    for fld, values in NUMBER_MUTATIONS.items():
        for i, v in enumerate(values):
            cmds = ("check", "render") if i < 3 else ("check",)
            yield from show(f"{fld}-{i}", show_with(fld, v), commands=cmds)
    for kind in ("array", "table"):
        for depth in (100, 3000):
            text = OK_SHOW.replace('control = "jaw"', f'control = "jaw"\n[tracks.generator]\nkind = "jaw"\nx = {nested(depth, kind)}')
            yield from show(f"nest-{kind}-{depth}", text)
            yield from show(f"nest-title-{kind}-{depth}", OK_SHOW.replace('title = "ok"', f"title = {nested(depth, kind)}"))
    # Sizes.
    yield from show("title-10mb", OK_SHOW.replace('title = "ok"', 'title = "' + "x" * 10_000_000 + '"'), commands=("info", "check"))
    yield from show("comment-30mb", OK_SHOW + ("#" + "y" * 999 + "\n") * 30_000, expect={0, 2})
    yield from show("comment-40mb", OK_SHOW + ("#" + "y" * 999 + "\n") * 40_000)
    yield from show("tracks-20000", OK_SHOW + "".join(f'\n[[tracks]]\nname = "t{i}"\ncontrol = "nod"\n' for i in range(20_000)),
                    expect={0, 2})
    keys = ",\n".join(f"[{i * 0.001:.3f}, 0.5]" for i in range(1, 300_001))
    yield from show("keys-300k", OK_SHOW.replace('control = "jaw"', 'control = "jaw"\n').replace("[[tracks]]", "[[tracks]]", 1)
                    + f'\n[[tracks]]\nname = "many"\ncontrol = "brow"\nkeys = [\n[0.0, 0.0],\n{keys}\n]\n', expect={0, 2})
    longname = "n" * 5_000_000
    yield from show("name-5mb", OK_SHOW.replace('name = "jaw"', f'name = "{longname}"'))
    # Syntax and structure.
    yield from show("open-array", OK_SHOW.rstrip().rstrip("]").rstrip() + "\n")
    yield from show("open-array-2", OK_SHOW + '\n[[tracks]]\nname = "x"\ncontrol = "nod"\nkeys = [\n  [0.0, 0.0],\n')
    yield from show("open-string", OK_SHOW.replace('title = "ok"', 'title = "ok'))
    yield from show("open-table", OK_SHOW + "\n[bus\n")
    yield from show("no-format", OK_SHOW.replace('format = "animatronic-show/1"\n', ""))
    yield from show("format-int", OK_SHOW.replace('format = "animatronic-show/1"', "format = 1"))
    yield from show("format-2", OK_SHOW.replace("show/1", "show/2"))
    yield from show("empty", "")
    yield from show("bom", "\ufeff" + OK_SHOW, expect={0})  # Windows Notepad's UTF-8
    yield from show("crlf", OK_SHOW.replace("\n", "\r\n"), expect={0})
    yield from show("nul", OK_SHOW.replace('title = "ok"', 'title = "o\x00k"'))
    yield from show("ctrl-title", OK_SHOW.replace('title = "ok"', 'title = "\\u001b[2J\\u001b[31mred"'), commands=("info",), expect={0, 2})
    # Rich markup in the user's text ("[/]" raised MarkupError in info).
    yield from show("markup-title", OK_SHOW.replace('title = "ok"', 'title = "[/]"'), commands=("info", "check"), expect={0})
    yield from show("markup-name", OK_SHOW.replace('name = "jaw"', 'name = "[/bold]"'), commands=("info",), expect={0})
    p = d / "latin1.show"
    p.write_bytes(OK_SHOW.replace('"ok"', '"\xe9t\xe9"').encode("latin-1"))
    yield Case("show/latin1/check", ["check", str(p)], mentions=p.name)
    p = d / "binary.show"
    p.write_bytes(bytes(range(256)) * 64)
    yield Case("show/binary/check", ["check", str(p)], mentions=p.name)
    yield from show("keys-table", OK_SHOW.replace('keys = [', 'keys = { a = 1 }\nxkeys = ['))
    yield from show("key-4", OK_SHOW.replace('[0.5, 1.0, "linear"]', '[0.5, 1.0, "linear", 1]'))
    yield from show("key-ease-int", OK_SHOW.replace('[0.5, 1.0, "linear"]', '[0.5, 1.0, 7]'))
    yield from show("key-str-time", OK_SHOW.replace('[0.5, 1.0, "linear"]', '["0.5", 1.0]'))
    yield from show("key-date", OK_SHOW.replace('[0.5, 1.0, "linear"]', '[1979-05-27, 1.0]'))
    yield from show("tracks-table", OK_SHOW.replace("[[tracks]]", "[tracks]"))
    yield from show("channels-array", OK_SHOW.replace("[channels.e]", "[[channels]]"))
    yield from show("channel-unknown", OK_SHOW.replace("[channels.e]", "[channels.z]"))
    yield from show("rig-int", OK_SHOW.replace('rig = "head"', "rig = 5"))
    yield from show("rig-etc", OK_SHOW.replace('rig = "head"', 'rig = "/etc/passwd"'), mentions="passwd")
    yield from show("rig-missing", OK_SHOW.replace('rig = "head"', 'rig = "nope.rig"'), mentions="nope.rig")
    yield from show("rig-dir", OK_SHOW.replace('rig = "head"', f'rig = "{folder}/"'), mentions=str(folder))
    yield from show("audio-missing", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "nope.wav"'), commands=("check", "info"))
    yield from show("audio-text", OK_SHOW.replace('rate = 100', f'rate = 100\n\n[audio]\npath = "{fx["ok.show"]}"'), commands=("check", "info"))
    yield from show("generator-unknown", OK_SHOW.replace('control = "jaw"', 'control = "jaw"\n[tracks.generator]\nkind = "jawz"'))
    yield from show("gen-lead-big", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "../voice.wav"')
                    .replace('control = "jaw"', f'control = "jaw"\n[tracks.generator]\nkind = "jaw"\nlead_ms = {BIG}'))
    yield from show("gen-lead-1e300", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "../voice.wav"')
                    .replace('control = "jaw"', 'control = "jaw"\n[tracks.generator]\nkind = "jaw"\nlead_ms = 1e300'))
    yield from show("gen-seed-neg", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "../voice.wav"')
                    .replace('control = "jaw"', 'control = "tilt"\n[tracks.generator]\nkind = "tilt"\nseed = -1')
                    .replace('[0.5, 1.0, "linear"]', '[0.5, 0.1, "linear"]'), expect={0, 2})
    yield from show("gen-seed-huge", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "../voice.wav"')
                    .replace('control = "jaw"', 'control = "tilt"\n[tracks.generator]\nkind = "tilt"\nseed = 99999999999999999999')
                    .replace('[0.5, 1.0, "linear"]', '[0.5, 0.1, "linear"]'))
    yield from show("gen-period-tiny", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "../voice.wav"')
                    .replace('control = "jaw"', 'control = "breath"\n[tracks.generator]\nkind = "breath"\nperiod_s = 1e-300'), expect={0, 2})
    yield from show("gen-phonemes-fifo", OK_SHOW.replace('rate = 100', 'rate = 100\n\n[audio]\npath = "../voice.wav"')
                    .replace('control = "jaw"', f'control = "jaw"\n[tracks.generator]\nkind = "jaw"\nphonemes = "{fx["fifo"]}"'))
    yield from show("ticks-overflow", OK_SHOW.replace("min = 1024\nmax = 3072", "min = -1e308\nmax = 1e308")
                    .replace("spool_radius_mm = 10.0", "spool_radius_mm = 1e-300"), commands=("check", "render"), expect={0, 2})
    yield from show("us-huge", OK_SHOW.replace("spool_radius_mm = 10.0", "us_per_mm = 1e308"), commands=("check", "render"), expect={0, 2})


def _special_files(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    fifo, zero, loop, adir = str(fx["fifo"]), "/dev/zero", str(fx["loop.wav"]), str(fx["adir.show"])
    specials = {"fifo": fifo, "zero": zero, "loop": loop, "dir": adir, "dangling": str(fx["dangling.show"]),
                "null": "/dev/null", "proc": "/proc/self/status"}
    for kind, path in specials.items():
        sub = False  # they are refused before anything opens them, so a run in-process cannot hang
        yield Case(f"special/{kind}/show-check", ["check", path], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/show-render", ["render", path, "-o", str(out / f"sp-{kind}.csv")],
                   outputs=[out / f"sp-{kind}.csv"], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/rig", ["rig", path], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/features-audio", ["features", path, "-o", str(out / f"spf-{kind}.csv")],
                   outputs=[out / f"spf-{kind}.csv"], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/new-audio", ["new", str(out / f"spn-{kind}.show"), "--audio", path],
                   outputs=[out / f"spn-{kind}.show"], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/phonemes", ["new", str(out / f"spp-{kind}.show"), "--audio", str(fx["voice.wav"]),
                                                "--phonemes", path], outputs=[out / f"spp-{kind}.show"], subprocess_only=sub, timeout=30)
        yield Case(f"special/{kind}/regions", ["regions", str(fx["head.avi"]), "--regions", path, "-o", str(out / f"spr-{kind}.png")],
                   outputs=[out / f"spr-{kind}.png"], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/video", ["regions", path, "-o", str(out / f"spv-{kind}.png")],
                   outputs=[out / f"spv-{kind}.png"], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/analyse-regions", ["analyse", str(fx["head.avi"]), "--regions", path, "-o", str(out / f"spa-{kind}")],
                   outputs=[out / f"spa-{kind}"], subprocess_only=sub, timeout=20)
        yield Case(f"special/{kind}/calibrate", ["servos", "calibrate", path, "--port", "sim"], subprocess_only=sub, timeout=20)
    for name in ("fifo_rig", "zero_rig", "loop_audio", "fifo_audio", "zero_audio", "dir_audio"):
        p = str(fx[f"{name}.show"])
        # The line names the file that is wrong: the rig's or the audio's.
        names = {"fifo_rig": "fifo", "zero_rig": "/dev/zero", "loop_audio": "loop.wav", "fifo_audio": "fifo",
                 "zero_audio": "/dev/zero", "dir_audio": "adir.show"}
        yield Case(f"special/{name}/check", ["check", p], subprocess_only=True, timeout=20, mentions=names[name])
        yield Case(f"special/{name}/info", ["info", p], subprocess_only=True, timeout=20, mentions=names[name])
    yield Case("special/loop_audio/play", ["play", str(fx["loop_audio.show"]), "--audio-device", "null", "--port", "sim"],
               subprocess_only=True, timeout=20)
    yield Case("special/regen-audio-loop", ["regen", str(fx["gen.show"]), "--audio", loop, "-n"], subprocess_only=True, timeout=20)
    yield Case("special/regen-audio-fifo", ["regen", str(fx["gen.show"]), "--audio", fifo, "-n"], subprocess_only=True, timeout=20)
    yield Case("special/edit-gestures-fifo", ["edit", str(fx["ok.show"]), "--gestures", fifo], subprocess_only=True, timeout=20)
    yield Case("special/edit-audio-file-fifo", ["edit", str(out / "e-new.show"), "--new", "--audio", fifo],
               outputs=[out / "e-new.show"], subprocess_only=True, timeout=20)


def _output_paths(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    ok, wav, video, regions = str(fx["ok.show"]), str(fx["voice.wav"]), str(fx["head.avi"]), str(fx["regions.toml"])
    long = str(out / ("L" * 300 + ".csv"))
    bad = {
        "nodir": str(out / "nodir" / "x.out"),
        "proc": "/proc/version",
        "proc-new": "/proc/animatronic-x.out",
        "sys": "/sys/kernel/animatronic-x.out",
        "long": long,
        "folder": str(out),
        "under-file": ok + "/x.out",
        "fifo": str(fx["fifo"]),
        "empty": "",
    }
    # Device nodes of our own: the old atomic writer replaced /dev/null itself (as root).
    for name, minor in (("devnull", 3), ("devfull", 7)):
        if name in fx:
            bad[name] = str(fx[name])
    for kind, o in bad.items():
        exp = {2}
        plot_exp = {0, 2} if kind == "empty" else {2}  # --plot '' is no plot
        yield Case(f"out/{kind}/render", ["render", ok, "-o", o], expect=exp)
        yield Case(f"out/{kind}/features", ["features", wav, "-o", o], expect=exp)
        yield Case(f"out/{kind}/features-plot", ["features", wav, "-o", str(out / f"fp-{kind}.csv"), "--plot", o],
                   outputs=[out / f"fp-{kind}.csv"], expect=plot_exp)
        yield Case(f"out/{kind}/new", ["new", o, "--audio", wav], expect=exp)
        yield Case(f"out/{kind}/new-plot", ["new", str(out / f"np-{kind}.show"), "--audio", wav, "--plot", o],
                   outputs=[out / f"np-{kind}.show"], expect=plot_exp)
        yield Case(f"out/{kind}/regen-plot", ["regen", str(fx["gen.show"]), "-n", "--plot", o], expect=plot_exp)
        yield Case(f"out/{kind}/simulate", ["simulate", ok, "-o", o, "--size", "64x64", "--fps", "5"], expect=exp)
        yield Case(f"out/{kind}/simulate-regions", ["simulate", ok, "-o", str(out / f"sr-{kind}.avi"), "--size", "64x64",
                                                    "--fps", "5", "--regions-out", o], outputs=[out / f"sr-{kind}.avi"],
                   expect=plot_exp)
        yield Case(f"out/{kind}/regions", ["regions", video, "-o", o], expect=exp)
        yield Case(f"out/{kind}/play-log", ["play", ok, "--port", "sim", "--no-audio", "--end", "0.1", "--log", o],
                   expect=plot_exp)
        if kind not in ("folder",):
            yield Case(f"out/{kind}/analyse", ["analyse", video, "--regions", str(fx["head.regions.toml"]), "-o", o, "--no-plots"],
                       expect=exp)
        yield Case(f"out/{kind}/edit-new", ["edit", o, "--new"], expect=exp)
    yield Case("out/analyse-exists-file", ["analyse", video, "--regions", regions, "-o", ok], subprocess_only=True)
    yield Case("out/render-self", ["render", ok, "-o", ok], subprocess_only=True)
    yield Case("out/simulate-regions-is-show", ["simulate", ok, "-o", str(out / "x.avi"), "--regions-out", ok],
               outputs=[out / "x.avi"], subprocess_only=True)


def _cli_numbers(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    ok, wav, video, rg = str(fx["ok.show"]), str(fx["voice.wav"]), str(fx["head.avi"]), str(fx["head.regions.toml"])
    play = ["play", ok, "--port", "sim", "--audio-device", "null", "--end", "0.2", "-q"]
    table: list[tuple[str, list[str], str, list[str]]] = [
        ("render", ["render", ok, "-o", str(out / "n.csv")], "--rate", ["1e9", "1e308", "nan", "inf", "0", "-1", BIG, "1e-300", "abc"]),
        ("render", ["render", ok, "-o", str(out / "n.csv")], "--start", ["nan", "1e308", "-1", "inf", BIG]),
        ("render", ["render", ok, "-o", str(out / "n.csv")], "--end", ["nan", "-1", "1e308", "-0.5"]),
        ("simulate", ["simulate", ok, "-o", str(out / "n.avi"), "--size", "64x64"], "--fps", ["1e9", "nan", "inf", "0", "1e-9", BIG]),
        ("simulate", ["simulate", ok, "-o", str(out / "n.avi"), "--size", "64x64", "--fps", "5"], "--delay-ms",
         ["nan", "inf", "1e12", "-1e12", BIG, "e=nan", "z=100", "e=1,e=2", "e=", ",", "e=1e12,b=1"]),
        ("simulate", ["simulate", ok, "-o", str(out / "n.avi"), "--size", "64x64", "--fps", "5"], "--seed", ["-1", BIG, "1.5", "2**40"]),
        ("simulate", ["simulate", ok, "-o", str(out / "n.avi"), "--size", "64x64", "--fps", "5"], "--gain", ["1e308", "nan", BIG]),
        ("simulate", ["simulate", ok, "-o", str(out / "n.avi"), "--size", "64x64", "--fps", "5"], "--shake", ["1e308", "nan", "1e9"]),
        ("simulate", ["simulate", ok, "-o", str(out / "n.avi"), "--fps", "5"], "--size", ["99999999x99999999", "64x", "0x0", "-64x-64", f"{BIG}x64"]),
        ("play", play, "--lead-ms", ["nan", "inf", "1e12", "-1e12", BIG]),
        ("play", play, "--baud", ["0", "12345", "-1", BIG, "9223372036854775808"]),
        ("play", play, "--rate", ["1e9", "nan", "1e-300"]),
        ("play", play, "--start", ["nan", "1e308"]),
        ("play", play, "--audio-latency-ms", ["nan", "1e12", BIG]),
        ("play", play, "--monitor-hz", ["nan", "1e12", "-1"]),
        ("play", play, "--port", [str(out), "/dev/null", "/etc/passwd", "maestro:" + str(out), "maestro:", ""]),
        ("analyse", ["analyse", video, "--regions", rg, "-o", str(out / "an"), "--no-plots", "-q"], "--show-offset",
         ["nan", "inf", "1e308", BIG]),
        ("analyse", ["analyse", video, "--regions", rg, "-o", str(out / "an"), "--no-plots", "-q"], "--scale",
         ["1e-9", "0", "2", "nan", "1e-300"]),
        ("analyse", ["analyse", video, "--regions", rg, "-o", str(out / "an"), "--no-plots", "-q"], "--fps",
         ["1e9", "1e-9", "nan", BIG]),
        ("analyse", ["analyse", video, "--regions", rg, "-o", str(out / "an"), "--no-plots", "-q"], "--max-lag-ms",
         ["1e308", "1e-300", "nan"]),
        ("analyse", ["analyse", video, "--regions", rg, "-o", str(out / "an"), "--no-plots", "-q"], "--window",
         ["nan:1", "1:nan", "5:1", "1e308:1e309", "a:b", ":"]),
        ("analyse", ["analyse", video, "--regions", rg, "-o", str(out / "an"), "--no-plots", "-q"], "--start", ["nan", "1e308"]),
        ("regions", ["regions", video, "-o", str(out / "g.png")], "--grid", ["0", "-5", "1", BIG, "1e3"]),
        ("regions", ["regions", video, "-o", str(out / "g.png")], "--frame", ["-1", "99999", BIG]),
        ("new", ["new", str(out / "nn.show"), "--audio", wav], "--rate", ["1e9", "nan", "1e-300", BIG]),
        ("edit", ["edit", str(out / "en.show"), "--new"], "--duration", ["1e9", "nan", BIG, "1e-300"]),
        ("servos-calibrate", ["servos", "calibrate", ok, "--port", "sim"], "--baud", ["0", "12345", BIG]),
        ("servos-calibrate", ["servos", "calibrate", ok, "--port", "sim"], "--fine", ["-5", BIG]),
        ("servos-calibrate", ["servos", "calibrate", ok, "--port", "sim"], "--sweep-s", ["1e308", "nan"]),
        ("servos-scan", ["servos", "scan"], "--port", [str(out), "/dev/null", "", "maestro:/nonexistent"]),
        ("servos-scan", ["servos", "scan", "--port", "sim"], "--baud", ["0", "12345", BIG, "-1"]),
        ("servos-monitor", ["servos", "monitor", "--port", "sim", "--once"], "--hz", ["nan", "1e308"]),
        ("servos-monitor", ["servos", "monitor", "--port", "sim", "--once"], "--ids", ["0-99999999", "1-" + BIG, "-5", "a"]),
        ("servos-set-id", ["servos", "set-id", "--port", "sim", "1"], "", [BIG, "-1", "253", "nan"]),
        ("servos-set-baud", ["servos", "set-baud", "--port", "sim", "--id", "1"], "", [BIG, "0", "12345", "-1", "nan"]),
        ("servos-sim", ["servos", "sim", "--once"], "--position", [BIG, "-99999", "99999"]),
        ("servos-sim", ["servos", "sim", "--once"], "--ids", ["0-99999999", "1-" + BIG]),
    ]
    for cmd, base, opt, values in table:
        for i, v in enumerate(values):
            # Each run writes its own files: cases run side by side.
            tag = f"{cmd}{opt}-{i}"
            own = [a.replace(str(out) + "/", f"{out}/{tag}.") if a.startswith(str(out) + "/") else a for a in base]
            argv = own + ([opt, v] if opt else [v])
            outputs = [Path(a) for a in own if a.startswith(str(out) + "/")]
            sub = cmd.startswith(("play", "servos", "edit"))
            yield Case(f"opt/{cmd}{opt}/{i}", argv, outputs=outputs, subprocess_only=sub, timeout=30)


def _tune_reports(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    """``tune --from``: reports that are not one, or not of this robot; the show is never written."""
    ok = str(fx["ok.show"])
    head = '{"format": "animatronic-video-report/1", "fps": 30, '
    lag = '"lag": {"M": {"string": "e", "component": "vy", "lag_ms": 120, "r": 0.99}}'
    reports = {
        "empty": "", "not-json": "{oops", "list": "[1, 2]", "other-format": '{"format": "x/1"}',
        "no-lags": head + '"regions": {}}', "nan-lag": head + '"lag": {"M": {"string": "e", "lag_ms": NaN, "r": 1}}}',
        "str-r": head + '"lag": {"M": {"string": "e", "lag_ms": 1, "r": "high"}}}',
        "no-string": head + '"lag": {"M": {"lag_ms": 1, "r": 1}}}', "other-robot": head + '"lag": {"HD": {"string": "x", "lag_ms": 1, "r": 1}}}',
        "fps-zero": '{"format": "animatronic-video-report/1", "fps": 0, ' + lag + "}",
        "fps-bool": '{"format": "animatronic-video-report/1", "fps": true, ' + lag + "}",
        "leads-str": head + lag + ', "leads_ms": {"e": "x"}}', "leads-list": head + lag + ', "leads_ms": [1]}',
        "leads-huge": head + lag + ', "leads_ms": {"bus": 1e308}}', "lag-huge": head + lag.replace("120", "1e300") + "}",
        "nested": "[" * 100000 + "]" * 100000, "binary": None,
    }
    for name, text in reports.items():
        d = folder / f"tune-{name}"
        d.mkdir(exist_ok=True)
        (d / "report.json").write_bytes(b"\x00\xff\xfe{" if text is None else text.encode("utf-8"))
        (d / "signals.csv").write_text("time_s,M_vy,pull_e_mm\n0,nan,1e308\n0,1,2\n", encoding="utf-8")
        yield Case(f"tune/{name}", ["tune", ok, "--from", str(d), "--write"], expect={0, 2} if name == "lag-huge" else {2})
    yield Case("tune/missing", ["tune", ok, "--from", str(folder / "nope")])
    (folder / "tune-none").mkdir(exist_ok=True)
    yield Case("tune/empty-folder", ["tune", ok, "--from", str(folder / "tune-none")])
    yield Case("tune/fifo", ["tune", ok, "--from", str(fx["fifo"])], timeout=20)
    yield Case("tune/zero", ["tune", ok, "--from", "/dev/zero"], timeout=20)
    yield Case("tune/show-fifo", ["tune", str(fx["fifo"]), "--from", str(folder / "tune-other-robot")], timeout=20)
    yield Case("tune/px-nan", ["tune", ok, "--from", str(folder / "tune-other-robot"), "--px-per-mm", "nan"])
    good = folder / "tune-good"
    good.mkdir(exist_ok=True)
    (good / "report.json").write_text(head + lag + "}", encoding="utf-8")
    for i, like in enumerate(["a", "=b", "a=", "a=a", "z=e", "a=e,a=b", "a=b,b=e", ",", "a=" + "e" * 5000]):
        yield Case(f"tune/like-{i}", ["tune", ok, "--from", str(good), "--like", like, "--write"])


def _messages(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    yield Case("msg/simulate-bunny", ["simulate", str(fx["bunny.show"]), "-o", str(out / "b.avi")], mentions="bunny.show",
               outputs=[out / "b.avi"])
    yield Case("msg/regen-set-newline", ["regen", str(fx["gen.show"]), "-n", "--set", "lead_ms=1\n[evil]\nx=1"])
    yield Case("msg/regen-set-nested", ["regen", str(fx["gen.show"]), "-n", "--set", "openness=" + nested(3000, "table")])
    yield Case("msg/regen-set-big", ["regen", str(fx["gen.show"]), "-n", "--set", "lead_ms=" + BIG])
    yield Case("msg/regen-set-huge", ["regen", str(fx["gen.show"]), "-n", "--set", "lead_ms=" + HUGE])
    rg = folder / "outside.regions.toml"
    rg.write_text('[regions.M]\nbox = [100000, 5, 10, 10]\n', encoding="utf-8")
    yield Case("msg/regions-outside", ["analyse", str(fx["head.avi"]), "--regions", str(rg), "-o", str(out / "ro"), "--no-plots"],
               mentions="regions.M.box", outputs=[out / "ro"])
    rg2 = folder / "big.regions.toml"
    rg2.write_text(f'[regions.M]\nbox = [{BIG}, 5, 10, 10]\n', encoding="utf-8")
    yield Case("msg/regions-bignum", ["regions", str(fx["head.avi"]), "--regions", str(rg2), "-o", str(out / "rb.png")],
               outputs=[out / "rb.png"], mentions="big.regions.toml")
    rg3 = folder / "size.regions.toml"
    rg3.write_text(f'size = [1, {BIG}]\n[regions.M]\nbox = [1, 5, 10, 10]\n', encoding="utf-8")
    yield Case("msg/regions-size-bignum", ["regions", str(fx["head.avi"]), "--regions", str(rg3), "-o", str(out / "rs.png")],
               outputs=[out / "rs.png"], mentions="size.regions.toml")
    rig = folder / "big.rig"
    rig.write_text(f'format = "animatronic-rig/1"\n[strings.a]\ntravel_mm = {BIG}\nstiffness_n_per_mm = 1\nmax_force_n = 1\nmax_speed_mm_s = 1\n')
    yield Case("msg/rig-bignum", ["rig", str(rig)], mentions="big.rig")
    rig3 = folder / "wide.rig"
    rig3.write_text('format = "animatronic-rig/1"\n' + "".join(
        f"[strings.s{i}]\ntravel_mm = 1\nstiffness_n_per_mm = 1\nmax_force_n = 1\nmax_speed_mm_s = 1\n" for i in range(5000)))
    wide = folder / "wide.show"
    wide.write_text(OK_SHOW.replace('rig = "head"', 'rig = "wide.rig"').replace("rate = 100", "rate = 100\nduration = 10")
                    .split("[channels.e]")[0])
    yield Case("msg/rig-5000-strings", ["render", str(wide), "-o", str(out / "wide.csv")], outputs=[out / "wide.csv"],
               mentions="wide.rig")
    rig4 = folder / "markup.rig"
    rig4.write_text('format = "animatronic-rig/1"\nname = "[/]"\ndescription = "[/b]"\n[strings."[/x]"]\ntravel_mm = 1\n'
                    'stiffness_n_per_mm = 1\nmax_force_n = 1\nmax_speed_mm_s = 1\ndescription = "[red]"\n')
    yield Case("msg/rig-markup", ["rig", str(rig4)], expect={0})
    rig2 = folder / "nest.rig"
    rig2.write_text('format = "animatronic-rig/1"\ndescription = ' + nested(3000, "array") + '\n')
    yield Case("msg/rig-nested", ["rig", str(rig2)], mentions="nest.rig")
    lab = folder / "bad-labels.txt"
    lab.write_text(f"0.0\t{BIG}\tAA1\n", encoding="utf-8")
    yield Case("msg/labels-bignum", ["features", str(fx["voice.wav"]), "-o", str(out / "lb.csv"), "--phonemes", str(lab)],
               outputs=[out / "lb.csv"])
    lab2 = folder / "nan-labels.txt"
    lab2.write_text("nan\tinf\tAA1\n", encoding="utf-8")
    yield Case("msg/labels-nan", ["features", str(fx["voice.wav"]), "-o", str(out / "ln.csv"), "--phonemes", str(lab2)],
               outputs=[out / "ln.csv"])
    yield Case("msg/calibrate-no-tty", ["servos", "calibrate", str(fx["ok.show"]), "--port", "sim"], subprocess_only=True, timeout=20)
    yield Case("msg/edit-no-tty", ["edit", str(fx["ok.show"])], subprocess_only=True, timeout=20)


def _odd_audio(folder: Path) -> dict[str, tuple[Path, set[int]]]:
    """Audio files a user really meets, and the exit statuses that keep the promise."""
    import soundfile as sf

    d = folder / "audio"
    d.mkdir(exist_ok=True)
    sr = 16000
    x = _speechlike(sr, 1.5)
    files: dict[str, tuple[Path, set[int]]] = {}

    def put(name: str, data, rate: int = sr, ok: set[int] | None = None, **kw) -> None:
        p = d / name
        if not p.exists():
            sf.write(p, data, rate, **kw)
        files[name] = (p, ok or {0})

    put("u8.wav", x, subtype="PCM_U8")
    put("s24.wav", x, subtype="PCM_24")
    put("s32.wav", x, subtype="PCM_32")
    put("f64.wav", x.astype(np.float64), subtype="DOUBLE")
    put("six-channels.wav", np.stack([x] * 6, 1))
    put("stereo-opposite.wav", np.stack([x, -x], 1))  # a channel wired backwards: the mix cancels
    put("flac-named.wav", x, format="FLAC")
    put("voice.flac", x)
    put("voice.ogg", x)
    put("voice.aiff", x)
    put("rf64.wav", x, format="RF64")
    put("one-sample.wav", x[:1])
    put("no-samples.wav", x[:0], ok={2})
    put("silence.wav", np.zeros(sr, np.float32))
    put("dc-offset.wav", (x + 0.4).astype(np.float32))
    put("clipped.wav", np.clip(x * 50, -1, 1))
    put("loud-float.wav", x * 1e30, subtype="FLOAT")
    put("denormal.wav", x * 1e-40, subtype="FLOAT")
    put("rate-100.wav", x[:200], 100, ok={2})
    put("rate-384k.wav", np.tile(x, 8), 384000, ok={2})
    put("rate-8k.wav", x[::2], 8000)
    s24 = (d / "s24.wav").read_bytes()
    for name, data in (("truncated.wav", s24[: len(s24) // 2]), ("header-only.wav", s24[:44]), ("empty.wav", b""),
                       ("text.wav", b"hello, I am not audio\n"), ("garbage.mp3", b"ID3\x03\x00\x00\x00\x00\x00\x00junk" * 10)):
        (d / name).write_bytes(data)
        files[name] = (d / name, {0} if name == "truncated.wav" else {2})
    import shutil

    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg:
        for name, ok in (("voice.mp3", {0}), ("voice.m4a", {2})):
            p = d / name
            if not p.exists():
                subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-i", str(d / "s24.wav"), str(p)], check=False)
            if p.exists():
                files[name] = (p, ok)
    return files


def _odd_audio_cases(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    for name, (p, ok) in _odd_audio(folder).items():
        stem = name.replace(".", "-")
        yield Case(f"odd-audio/{stem}/features", ["features", str(p), "-o", str(out / f"oa-{stem}.csv"), "--no-cache"],
                   expect=ok, outputs=[out / f"oa-{stem}.csv"], mentions=name if ok == {2} else None)
        yield Case(f"odd-audio/{stem}/new", ["new", str(out / f"oa-{stem}.show"), "--audio", str(p), "--no-cache"],
                   expect=ok, outputs=[out / f"oa-{stem}.show"], mentions=name if ok == {2} else None)
        show = p.parent / f"{stem}.show"
        show.write_text(OK_SHOW.replace("rate = 100", f'rate = 100\n\n[audio]\npath = "{name}"'), encoding="utf-8")
        yield Case(f"odd-audio/{stem}/check", ["check", str(show)], expect={0, 2})
        if ok == {0}:
            yield Case(f"odd-audio/{stem}/play", ["play", str(show), "--port", "sim", "--audio-device", "null", "-q"],
                       expect={0}, rest=True, subprocess_only=True, timeout=40)


def _audio(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    for name in ("nan.wav", "allnan.wav"):
        a = str(fx[name])
        stem = name.split(".")[0]
        exp = {0, 2} if name == "nan.wav" else {2}  # repaired with a warning, or refused
        yield Case(f"audio/{stem}/features", ["features", a, "-o", str(out / f"{stem}.csv"), "--no-cache"], expect=exp)
        yield Case(f"audio/{stem}/new", ["new", str(out / f"{stem}.show"), "--audio", a, "--no-cache"], expect=exp)
    yield Case("audio/nan/play", ["play", str(fx["nanaudio.show"]), "--audio-device", "null", "--port", "sim", "--end", "0.2", "-q"],
               expect={0, 2}, subprocess_only=True, rest=True)
    yield Case("audio/nan/info", ["info", str(fx["nanaudio.show"])], expect={0, 2})


def _signals(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    ok = str(fx["ok.show"])
    long = folder / "long.show"
    long.write_text(OK_SHOW.replace('rate = 100', "rate = 100\nduration = 30"), encoding="utf-8")
    for sig, code in ((signal.SIGHUP, 129), (signal.SIGTERM, 143), (signal.SIGINT, 130)):
        yield Case(f"signal/play-{sig.name}", ["play", str(long), "--port", "sim", "--audio-device", "null"],
                   expect={code}, signal=(1.5, int(sig)), rest=True, subprocess_only=True, timeout=30)
    yield Case("signal/play-noaudio-SIGHUP", ["play", str(long), "--port", "sim", "--no-audio"],
               expect={129}, signal=(1.5, int(signal.SIGHUP)), rest=True, subprocess_only=True, timeout=30)
    del ok
    # Every other long-running command, mid-work (Ctrl-C also during the final write).
    big = folder / "big.show"
    big.write_text(OK_SHOW.replace("rate = 100", "rate = 1000\nduration = 1400"), encoding="utf-8")
    minute = folder / "minute.show"
    minute.write_text(OK_SHOW.replace("rate = 100", "rate = 100\nduration = 60"), encoding="utf-8")
    long_wav = folder / "long-voice.wav"
    if not long_wav.exists():
        import soundfile as sf

        sf.write(long_wav, np.tile(_speechlike(), 40), 16000)  # 60 s
    jobs: list[tuple[str, list[str], list[Path], float]] = [
        ("render-csv", ["render", str(big), "-o", str(out / "sig.csv")], [out / "sig.csv"], 2.5),
        ("render-fseq", ["render", str(big), "-o", str(out / "sig.fseq")], [out / "sig.fseq"], 2.5),
        ("simulate", ["simulate", str(minute), "-o", str(out / "sig.mp4"), "--size", "640x480"],
         [out / "sig.mp4", out / "sig.regions.toml"], 4.0),
        ("features", ["features", str(long_wav), "-o", str(out / "sig-f.csv"), "--no-cache"], [out / "sig-f.csv"], 2.0),
        ("new", ["new", str(out / "sig-n.show"), "--audio", str(long_wav), "--no-cache"], [out / "sig-n.show"], 2.0),
        ("analyse", ["analyse", str(fx["head.avi"]), "--regions", str(fx["head.regions.toml"]), "-o", str(out / "sig-an"),
                     "--scale", "1"], [out / "sig-an"], 1.2),
    ]
    for name, argv, outputs, delay in jobs:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            code = 130 if sig == signal.SIGINT else 128 + sig
            yield Case(f"signal/{name}-{sig.name}", argv, expect={code, 0}, outputs=outputs, signal=(delay, int(sig)),
                       wait_for=None, subprocess_only=True, timeout=120)
    for name, argv in (("servos-monitor", ["servos", "monitor", "--port", "sim"]), ("servos-sim", ["servos", "sim"])):
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            # Ctrl-C is how these end (0; 130 if it lands before they are up); TERM/HUP stop them.
            expect = {0, 130} if sig == signal.SIGINT else {128 + sig}
            yield Case(f"signal/{name}-{sig.name}", argv, expect=expect, signal=(2.5, int(sig)), wait_for=None,
                       subprocess_only=True, timeout=30)


def _small_disks(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    """Every command that writes, onto a full disk and onto a read-only file system: exit 2,
    one line, nothing written, and a file saved in place left as it was."""
    ok, wav, video, rg = str(fx["ok.show"]), str(fx["voice.wav"]), str(fx["head.avi"]), str(fx["head.regions.toml"])
    for kind in ("full", "ro"):
        if kind not in fx:
            continue
        d = fx[kind]
        shows = [d / "ok.show", d / "gen.show", d / "long30.show"]
        table: list[tuple[str, list[str], list[Path]]] = [
            ("render-csv", ["render", str(d / "long30.show"), "-o", str(d / "r.csv")], [d / "r.csv"]),
            ("render-fseq", ["render", str(d / "long30.show"), "-o", str(d / "r.fseq")], [d / "r.fseq"]),
            ("render-here", ["render", ok, "-o", str(d / "r2.csv")], [d / "r2.csv"]),
            ("features", ["features", wav, "-o", str(d / "f.csv"), "--no-cache"], [d / "f.csv"]),
            ("features-plot", ["features", wav, "-o", str(out / f"{kind}-f.csv"), "--plot", str(d / "f.png"), "--no-cache"],
             [out / f"{kind}-f.csv", d / "f.png"]),
            ("new", ["new", str(d / "n.show"), "--audio", wav, "--no-cache"], [d / "n.show"]),
            ("new-plot", ["new", str(out / f"{kind}-n.show"), "--audio", wav, "--plot", str(d / "n.png"), "--no-cache"],
             [out / f"{kind}-n.show", d / "n.png"]),
            ("regen", ["regen", str(d / "gen.show"), "--set", "lead_ms=37", "--no-cache"], []),
            ("regen-plot", ["regen", str(fx["gen.show"]), "-n", "--plot", str(d / "rg.png")], [d / "rg.png"]),
            ("simulate", ["simulate", ok, "-o", str(d / "v.mp4"), "--size", "64x64", "--fps", "5"], [d / "v.mp4"]),
            ("simulate-regions", ["simulate", ok, "-o", str(out / f"{kind}-v.mp4"), "--size", "64x64", "--fps", "5",
                                  "--regions-out", str(d / "v.regions.toml")], [out / f"{kind}-v.mp4", d / "v.regions.toml"]),
            ("regions", ["regions", video, "-o", str(d / "g.png")], [d / "g.png"]),
            ("analyse", ["analyse", video, "--regions", rg, "-o", str(d / "an")], [d / "an"]),
            ("play-log", ["play", ok, "--port", "sim", "--no-audio", "--end", "0.3", "--log", str(d / "log.csv")],
             [d / "log.csv"]),
            ("edit-new", ["edit", str(d / "e.show"), "--new"], [d / "e.show"]),
        ]
        for name, argv, outputs in table:
            yield Case(f"disk/{kind}/{name}", argv, outputs=outputs, unchanged=shows,
                       subprocess_only=name.startswith(("play", "edit")), timeout=60)
        # The editor: an edit, ctrl+s (refused, said in a toast), quit without saving.
        yield Case(f"disk/{kind}/edit-save", ["edit", str(d / "ok.show"), "--no-audio", "--gestures", str(d / "gestures")],
                   expect={0}, unchanged=shows, keys=(b"\x1b[C", b"\x1b[C", b"k", b"\x13", CTRL_Q, b"d"),
                   subprocess_only=True, timeout=40)


def _unicode(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    """Names a user really types (accents, emoji, right-to-left text, combining marks), file
    names that are not UTF-8, terminals that cannot show them, a show saved as UTF-16."""
    d = folder / "uni"
    d.mkdir(exist_ok=True)
    (d / "vöice 😀.wav").write_bytes(fx["voice.wav"].read_bytes())
    names = ["jäw 😀", "\u05e4\u05d4 mouth", "e\u0301tage", "\u202egnp.exe", "zero\u200bwidth", "\U0001f468\u200d\U0001f469"]
    text = OK_SHOW.replace('title = "ok"', 'title = "Pi\u0301 — 日本語 \u202eRTL"').replace("rate = 100", 'rate = 100\n\n[audio]\npath = "vöice 😀.wav"')
    text = text.replace('name = "jaw"', f'name = "{names[0]}"') + "".join(
        f'\n[[tracks]]\nname = "{n}"\ncontrol = "nod"\nkeys = [[0.0, 0.0], [0.5, 0.2]]\n' for n in names[1:])
    show = d / "ünï 😀.show"
    show.write_text(text, encoding="utf-8")
    for enc in ("ascii", "latin-1", "utf-8"):
        env = {"PYTHONIOENCODING": enc}
        for cmd in ("info", "check"):
            yield Case(f"uni/{cmd}-{enc}", [cmd, str(show)], expect={0}, env=env, subprocess_only=True)
        yield Case(f"uni/render-{enc}", ["render", str(show), "-o", str(d / f"ö-{enc}.csv")], expect={0}, env=env,
                   subprocess_only=True)
        yield Case(f"uni/missing-{enc}", ["check", str(d / "nö 😀\u202e.show")], env=env, subprocess_only=True,
                   mentions="\\u202e.show: show file not found")
    # File names that are not UTF-8 (a copy from an old Windows or Latin-1 disk).
    raw = os.fsdecode(os.fsencode(str(d)) + b"/caf\xe9.show")
    Path(raw).write_text(OK_SHOW, encoding="utf-8")
    yield Case("uni/latin1-name-check", ["check", raw], expect={0})
    yield Case("uni/latin1-name-render", ["render", raw, "-o", os.fsdecode(os.fsencode(str(out)) + b"/caf\xe9.csv")], expect={0})
    yield Case("uni/latin1-name-missing", ["check", raw + "x"])
    yield Case("uni/latin1-name-ascii", ["info", raw], expect={0}, env={"PYTHONIOENCODING": "ascii"}, subprocess_only=True)
    # The same text in another encoding.
    for enc in ("utf-16", "utf-32", "utf-8-sig"):
        p = d / f"{enc}.show"
        p.write_bytes(OK_SHOW.encode(enc))
        yield Case(f"uni/file-{enc}", ["check", str(p)], expect={0} if enc == "utf-8-sig" else {2}, mentions=p.name)
    # Two track names that look the same (NFC and NFD): a warning or an error, never a crash.
    p = d / "nfd.show"
    p.write_text(OK_SHOW + '\n[[tracks]]\nname = "\u00e9"\ncontrol = "nod"\n\n[[tracks]]\nname = "e\u0301"\ncontrol = "tilt"\n',
                 encoding="utf-8")
    yield Case("uni/nfc-nfd-names", ["check", str(p)], expect={0, 2})


#: Keys on a terminal: escape, ctrl+p, ctrl+q, enter.
ESC, CTRL_P, CTRL_Q, ENTER = b"\x1b", b"\x10", b"\x11", b"\r"


def _interactive(folder: Path, fx: dict[str, Path], out: Path) -> Iterator[Case]:
    """The editor on a terminal, with the user's text full of Rich markup: a title, track
    names, a rig's names and descriptions, gesture names (``[/]`` raised MarkupError)."""
    d = folder / "tty"
    d.mkdir(exist_ok=True)
    gestures = d / "gestures"
    gestures.mkdir(exist_ok=True)
    (gestures / "odd.gesture").write_text('format = "animatronic-gesture/1"\nname = "[/]"\ndescription = "[bold]x[/] [/]"\n'
                                         '[parts]\njaw = [[0.0, 0.0], [0.5, 0.3]]\n', encoding="utf-8")
    rig = d / "markup.rig"
    rig.write_text('format = "animatronic-rig/1"\nname = "[/]"\ndescription = "[/b]"\n'
                   '[strings."[/x]"]\ntravel_mm = 4\nstiffness_n_per_mm = 1\nmax_force_n = 10\nmax_speed_mm_s = 100\n'
                   'description = "[red]"\n[controls."[/c]"]\nrange = [0, 1]\ndescription = "[/]"\npositive = { "[/x]" = 4 }\n',
                   encoding="utf-8")
    title = OK_SHOW.replace('title = "ok"', 'title = "[bold]T[/] [/]"').replace('name = "jaw"', 'name = "[/]"')
    # A key past the end: the warnings list names the track.
    title = title.replace("rate = 100", "rate = 100\nduration = 1.0").replace('[1.0, 0.0, "linear"]', '[1.5, 0.0, "linear"]')
    show = d / "markup.show"
    show.write_text(title + '\n[[tracks]]\nname = "[bold red]x"\ncontrol = "nod"\nkeys = [[0.2, 0.0], [0.8, 0.4]]\n',
                    encoding="utf-8")
    walk = (b"\x1b[B", b"\x1b[A", b".", b"?", ESC, b"w", ENTER, b"w", b"g", ESC, b"a", ESC, CTRL_P, b"ins", ESC,
            b"\x03",  # ctrl+c: copy (a toast with the track's name)
            b"X", CTRL_Q, b"d")
    yield Case("tty/edit-markup-show", ["edit", str(show), "--no-audio", "--gestures", str(gestures)], expect={0},
               keys=walk, subprocess_only=True, timeout=40)
    rshow = d / "markup-rig.show"
    rshow.write_text(OK_SHOW.replace('rig = "head"', 'rig = "markup.rig"').split("[bus]")[0]
                     + '[[tracks]]\nname = "[/x]"\nstring = "[/x]"\nkeys = [[0.0, 0.0], [0.5, 1.0]]\n'
                     + '[[tracks]]\nname = "c"\ncontrol = "[/c]"\nkeys = [[0.0, 0.0], [0.5, 1.0]]\n', encoding="utf-8")
    yield Case("tty/edit-markup-rig", ["edit", str(rshow), "--no-audio", "--gestures", str(gestures)], expect={0},
               keys=(b".", b"a", b"\x1b[B", ESC, b"g", ESC, CTRL_Q), subprocess_only=True, timeout=40)
    # Names at the limit of a folder entry: the save and the recovery file failed
    # ('file name too long'); a gesture folder named too long crashed the editor.
    longshow = d / ("n" * 245 + ".show")
    longshow.write_text(OK_SHOW, encoding="utf-8")
    yield Case("tty/edit-long-name-save", ["edit", str(longshow), "--no-audio", "--gestures", str(gestures)], expect={0},
               keys=(b"\x1b[C", b"\x1b[C", b"k", b"\x13", CTRL_Q), subprocess_only=True, timeout=40)
    yield Case("tty/edit-gestures-too-long", ["edit", str(fx["ok.show"]), "--no-audio", "--gestures", str(d / ("L" * 300))],
               expect={0}, keys=(b"g", ESC, CTRL_Q), subprocess_only=True, timeout=40)
    # Signals from outside (kill, timeout, a supervisor): unsaved edits to the recovery file.
    sig_show = d / "signal.show"
    sig_show.write_text(OK_SHOW, encoding="utf-8")
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        yield Case(f"tty/edit-{sig.name}", ["edit", str(sig_show), "--no-audio", "--gestures", str(gestures)],
                   expect={128 + sig}, keys=(b"\x1b[C", b"k"), signal=(1.0, int(sig)), unchanged=[sig_show],
                   subprocess_only=True, timeout=40)
        yield Case(f"tty/calibrate-{sig.name}", ["servos", "calibrate", str(sig_show), "--port", "sim", "--string", "e"],
                   expect={130, 128 + sig}, keys=(b"\x1b[A",), signal=(1.0, int(sig)), unchanged=[sig_show],
                   subprocess_only=True, timeout=40)
    # Wide characters (emoji, CJK, combining marks, RTL) in the names the timeline draws.
    wide = d / "wide.show"
    wide.write_text(OK_SHOW.replace('title = "ok"', 'title = "日本語 😀 \u05e9\u05dc\u05d5\u05dd"').replace('name = "jaw"', 'name = "口 😀 e\u0301\u200d"')
                    + '\n[[tracks]]\nname = "\u05e4\u05d4 \U0001f468\u200d\U0001f469\u200d\U0001f467"\ncontrol = "nod"\n'
                    'keys = [[0.0, 0.0], [0.5, 0.2]]\n', encoding="utf-8")
    yield Case("tty/edit-wide-names", ["edit", str(wide), "--no-audio", "--gestures", str(gestures)], expect={0},
               keys=(b"\x1b[B", b".", b"\r", b"\x7f\x7f\xe5\x8f\xa3\r", ESC, b"I", b"I", CTRL_Q, b"d"), subprocess_only=True,
               timeout=40)


# -- running --------------------------------------------------------------------------


def run_case(case: Case, *, cwd: Path | None = None, env: dict[str, str] | None = None) -> Outcome:
    """Run ``case`` in a fresh process and judge it."""
    for o in case.outputs:
        _remove(o)
    before = _contents(case.unchanged)
    if case.keys:
        out = _run_on_a_terminal(case, cwd=cwd, env=env)
    else:
        out = _run_plain(case, cwd=cwd, env=env)
    if _contents(case.unchanged) != before and "partial" not in out.failures:
        out.failures.append("partial")
    return out


def _contents(paths: list[Path]) -> list[bytes | None]:
    return [p.read_bytes() if p.exists() else None for p in paths]


def _run_plain(case: Case, *, cwd: Path | None, env: dict[str, str] | None) -> Outcome:
    cmd = [sys.executable, "-m", "animatronic", *case.argv]
    t0 = time.monotonic()
    if case.env:
        env = dict(env or os.environ, **case.env)
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE if case.env else subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=cwd, env=env, start_new_session=True, preexec_fn=_default_signals)
    status: int | None
    try:
        if case.signal is not None:
            delay, signum = case.signal
            _wait_playing(proc, delay, case.timeout, case.wait_for)
            os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=case.timeout)
        status = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        status = None
    seconds = time.monotonic() - t0
    text = err.decode("utf-8", "replace") if isinstance(err, bytes) else (err or "")
    if case.signal is not None:
        text = getattr(proc, "_early", "") + text
    return Outcome(case, status, text, seconds, judge(case, status, text))


def _run_on_a_terminal(case: Case, *, cwd: Path | None, env: dict[str, str] | None) -> Outcome:
    """Run an interactive case (the editor, calibrate) on a pseudo-terminal and type its keys."""
    import fcntl
    import pty
    import select
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 32, 120, 0, 0))

    def child() -> None:
        _default_signals()
        os.setsid()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "animatronic", *case.argv], stdin=slave, stdout=slave, stderr=slave,
                            cwd=cwd, env=dict(env or os.environ, TERM="xterm-256color"), preexec_fn=child, close_fds=True)
    os.close(slave)
    buf = bytearray()

    def read(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            r, _, _ = select.select([master], [], [], 0.05)
            if r:
                try:
                    chunk = os.read(master, 65536)
                except OSError:
                    return
                if not chunk:
                    return
                buf.extend(chunk)

    status: int | None = None
    try:
        # Drawn: the screen has been quiet for a moment after the first output.
        end = time.monotonic() + case.timeout
        while time.monotonic() < end and proc.poll() is None:
            n = len(buf)
            read(1.0)
            if buf and len(buf) == n:
                break
        for key in case.keys:
            if proc.poll() is not None:
                break
            try:
                os.write(master, key)
            except OSError:
                break
            read(0.3)
        if case.signal is not None and proc.poll() is None:
            read(case.signal[0])
            os.kill(proc.pid, case.signal[1])
        end = time.monotonic() + case.timeout
        while proc.poll() is None and time.monotonic() < end:
            read(0.2)
        status = proc.poll()
        read(0.2)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # its session: whatever it started too
            proc.wait()
        os.close(master)
    # What the terminal showed, without its escape sequences (a traceback is drawn in colour).
    text = re.sub(r"\x1b(\[[0-9;?<>=]*[ -/]*[@-~]|\][^\x07\x1b]*(\x07|\x1b\\)|[()][0-9A-Za-z]|[=>NOM78c])", "",
                  buf.decode("utf-8", "replace"))
    return Outcome(case, status, text, time.monotonic() - t0, judge(case, status, text))


def _default_signals() -> None:
    """A run starts with SIGINT and SIGHUP at their defaults, as from a terminal: a runner
    started under nohup or in the background would hand down 'ignored' (which play and
    calibrate rightly respect)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _wait_playing(proc: subprocess.Popen, delay: float, timeout: float, text: str | None = "playing ") -> None:
    """Read stderr until ``text`` (the 'playing' line), then wait ``delay`` s, reading on
    (keeps what was read)."""
    import select

    buf = b""
    end = time.monotonic() + timeout
    assert proc.stderr is not None
    fd = proc.stderr.fileno()
    want = text.encode() if text else b""
    while want not in buf and time.monotonic() < end and proc.poll() is None:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            buf += chunk
    end = time.monotonic() + delay
    while time.monotonic() < end and proc.poll() is None:  # keep the pipe drained
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            buf += chunk
    proc._early = buf.decode("utf-8", "replace")  # type: ignore[attr-defined]


#: Appended to the stderr of an in-process run that changed a file it must not.
CHANGED = "\n(hostile: a file that must stay as it was has changed)\n"


def judge(case: Case, status: int | None, stderr: str) -> list[str]:
    """What broke the promise in one run (empty: nothing)."""
    failures: list[str] = []
    if status is None:
        return ["hang"]
    if CHANGED in stderr:
        failures.append("partial")
    if "Traceback (most recent call last)" in stderr:
        failures.append("traceback")
    if status not in case.expect:
        failures.append("exit")
    if status != 0:
        for o in case.outputs:
            if o.exists() or (o.parent.exists() and any(o.parent.glob(f".{o.name}.*.tmp*"))):
                failures.append("partial")
                break
    if case.rest:
        if "NOT at rest" in stderr or ("stopped by" in stderr and "at rest" not in stderr):
            failures.append("not-at-rest")
        elif case.signal is not None and "at rest" not in stderr:
            failures.append("not-at-rest")
    if status == 2 and "traceback" not in failures:
        errors = [ln for ln in stderr.splitlines() if ln.startswith("animatronic: error:") or ln.startswith("usage:")]
        if not errors:
            failures.append("message")
        elif case.mentions and case.mentions not in stderr:
            failures.append("message")
    return failures


def _remove(p: Path) -> None:
    import shutil

    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    elif p.exists() or p.is_symlink():
        p.unlink()
    if p.parent.exists():
        for tmp in p.parent.glob(f".{p.name}.*.tmp*"):
            tmp.unlink()


def run_in_process(case: Case, main: Callable[[list[str]], int], capsys) -> tuple[int | None, str]:
    """Run ``case`` through ``main`` in this process; an exception is a traceback."""
    import traceback

    for o in case.outputs:
        _remove(o)
    before = _contents(case.unchanged)
    try:
        status = main(list(case.argv))
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else 2
    except BaseException:  # noqa: BLE001 - exactly what the promise forbids
        err = capsys.readouterr().err
        return 1, err + "Traceback (most recent call last)\n" + traceback.format_exc()
    err = capsys.readouterr().err
    if _contents(case.unchanged) != before:
        err += CHANGED
    return status, err


def summarise(outcomes: list[Outcome]) -> dict[str, int]:
    counts = {k: 0 for k in FAILURES}
    for o in outcomes:
        for f in set(o.failures):
            counts[f] += 1
    return counts


del math
