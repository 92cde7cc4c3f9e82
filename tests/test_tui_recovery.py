"""Recovery never loses work (issue 11, bug 1).

After a crash the recovery file and the offer to restore it stay until the user answers;
"Not now" keeps the file (and this session's own edits go to a file of their own); only a
save, an explicit discard or a clean quit removes a file, and only its own.

The Pilot tests check the logic with the app's exit standing in for the crash (the app's
exit path never touches recovery files); the slow test kills a real editor in tmux with
SIGKILL and opens it again, as a user would.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from animatronic.show import load_show
from animatronic.tui.recovery import RecoveryKeeper, read_recovery, recovery_files, recovery_path
from animatronic.tui.screens import QuitScreen, RecoveryScreen
from conftest import _running
from test_tui_app import SIZE, aio, keys_of, make_app, settle, show_path, state  # noqa: F401 - fixture

ROOT = Path(__file__).resolve().parent.parent


async def crash_with_edits(path: Path) -> list:
    """Open the editor, edit, let the recovery file be written, then die without cleanup."""
    app = make_app(path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press(*["right"] * 5, "k", "shift+up")
        await pilot.pause(0.2)
        app.recovery.flush()
        assert recovery_path(path).exists()
        edited = state(app)
        app.exit()  # no save, no quit dialog: as after kill -9
    return edited


async def offered(pilot) -> None:
    """Wait for the editor to open and offer a recovery file."""
    await settle(pilot)
    await pilot.pause(0.3)
    assert isinstance(pilot.app.screen, RecoveryScreen)


@aio
async def test_recovery_file_and_offer_survive_a_restart_and_not_now(show_path: Path) -> None:
    original = show_path.read_text()
    edited = await crash_with_edits(show_path)
    rp = recovery_path(show_path)
    saved = rp.read_bytes()

    app = make_app(show_path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        # Wait many recovery periods: nothing may touch the file while the offer is up.
        await pilot.pause(1.0)
        assert isinstance(app.screen, RecoveryScreen)
        assert rp.read_bytes() == saved
        await pilot.press("k")  # Not now
        await pilot.pause(0.5)
        assert not isinstance(app.screen, RecoveryScreen)
        assert rp.read_bytes() == saved and not app.editor.dirty
        # Edits of this session go to a file of their own, beside the kept one.
        await pilot.press("down", "k", "shift+down")
        await pilot.pause(0.3)
        app.recovery.flush()
        assert rp.read_bytes() == saved
        own = recovery_path(show_path, 2)
        assert own.exists() and app.recovery.own == own
        # A clean quit after undoing removes this session's file only.
        await pilot.press("ctrl+z", "ctrl+z")
        await pilot.press("q")
        await pilot.pause()
    assert not app.is_running
    assert rp.read_bytes() == saved and not own.exists()
    assert show_path.read_text() == original

    # Offered again; restored; undoing the restore is back to "not modified"; save.
    app = make_app(show_path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await offered(pilot)
        await pilot.press("r")
        await pilot.pause()
        assert state(app) == edited and app.editor.dirty and "modified" in app.sub_title
        await pilot.press("ctrl+z")
        assert not app.editor.dirty and "modified" not in app.sub_title
        await pilot.pause(0.3)
        app.recovery.flush()
        assert rp.read_bytes() == saved  # the restored file is kept though the show is clean
        await pilot.press("ctrl+y", "ctrl+s")
        app.recovery.flush()
        assert not rp.exists() and recovery_files(show_path) == []
    assert load_show(show_path)[0].tracks == app.show.tracks
    assert [k[0] for k in keys_of(app, 0)] == [0.0, 0.25, 1.0, 2.0]


@aio
async def test_only_an_explicit_discard_or_quit_removes_the_file(show_path: Path) -> None:
    await crash_with_edits(show_path)
    rp = recovery_path(show_path)
    # Escape on the offer is "not now" too.
    app = make_app(show_path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await offered(pilot)
        await pilot.press("escape")
        await pilot.pause(0.3)
        assert rp.exists()
        # Quit without saving this session's edits: the found file stays.
        await pilot.press("k", "shift+up", "q")
        assert isinstance(app.screen, QuitScreen)
        await pilot.press("d")
        await pilot.pause()
    assert rp.exists() and not recovery_path(show_path, 2).exists()

    app = make_app(show_path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await offered(pilot)
        await pilot.press("d")  # discard, on purpose
        await pilot.pause()
        app.recovery.flush()
        assert not rp.exists()


@aio
async def test_a_save_removes_the_sessions_own_file(show_path: Path) -> None:
    app = make_app(show_path, recovery_delay=0.05)
    async with app.run_test(size=SIZE) as pilot:
        await settle(pilot)
        await pilot.press("k", "shift+up")
        await pilot.pause(0.3)
        app.recovery.flush()
        assert recovery_path(show_path).exists()
        await pilot.press("ctrl+s")
        app.recovery.flush()
        assert not recovery_path(show_path).exists()
        # An edit made right before the end is written on the way out, even without a pause.
        await pilot.press("right", "k", "shift+up")
        app.exit()
    assert read_recovery(show_path, app.editor.rig).show.tracks == app.show.tracks


def test_keeper_writes_newest_only_and_never_over_found_files(tmp_path: Path, simple_show: Path) -> None:
    show, rig = load_show(simple_show)
    found = recovery_path(simple_show)
    found.write_text("kept by the user\n")
    keeper = RecoveryKeeper(simple_show)
    try:
        from animatronic.tui.edits import ShowEditor

        ed = ShowEditor(show, rig)
        import dataclasses

        for i in range(20):
            ed.add_key(0, 0.1 + 0.01 * i, 0.5)
            keeper.write(dataclasses.replace(show, tracks=list(show.tracks)))
        assert keeper.flush()
        assert found.read_text() == "kept by the user\n"
        own = recovery_path(simple_show, 2)
        assert keeper.own == own and read_recovery(simple_show, rig, own).show.tracks == show.tracks
        assert len(keeper.write_seconds) < 20  # waiting writes were merged
        keeper.drop()
        keeper.flush()
        assert not own.exists() and found.exists()
        assert recovery_files(simple_show) == [found]
    finally:
        keeper.close()


# -- the real thing: kill -9 in a terminal ---------------------------------------------------------


class Tmux:
    """An editor in a detached tmux session of its own (private server socket)."""

    def __init__(self, name: str, cwd: Path, reap, size: tuple[int, int] = (120, 34)) -> None:
        self.sock = f"anim-test-{name}-{os.getpid()}"
        self.name = name
        self.cwd = cwd
        self.size = size
        self.reap = reap  # the fixture: the pane's process group is killed after the test

    def tmux(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.sock, *args], check=True, capture_output=True, text=True).stdout

    def start(self, command: str) -> None:
        w, h = self.size
        self.tmux("new-session", "-d", "-s", self.name, "-x", str(w), "-y", str(h), "-c", str(self.cwd), command)
        self.reap(self.pane_pid())

    def screen(self) -> str:
        return self.tmux("capture-pane", "-p", "-t", self.name)

    def keys(self, *keys: str) -> None:
        for k in keys:
            self.tmux("send-keys", "-t", self.name, k)
            time.sleep(0.15)

    def pane_pid(self) -> int:
        return int(self.tmux("display-message", "-p", "-t", self.name, "#{pane_pid}").strip())

    def wait_for(self, text: str, timeout: float = 60.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s = self.screen()
            if text in s:
                return s
            time.sleep(0.2)
        raise AssertionError(f"{text!r} never appeared on the screen:\n{self.screen()}")

    def kill(self) -> None:
        subprocess.run(["tmux", "-L", self.sock, "kill-server"], capture_output=True)


def _ends(pid: int, why: str) -> None:
    """Wait for ``pid`` to end: the terminal watch's grace is 15 s; loaded machines get more."""
    end = time.monotonic() + 40
    while _running(pid) and time.monotonic() < end:
        time.sleep(0.1)
    assert not _running(pid), why


@pytest.mark.slow
@pytest.mark.realtime
@pytest.mark.skipif(shutil.which("tmux") is None, reason="needs tmux (setup.sh installs it)")
def test_kill_minus_9_then_reopen_offers_the_edits(show_path: Path, reap) -> None:
    exe = Path(sys.executable).with_name("animatronic")
    cmd = f"exec {exe} edit {show_path.name} --no-audio"
    rp = recovery_path(show_path)
    t = Tmux("crash", show_path.parent, reap)
    try:
        t.start(cmd)
        t.wait_for("pilot test")
        t.wait_for("3 keys")
        t.keys("Right", "Right", "Right", "k", "S-Up")
        t.wait_for("modified")
        end = time.monotonic() + 30
        while not rp.exists() and time.monotonic() < end:
            time.sleep(0.1)
        assert rp.exists(), "the recovery file was not written"
        time.sleep(0.5)
        os.kill(t.pane_pid(), signal.SIGKILL)  # the pane runs the editor itself (exec)
        saved = rp.read_bytes()
        t.kill()

        t = Tmux("reopen", show_path.parent, reap)
        t.start(cmd)
        editor = t.pane_pid()
        t.wait_for("were recovered")
        time.sleep(4.0)  # the file used to vanish ≈ 3 s after a restart
        screen = t.screen()
        assert "were recovered" in screen and "Not now" in screen
        assert rp.read_bytes() == saved
        t.keys("k")
        time.sleep(2.0)
        assert rp.read_bytes() == saved
        t.keys("q")
        time.sleep(1.5)
        assert rp.read_bytes() == saved

        # q quits (nothing to save); its terminal goes with the tmux server meanwhile: the
        # editor must end either way (one spun for 1.5 h; one whose q raced the kill hung in
        # the interpreter's shutdown, waiting on Textual's threads).
        t.kill()
        _ends(editor, "the editor outlived its terminal (q as the terminal went)")
        t = Tmux("restore", show_path.parent, reap)
        t.start(cmd)
        t.wait_for("were recovered")
        t.keys("r")
        t.wait_for("modified")
        t.keys("C-s")
        end = time.monotonic() + 20
        while rp.exists() and time.monotonic() < end:
            time.sleep(0.1)
        assert not rp.exists()
        assert len(load_show(show_path)[0].tracks[0].keys) == 4
        editor = t.pane_pid()
        t.kill()  # the editor running, idle: the terminal watch ends it
        _ends(editor, "the editor outlived its terminal")
    finally:
        t.kill()

