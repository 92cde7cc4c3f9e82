"""Issue 12's promise over a corpus of hostile inputs (see tests/hostile.py).

Bad input never gives a traceback: one line naming the file and the place, exit status 2,
nothing written; every playback exit at rest. The fast suite runs every case that can run
in this process, plus a sample of those that need their own process (special files,
signals, terminals); ``-m slow`` runs the whole corpus, each case in a fresh process.
"""

from __future__ import annotations

import os
import pty
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from animatronic.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hostile import OK_SHOW, build, judge, run_case, run_in_process  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    return folder, build(folder)


def _report(failed: list[tuple[str, list[str], str]]) -> str:
    lines = []
    for name, why, err in failed:
        tail = [ln for ln in err.strip().splitlines() if ln.strip()][-2:]
        lines.append(f"{name}: {', '.join(why)}: {' | '.join(t[:160] for t in tail)}")
    return "\n".join(lines)


@pytest.mark.parametrize("group", ["show/", "msg/", "opt/", "audio/", "special/", "out/", "tune/", "disk/"])
def test_in_process_cases_keep_the_promise(corpus, group, capsys, monkeypatch):
    folder, cases = corpus
    monkeypatch.chdir(folder)
    todo = [c for c in cases if c.name.startswith(group) and not c.subprocess_only]
    if group == "disk/" and not todo:
        pytest.skip("the full and read-only disks are tmpfs mounts: root only")
    assert todo, group
    failed = []
    for case in todo:
        status, err = run_in_process(case, main, capsys)
        why = judge(case, status, err)
        if why:
            failed.append((case.name, why, err))
    assert not failed, f"{len(failed)} of {len(todo)} broke the promise:\n" + _report(failed)


#: Cases that need a process of their own, one of each kind (the whole lot: -m slow).
SAMPLE = [
    "special/fifo_rig/check", "special/loop_audio/play", "special/regen-audio-fifo", "special/edit-audio-file-fifo",
    "out/render-self", "msg/calibrate-no-tty", "msg/edit-no-tty", "show/title-10mb/info", "show/comment-40mb/check",
    "tty/edit-markup-show", "disk/full/edit-save", "tty/edit-SIGINT",
]


@pytest.mark.realtime
def test_a_sample_of_the_subprocess_cases_keeps_the_promise(corpus):
    folder, cases = corpus
    by_name = {c.name: c for c in cases}
    env = dict(os.environ, COLUMNS="120")
    failed = []
    for name in SAMPLE:
        if name not in by_name:  # device nodes need root
            continue
        o = run_case(by_name[name], cwd=folder, env=env)
        if not o.ok:
            failed.append((name, o.failures, o.stderr))
    assert not failed, _report(failed)


@pytest.mark.slow
# 775 fresh processes (plus retries): 8–13 min on 2 cores, past the suite's 300 s per test.
@pytest.mark.timeout(3600)
def test_the_whole_corpus_in_fresh_processes(corpus):
    from concurrent.futures import ThreadPoolExecutor

    folder, cases = corpus
    env = dict(os.environ, COLUMNS="120")
    plain = [c for c in cases if c.signal is None]
    with ThreadPoolExecutor(max_workers=2) as pool:
        outcomes = list(pool.map(lambda c: run_case(c, cwd=folder, env=env), plain))
    outcomes += [run_case(c, cwd=folder, env=env) for c in cases if c.signal is not None]
    # The virtual bus runs on a pseudo-terminal in real time: on a loaded machine a set-up
    # write can time out (exit 1). A case counts as broken only if it fails twice, alone.
    again = [run_case(o.case, cwd=folder, env=env) for o in outcomes if not o.ok]
    failed = [(o.case.name, o.failures, o.stderr) for o in again if not o.ok]
    assert not failed, f"{len(failed)} of {len(outcomes)} broke the promise:\n" + _report(failed)


# -- a closed terminal ----------------------------------------------------------------------


def _on_a_terminal(argv: list[str], stderr_path: Path | None, cwd: Path, reap, *,
                   sighup: object = signal.SIG_DFL) -> tuple[subprocess.Popen, int]:
    """Start ``animatronic argv`` with a pseudo-terminal as its controlling terminal
    (stdin, stdout; stderr too, or to a file), SIGHUP as given (``SIG_IGN``: as under
    nohup); returns the process and the master side. ``reap`` is the fixture."""
    master, slave = pty.openpty()

    def become_session_leader() -> None:
        import fcntl
        import termios

        os.setsid()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)
        signal.signal(signal.SIGHUP, sighup)

    proc = subprocess.Popen(
        [sys.executable, "-m", "animatronic", *argv], stdin=slave, stdout=slave,
        stderr=slave if stderr_path is None else stderr_path.open("w"),
        cwd=cwd, preexec_fn=become_session_leader, close_fds=True,
    )
    reap(proc.pid)
    os.close(slave)
    return proc, master


def _wait_for(path: Path, text: str, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in path.read_text(encoding="utf-8", errors="replace"):
            return
        time.sleep(0.05)
    raise AssertionError(f"{text!r} never came: {path.read_text(errors='replace')[-500:]}")


@pytest.mark.realtime
def test_closing_the_terminal_ends_play_at_rest_with_the_report(tmp_path, reap):
    show = tmp_path / "long.show"
    show.write_text(OK_SHOW.replace("rate = 100", "rate = 100\nduration = 30"), encoding="utf-8")
    log, err = tmp_path / "frames.csv", tmp_path / "err.txt"
    proc, master = _on_a_terminal(["play", str(show), "--port", "sim", "--no-audio", "--log", str(log)], err, tmp_path, reap)
    try:
        _wait_for(err, "playing ")
        time.sleep(1.0)
        os.close(master)  # the terminal goes away: the kernel sends SIGHUP to its session
        status = proc.wait(timeout=30)
    finally:
        proc.kill()
    text = err.read_text(encoding="utf-8")
    assert status == 128 + signal.SIGHUP, text
    assert "stopped by SIGHUP; servos at rest" in text and "Traceback" not in text
    # The report and the log were written, and agree (the frames a loaded machine skipped
    # are in neither: count what was sent, not what one second should hold).
    m = re.search(r"frames sent: (\d+) of (\d+)", text)
    assert m and 0 < int(m[1]) <= int(m[2]), text
    assert log.exists() and len(log.read_text().splitlines()) == 1 + int(m[1])


@pytest.mark.realtime
def test_nohup_keeps_playing_after_sighup(tmp_path):
    show = tmp_path / "short.show"
    show.write_text(OK_SHOW, encoding="utf-8")
    proc = subprocess.Popen(
        [sys.executable, "-c", "import signal, sys; signal.signal(signal.SIGHUP, signal.SIG_IGN); "
         "from animatronic.cli import main; sys.exit(main(sys.argv[1:]))",
         "play", str(show), "--port", "sim", "--no-audio"],
        stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )
    time.sleep(2.0)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err  # ignored, as nohup asks: the show played to its end
    assert "stopped by" not in err


@pytest.mark.realtime
def test_sighup_during_a_save_leaves_no_temporary_file(tmp_path):
    """SIGTERM/SIGHUP unwind like Ctrl-C: the atomic writer removes its temporary file."""
    show = tmp_path / "long.show"
    show.write_text(OK_SHOW.replace("rate = 100", "rate = 1000\nduration = 1400"), encoding="utf-8")
    out = tmp_path / "big.csv"
    proc = subprocess.Popen([sys.executable, "-m", "animatronic", "render", str(show), "-o", str(out)],
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    end = time.monotonic() + 60
    while not list(tmp_path.glob(".big.csv.*.tmp")) and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.01)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the render finished before the signal")
    assert proc.returncode == 128 + signal.SIGHUP, err
    assert "animatronic: stopped by SIGHUP" in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".big.csv.*.tmp"))


#: Raises a signal inside a ctypes callback: llvmlite's object-cache hook (what numba runs
#: while it loads its cached kernels, the first second of `new` and `features`) and libc's
#: qsort comparator; then waits in ordinary code. Prints what stopped it, and whether the
#: callback ran to its end.
_IN_A_CALLBACK = """
import ctypes, signal, sys, time
import llvmlite.binding as llvm
from animatronic.cli import _stop_on_signals
from animatronic.errors import Stopped

llvm.initialize_native_target()
llvm.initialize_native_asmprinter()

def llvmlite_hook(sig, ran):
    ee = llvm.create_mcjit_compiler(llvm.parse_assembly("define i32 @f() {\\n ret i32 1\\n}"),
                                    llvm.Target.from_default_triple().create_target_machine())
    def notify(module, buf):
        signal.raise_signal(sig)
        ran.append("llvmlite")
    ee.set_object_cache(notify, lambda module: None)
    ee.finalize_object()

def qsort(sig, ran):
    def compare(a, b):
        signal.raise_signal(sig)
        ran.append("qsort")
        return a[0] - b[0]
    cmp = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))(compare)
    ctypes.CDLL(None).qsort((ctypes.c_int * 2)(2, 1), 2, ctypes.sizeof(ctypes.c_int), cmp)

for where in (llvmlite_hook, qsort):
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        ran = []
        try:
            with _stop_on_signals():
                where(sig, ran)
                ran.append("returned")
                end = time.monotonic() + 2
                while time.monotonic() < end:
                    time.sleep(0.001)
            print(where.__name__, sig.name, "not stopped", *ran)
        except KeyboardInterrupt:
            print(where.__name__, sig.name, "KeyboardInterrupt", *ran)
        except Stopped as exc:
            print(where.__name__, sig.name, signal.Signals(exc.signum).name, *ran)
"""


def test_a_signal_inside_a_ctypes_callback_stops_the_command_after_it():
    """A signal raised inside a ctypes callback is dropped by Python ("Exception ignored on
    calling ctypes callback function"): numba loading its kernels made `new`/`features`
    finish and exit 0 after a SIGHUP, or crash (SIGSEGV, once in 60 runs). The stop is put
    off until the callback has returned and then raised."""
    proc = subprocess.run([sys.executable, "-c", _IN_A_CALLBACK], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Exception ignored" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines == [
        # llvmlite's hook is left alone (it ran to its end: nothing half-loaded)...
        "llvmlite_hook SIGINT KeyboardInterrupt llvmlite returned",
        "llvmlite_hook SIGTERM SIGTERM llvmlite returned",
        "llvmlite_hook SIGHUP SIGHUP llvmlite returned",
        # ...any other callback is cut short where the signal landed, and stopped after.
        "qsort SIGINT KeyboardInterrupt returned",
        "qsort SIGTERM SIGTERM returned",
        "qsort SIGHUP SIGHUP returned",
    ], proc.stdout


def test_a_killed_save_leaves_a_temporary_file_that_the_next_save_removes(tmp_path):
    from animatronic.fileio import atomic_write_text

    target = tmp_path / "x.show"
    code = ("import os, sys\nfrom animatronic.fileio import atomic_write\n"
            f"with atomic_write({str(target)!r}, 'w') as fh:\n    fh.write('half')\n    fh.flush()\n    os._exit(9)\n")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 9  # killed mid-save: no clean-up ran
    stale = list(tmp_path.glob(".x.show.*.tmp"))
    assert len(stale) == 1 and not target.exists()
    atomic_write_text(target, "whole\n")
    assert target.read_text() == "whole\n"
    assert not list(tmp_path.glob(".x.show.*.tmp"))


def test_a_killed_videos_temporary_file_is_removed_by_the_next_video(tmp_path):
    """A video is written by OpenCV to ``.NAME.XXXXXXXX.tmp.mp4`` (the suffix picks the
    container); a killed `simulate` left it for good, unlike a show's ``.tmp``."""
    import numpy as np

    from animatronic.analysis.video import video_writer

    target = tmp_path / "v.avi"
    code = ("import os, numpy as np\nfrom animatronic.analysis.video import video_writer\n"
            f"with video_writer({str(target)!r}, fps=10, size=(64, 48)) as w:\n"
            "    w.write(np.zeros((48, 64, 3), np.uint8))\n    os._exit(9)\n")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 9
    stale = list(tmp_path.glob(".v.avi.*.tmp.avi"))
    assert len(stale) == 1 and not target.exists()
    with video_writer(target, fps=10, size=(64, 48)) as w:
        assert not stale[0].exists()  # gone before the new one is written
        w.write(np.zeros((48, 64, 3), np.uint8))
    assert target.stat().st_size > 0 and [p.name for p in tmp_path.iterdir()] == ["v.avi"]
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()  # not mkstemp's 0600
    # Written, waiting for the command's other outputs: still locked, no leftover to others.
    from animatronic.fileio import all_or_nothing

    with all_or_nothing():
        with video_writer(target, fps=10, size=(64, 48)) as w:
            w.write(np.full((48, 64, 3), 255, np.uint8))
        sweep = subprocess.run([sys.executable, "-c", "from animatronic.fileio import remove_stale_temporaries as r; "
                                f"print(len(r({str(target)!r})))"], capture_output=True, text=True)
        assert sweep.stdout.strip() == "0", sweep.stderr
        assert len(list(tmp_path.glob(".v.avi.*.tmp.avi"))) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["v.avi"]


@pytest.mark.skipif(os.geteuid() != 0 or sys.platform != "linux", reason="mounts a tmpfs: root only")
def test_the_disks_of_a_killed_corpus_run_are_unmounted_by_the_next(tmp_path):
    from hostile import _me, unmount_stale_disks

    dead = subprocess.run([sys.executable, "-c", "import os, sys; sys.path.insert(0, 'tests'); "
                           "from hostile import _me; print(_me())"], capture_output=True, text=True, cwd=ROOT)
    owners = {"killed": dead.stdout.strip(), "running": _me()}
    points = {}
    for run, owner in owners.items():
        point = tmp_path / run / "hostile0" / "full"
        point.mkdir(parents=True)
        assert subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(point)]).returncode == 0
        (point.parent / ".full.owner").write_text(owner, encoding="ascii")
        points[run] = point
    try:
        assert str(points["killed"]) in unmount_stale_disks()
        assert not os.path.ismount(points["killed"]) and os.path.ismount(points["running"])
    finally:
        for point in points.values():
            subprocess.run(["umount", "-l", str(point)], capture_output=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_save_in_progress_elsewhere_is_left_alone(tmp_path):
    """The temporary file of a save that is still running is locked: not a leftover."""
    from animatronic.fileio import atomic_write, remove_stale_temporaries

    target = tmp_path / "x.show"
    with atomic_write(target, "w") as fh:
        fh.write("in progress")
        fh.flush()
        child = subprocess.run(
            [sys.executable, "-c", f"from animatronic.fileio import remove_stale_temporaries as r; print(len(r({str(target)!r})))"],
            capture_output=True, text=True,
        )
        assert child.stdout.strip() == "0"
        assert len(list(tmp_path.glob(".x.show.*.tmp"))) == 1
    assert target.read_text() == "in progress" and remove_stale_temporaries(target) == []


def _read_until(master: int, text: bytes, timeout: float = 40.0) -> bytes:
    import select

    buf = b""
    end = time.monotonic() + timeout
    while text not in buf and time.monotonic() < end:
        r, _, _ = select.select([master], [], [], 0.2)
        if r:
            try:
                buf += os.read(master, 65536)
            except OSError:
                break
    return buf


JAW_OPEN = OK_SHOW.replace("rate = 100", "rate = 100\nduration = 30").replace(
    '[0.0, 0.0, "linear"],\n  [0.5, 1.0, "linear"],\n  [1.0, 0.0, "linear"],', '[0.0, 1.0, "linear"],\n  [30.0, 1.0, "linear"],')


@pytest.mark.realtime
def test_closing_the_terminal_ends_the_live_editor_with_the_servos_at_rest(tmp_path, reap):
    from animatronic.servo.sim import VirtualBus

    show = tmp_path / "t.show"
    show.write_text(JAW_OPEN, encoding="utf-8")
    with VirtualBus(range(1, 10), positions={i: 2048 for i in range(1, 10)}) as vb:
        proc, master = _on_a_terminal(["edit", str(show), "--port", vb.port, "--no-audio"], None, tmp_path, reap)
        try:
            assert _read_until(master, b"jaw"), "the editor never drew"
            time.sleep(1.0)
            os.write(master, b" ")  # play: the jaw opens (string e, servo 5)
            end = time.monotonic() + 20
            while vb.snapshot()[5]["goal"] < 2100 and time.monotonic() < end:
                _read_until(master, b"\x00", timeout=0.2)
            assert vb.snapshot()[5]["goal"] >= 2100, vb.snapshot()[5]
            os.close(master)  # the terminal goes away: SIGHUP
            status = proc.wait(timeout=40)
        finally:
            proc.kill()
        goals = {i: s["goal"] for i, s in vb.snapshot().items()}
    assert status == 128 + signal.SIGHUP
    assert goals[5] == 2048, goals  # eased back to rest (zero pull), torque left on
    assert show.read_text(encoding="utf-8") == JAW_OPEN


@pytest.mark.realtime
@pytest.mark.parametrize("sighup", [signal.SIG_DFL, signal.SIG_IGN], ids=["sighup", "no-sighup"])
def test_closing_the_terminal_ends_calibration_at_rest_and_leaves_the_show(tmp_path, reap, sighup):
    from animatronic.servo.sim import VirtualBus

    show = tmp_path / "t.show"
    show.write_text(OK_SHOW, encoding="utf-8")
    with VirtualBus(range(1, 10), positions={i: 2048 for i in range(1, 10)}) as vb:
        proc, master = _on_a_terminal(["servos", "calibrate", str(show), "--port", vb.port, "--string", "e"], None, tmp_path, reap,
                                      sighup=sighup)
        try:
            assert _read_until(master, b"taut"), "the calibration screen never drew"
            time.sleep(0.5)
            os.write(master, b"\x1b[A")  # jog up (coarse): the servo leaves where it was
            end = time.monotonic() + 20
            while vb.snapshot()[5]["goal"] == 2048 and time.monotonic() < end:
                _read_until(master, b"\x00", timeout=0.2)
            assert vb.snapshot()[5]["goal"] != 2048
            os.close(master)
            status = proc.wait(timeout=40)
        finally:
            proc.kill()
        goal = vb.snapshot()[5]["goal"]
    assert status == 130  # interrupted: nothing written
    assert goal == 2048  # back where it was
    assert show.read_text(encoding="utf-8") == OK_SHOW


@pytest.mark.realtime
# SIG_IGN: no SIGHUP comes (nohup; a killed tmux). A hung-up terminal reads as end of file:
# the editor used to spin on it at 44 % CPU for good, its edits in no recovery file.
@pytest.mark.parametrize("sighup", [signal.SIG_DFL, signal.SIG_IGN], ids=["sighup", "no-sighup"])
def test_closing_the_terminal_keeps_the_editors_unsaved_edits(tmp_path, reap, sighup):
    show = tmp_path / "t.show"
    show.write_text(OK_SHOW, encoding="utf-8")
    proc, master = _on_a_terminal(["edit", str(show), "--no-audio"], None, tmp_path, reap, sighup=sighup)
    try:
        assert _read_until(master, b"jaw"), "the editor never drew"
        time.sleep(1.0)
        os.write(master, b"\x1b[C\x1b[C\x1b[C")  # move the playhead off the first key
        time.sleep(0.5)
        os.write(master, b"k")  # add a key there: an unsaved edit
        time.sleep(1.5)
        os.close(master)
        status = proc.wait(timeout=40)
    finally:
        proc.kill()
    assert status == 128 + signal.SIGHUP
    assert show.read_text(encoding="utf-8") == OK_SHOW  # not saved behind the user's back
    assert (tmp_path / ".t.show.recovery").exists()  # offered at the next 'animatronic edit'


def test_names_with_line_breaks_or_escapes_cannot_split_the_error_line(tmp_path, capsys):
    name = tmp_path / "two\nlines\x1b[2J.show"
    assert main(["check", str(name)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "two\\nlines\\x1b[2J.show: show file not found" in err
    show = tmp_path / "t.show"
    show.write_text(OK_SHOW.replace('name = "jaw"', 'name = "a\\nb\\u001b[31m"').replace("[0.5, 1.0,", "[0.01, 1.0,"), encoding="utf-8")
    assert main(["check", str(show)]) == 0
    err = capsys.readouterr().err
    warnings = [ln for ln in err.splitlines() if ln]
    assert warnings and all(ln.startswith("warning: ") for ln in warnings), err  # too fast: one line each
    assert "\x1b" not in err


def test_a_commands_outputs_are_written_all_or_none(tmp_path):
    """A CSV then its plot on a full disk left the CSV: inside all_or_nothing the renames
    wait for the end, and a failure removes every temporary file."""
    from animatronic.errors import UserError
    from animatronic.fileio import all_or_nothing, atomic_write, atomic_write_text

    a, b, c = tmp_path / "a.csv", tmp_path / "b.png", tmp_path / "c.txt"
    a.write_text("old\n")
    with pytest.raises(UserError, match="disk full"):
        with all_or_nothing():
            atomic_write_text(a, "new\n")
            assert a.read_text() == "old\n"  # not yet
            with atomic_write(b) as fh:
                fh.write(b"half")
                raise UserError("disk full")
    assert a.read_text() == "old\n" and not b.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
    with all_or_nothing():
        atomic_write_text(a, "new\n")
        try:
            with all_or_nothing():  # a nested block that fails takes only its own writes with it
                atomic_write_text(c, "c\n")
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            pass
        atomic_write_text(b, "png\n")
    assert a.read_text() == "new\n" and b.read_text() == "png\n" and not c.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.png"]


def test_a_show_named_up_to_the_limit_saves_and_keeps_its_recovery_file(tmp_path):
    """A 250-byte show name opened, but its save failed ('file name too long': the
    temporary sibling did not fit in 255 bytes) and so did its recovery file."""
    from animatronic.fileio import atomic_write_text, remove_stale_temporaries
    from animatronic.show import load_show, save_show
    from animatronic.tui.recovery import read_recovery, recovery_files, recovery_path, write_recovery

    path = tmp_path / ("n" * 245 + ".show")
    path.write_text(OK_SHOW, encoding="utf-8")
    show, rig = load_show(path)
    show.title = "changed"
    save_show(show, path)
    assert load_show(path)[0].title == "changed" and sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    rp = write_recovery(show, path)
    assert rp == recovery_path(path) and len(rp.name.encode()) <= 220 and rp.exists()
    assert recovery_files(path) == [rp] and read_recovery(path, rig).show.title == "changed"
    # Two long names that share their start keep their temporary files apart.
    other = tmp_path / ("n" * 245 + ".csv")
    atomic_write_text(other, "x\n")
    assert remove_stale_temporaries(path) == [] and other.read_text() == "x\n"
    # A name in a folder named too long is "not there", never an OSError.
    deep = tmp_path / ("L" * 300) / "x.show"
    assert main(["check", str(deep)]) == 2


def test_a_save_through_a_symlink_updates_the_file_it_names(tmp_path):
    """current.show -> v3.show: saving replaced the link by a file and left v3.show as it
    was (the edits were in a file the user did not think they were in)."""
    from animatronic.show import load_show, save_show

    (tmp_path / "v3.show").write_text(OK_SHOW, encoding="utf-8")
    link = tmp_path / "current.show"
    link.symlink_to("v3.show")
    show, _ = load_show(link)
    show.title = "edited"
    save_show(show, link)
    assert link.is_symlink() and load_show(tmp_path / "v3.show")[0].title == "edited"
    # An output through a link that names no file yet creates that file; the link stays.
    out = tmp_path / "latest.csv"
    out.symlink_to("renders/today.csv")
    (tmp_path / "renders").mkdir()
    assert main(["render", str(link), "-o", str(out), "-q"]) == 0
    assert out.is_symlink() and (tmp_path / "renders" / "today.csv").read_text().startswith("time_s,")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["current.show", "latest.csv", "renders", "v3.show"]
