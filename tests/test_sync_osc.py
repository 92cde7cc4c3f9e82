"""OSC control: the server's parsing and replies (in-process, loopback), and ``play --osc``
driven like a show controller drives it."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pythonosc.osc_message import OscMessage
from pythonosc.osc_message_builder import OscMessageBuilder

from animatronic.servo.sim import VirtualBus
from animatronic.sync.osc import OscServer
from playhelp import IDS, REST, write_show

ROOT = Path(__file__).resolve().parent.parent


class Client:
    def __init__(self, port: int) -> None:
        self.port = port
        self.s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.s.bind(("127.0.0.1", 0))
        self.s.settimeout(10)

    def ask(self, address: str, *args) -> tuple[str, list]:
        b = OscMessageBuilder(address=address)
        for a in args:
            b.add_arg(a)
        self.s.sendto(b.build().dgram, ("127.0.0.1", self.port))
        m = OscMessage(self.s.recv(4096))
        return m.address, list(m.params)


def test_server_answers_queries_and_queues_commands_and_refuses_the_rest():
    server = OscServer(0, lambda: ("idle", 1.5, "t.show", 4.0), host="127.0.0.1").start()
    try:
        c = Client(server.port)
        assert c.ask("/animatronic/status") == ("/animatronic/status", ["idle", 1.5, "t.show", 4.0])
        assert c.ask("/animatronic/position") == ("/animatronic/position", [1.5])
        assert c.ask("/animatronic/state") == ("/animatronic/state", ["idle"])
        for address, args, why in [
            ("/animatronic/jump", (), "unknown command 'jump'"),
            ("/other/play", (), "unknown address '/other/play'"),
            ("/animatronic/seek", (), "takes 1 argument (float), got 0"),
            ("/animatronic/seek", ("soon",), "needs a float, got 'soon'"),
            ("/animatronic/seek", (float("nan"),), "is not a usable time"),
            ("/animatronic/stop", (1,), "takes 0 arguments, got 1"),
        ]:
            addr, params = c.ask(address, *args)
            assert addr == "/animatronic/error" and params[0] == address and why in params[1], params
        c.s.sendto(OscMessageBuilder(address="/animatronic/seek").build().dgram[:5], ("127.0.0.1", server.port))  # garbage
        b = OscMessageBuilder(address="/animatronic/seek")
        b.add_arg(2)  # an int is a time too
        c.s.sendto(b.build().dgram, ("127.0.0.1", server.port))
        cmd = server.commands.get(timeout=5)
        assert (cmd.name, cmd.args) == ("seek", (2.0,)) and cmd.reply_to == c.s.getsockname()
    finally:
        server.close()


@pytest.mark.realtime
def test_play_osc_takes_cues_and_answers_every_one(tmp_path):
    show = write_show(tmp_path, 3.0, audio=False)
    write_show(tmp_path, 1.0, audio=False, name="short.show")
    with VirtualBus(IDS) as vb:
        proc = subprocess.Popen([sys.executable, "-m", "animatronic", "play", str(show), "--port", vb.port, "--osc", "0",
                                 "--osc-bind", "127.0.0.1"], cwd=ROOT, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stderr.readline()
            while line.startswith(("note:", "warning:")):
                line = proc.stderr.readline()
            assert line.startswith("waiting for OSC on 127.0.0.1:"), line
            c = Client(int(line.split()[4].split(":")[1]))
            assert c.ask("/animatronic/status") == ("/animatronic/status", ["idle", 0.0, "t.show", 3.0])
            assert c.ask("/animatronic/play") == ("/animatronic/ok", ["play", "playing from 0.00 s"])
            time.sleep(1.0)
            addr, (pos,) = c.ask("/animatronic/position")
            assert 0.0 < pos < 3.0
            assert c.ask("/animatronic/seek", 2.0) == ("/animatronic/ok", ["seek", "playing from 2.00 s"])
            assert c.ask("/animatronic/pause")[1][0] == "pause"
            assert c.ask("/animatronic/state") == ("/animatronic/state", ["idle"])
            assert c.ask("/animatronic/stop") == ("/animatronic/ok", ["stop", "stopped at rest"])
            assert np.array_equal(vb.goal_frames(IDS)[1][-1], REST)
            assert c.ask("/animatronic/show", "short.show") == ("/animatronic/ok", ["show", "loaded short.show"])
            assert c.ask("/animatronic/status")[1][2:] == ["short.show", 1.0]
            assert c.ask("/animatronic/show", "none.show")[0] == "/animatronic/error"
            # Names from the network that are no path: too long, a NUL (OSError, ValueError).
            for bad in ("x" * 300 + ".show", "a/" + "y" * 300 + "/b.show", "nul\x00.show"):
                assert c.ask("/animatronic/show", bad)[0] == "/animatronic/error"
            assert c.ask("/animatronic/status")[1][2:] == ["short.show", 1.0]
            assert c.ask("/animatronic/quit") == ("/animatronic/ok", ["quit", "bye"])
            _, err = proc.communicate(timeout=20)
        finally:
            proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err
