"""SMPTE LTC: our numpy biphase decoder against libltc's encoder (Debian libltc11, through
ctypes), and the chase on a fake clock."""

from __future__ import annotations

import ctypes
import ctypes.util

import numpy as np
import pytest

from animatronic.playback.clock import FakeTimer
from animatronic.sync.ltc import LtcChase, decode_ltc, parse_timecode
from animatronic.sync.remote import RemoteClock


class SMPTETimecode(ctypes.Structure):
    _fields_ = [("timezone", ctypes.c_char * 6), ("years", ctypes.c_ubyte), ("months", ctypes.c_ubyte),
                ("days", ctypes.c_ubyte), ("hours", ctypes.c_ubyte), ("mins", ctypes.c_ubyte),
                ("secs", ctypes.c_ubyte), ("frame", ctypes.c_ubyte)]


def libltc():
    name = ctypes.util.find_library("ltc") or "libltc.so.11"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        pytest.skip("libltc is not installed (setup.sh installs Debian's libltc11)")
    lib.ltc_encoder_create.restype = ctypes.c_void_p
    lib.ltc_encoder_create.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_int]
    for f in ("ltc_encoder_set_timecode", "ltc_encoder_encode_frame", "ltc_encoder_inc_timecode", "ltc_encoder_free"):
        getattr(lib, f).argtypes = [ctypes.c_void_p] + ([ctypes.POINTER(SMPTETimecode)] if f.endswith("set_timecode") else [])
    lib.ltc_encoder_get_buffer.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_ubyte)]
    lib.ltc_encoder_get_buffer.restype = ctypes.c_int
    return lib


def encode(seconds: float, *, sr: int = 48_000, fps: int = 25, start=(1, 0, 0, 0)) -> np.ndarray:
    """``seconds`` of LTC from libltc's encoder, as float samples in −1..1."""
    lib = libltc()
    standard = {25: 1, 24: 3}.get(fps, 0)
    enc = lib.ltc_encoder_create(float(sr), float(fps), standard, 0)
    tc = SMPTETimecode(b"+0000", 0, 1, 1, *start)
    lib.ltc_encoder_set_timecode(enc, ctypes.byref(tc))
    buf = (ctypes.c_ubyte * (sr // fps + 16))()
    out = []
    for _ in range(int(seconds * fps)):
        lib.ltc_encoder_encode_frame(enc)
        n = lib.ltc_encoder_get_buffer(enc, buf)
        out.append(np.frombuffer(bytes(buf[:n]), np.uint8))
        lib.ltc_encoder_inc_timecode(enc)
    lib.ltc_encoder_free(enc)
    return (np.concatenate(out).astype(np.float64) - 128.0) / 128.0


@pytest.mark.parametrize("sr, fps", [(48_000, 25), (44_100, 30), (48_000, 24)])
def test_decoder_reads_every_frame_libltc_wrote(sr, fps):
    x = np.concatenate([np.zeros(100), encode(4.0, sr=sr, fps=fps, start=(1, 59, 58, 0))])
    f = decode_ltc(x, sr)
    n = 4 * fps
    assert len(f) >= n - 1  # the last frame's final edge may be missing at the very end
    labels = f.labels()
    assert labels[0] == "01:59:58:00" and labels[fps] == "01:59:59:00" and labels[2 * fps] == "02:00:00:00"
    tc = f.timecode_seconds(fps)
    assert np.allclose(np.diff(tc), 1 / fps)  # consecutive, none missing
    assert f.fps == pytest.approx(fps, rel=1e-3)
    assert np.abs(np.diff(f.start) - sr / fps).max() <= 2  # frame starts one frame apart, to a sample or two


def test_decoder_copes_with_noise_gain_and_inverted_polarity():
    sr, fps = 48_000, 30
    x = encode(2.0, sr=sr, fps=fps)
    rng = np.random.default_rng(4)
    y = -0.2 * x + 0.02 * rng.standard_normal(len(x))  # quiet, inverted, 20 dB SNR
    f = decode_ltc(np.concatenate([np.zeros(1234), y]), sr)
    assert len(f) >= 59 and f.labels()[0] == "01:00:00:00"
    assert np.allclose(np.diff(f.timecode_seconds(fps)), 1 / fps)


def test_silence_and_noise_give_no_frames():
    assert len(decode_ltc(np.zeros(48_000), 48_000)) == 0
    assert len(decode_ltc(np.random.default_rng(1).standard_normal(48_000), 48_000)) == 0


def test_parse_timecode():
    assert parse_timecode("01:00:00:00") == 3600.0
    assert parse_timecode("00:00:10:15", fps=30) == pytest.approx(10.5)
    assert parse_timecode("12.5") == 12.5
    with pytest.raises(ValueError):
        parse_timecode("1:99:00:00")


def test_chase_follows_the_timecode_on_a_fake_clock():
    sr, fps = 48_000, 25
    x = encode(6.0, sr=sr, fps=fps, start=(1, 0, 10, 0))
    timer = FakeTimer(500.0)
    clock = RemoteClock([], rate=100, timer=timer, timeout=1.0)
    chase = LtcChase(x, sr, clock, offset=parse_timecode("01:00:00:00", fps))
    chase._t0 = timer.now()  # what start() sets, without the thread
    while chase.feed_until(timer.now()):
        timer.advance(0.1)
        if timer.now() > 501.0:
            # show time = timecode − 1 h: 10 s at the start of the recording, real time since
            assert clock.position() == pytest.approx(10.0 + (timer.now() - 500.0), abs=0.002)
    assert chase.frames_heard >= 6 * fps - 2 and clock.jumps == 0
    timer.advance(1.5)
    assert clock.when(20.0) is None  # the timecode stopped: the clock stops after its timeout


@pytest.mark.realtime
def test_play_chases_an_ltc_recording(tmp_path, capsys):
    import soundfile as sf

    from animatronic.cli import main
    from animatronic.servo.sim import VirtualBus
    from playhelp import IDS, REST, write_show

    sr = 48_000
    # 01:00:00:00 is show time 0; the recording starts at 01:00:01:00 and runs 2 s.
    sf.write(tmp_path / "ltc.wav", 0.5 * encode(2.0, sr=sr, fps=25, start=(1, 0, 1, 0)).astype(np.float32), sr)
    show = write_show(tmp_path, 4.0, audio=False)
    with VirtualBus(IDS) as vb:
        assert main(["play", str(show), "--port", vb.port, "--sync", "ltc", "--ltc-file", str(tmp_path / "ltc.wav"),
                     "--ltc-offset", "01:00:00", "--sync-timeout", "0.5", "-q"]) == 0
        _, g = vb.goal_frames(IDS)
    err = capsys.readouterr().err
    assert "chasing LTC from" in err and "joined the running clock at" in err
    assert "offset to the timecode: mean" in err and "sync: nothing from the timecode for 0.5 s" in err
    joined = float(err.split("joined the running clock at ")[1].split()[0])
    assert 1.0 < joined < 2.0  # it came in at the recording's timecode, not at 0
    assert np.array_equal(g[-1], REST)


def test_ltc_options_that_are_wrong_exit_2(tmp_path, capsys):
    from animatronic.cli import main
    from playhelp import write_show

    show = write_show(tmp_path, 0.5, audio=False)
    assert main(["play", str(show), "--sync", "ltc"]) == 2
    assert "--ltc-file: --sync ltc needs --ltc-file" in capsys.readouterr().err
    assert main(["play", str(show), "--sync", "ltc", "--ltc-file", "x.wav", "--ltc-offset", "1:99:00"]) == 2
    assert "--ltc-offset: '1:99:00' is not a timecode" in capsys.readouterr().err
