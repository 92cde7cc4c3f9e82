"""FSEQ output: fixed bytes from the format's description, a reader of our own, and the
round trip against ``render --units``."""

from __future__ import annotations

import csv
import struct

import numpy as np
import pytest
import zstandard

from animatronic.cli import main
from animatronic.errors import UserError
from animatronic.fseqout import FseqError, decode_channels, encode_channels, fseq_bytes, parse_fseq, read_fseq, step_ms_for
from playhelp import write_show

DATA = np.array([[1, 2], [3, 4], [5, 255]], np.uint8)  # 3 frames × 2 channels


def test_v2_uncompressed_bytes_exactly():
    blob = fseq_bytes(DATA, step_ms=25, version=2, compression="none", media="a.wav", producer="p", uid=0x0102030405060708)
    expected = (
        b"PSEQ" + bytes([48, 0])      # channel data at byte 48
        + bytes([0, 2])               # version 2.0
        + bytes([32, 0])              # header length: 32, no blocks, no sparse ranges
        + bytes([2, 0, 0, 0])         # 2 channels per frame
        + bytes([3, 0, 0, 0])         # 3 frames
        + bytes([25, 0])              # step 25 ms, flags
        + bytes([0, 0, 0, 0])         # no compression, 0 blocks, 0 sparse ranges, flags
        + bytes([8, 7, 6, 5, 4, 3, 2, 1])  # unique id, little-endian
        + bytes([10, 0]) + b"mf" + b"a.wav\0"  # variable header: length 4 + 6
        + bytes([6, 0]) + b"sp" + b"p\0"       # 4 + 2: ends at 48, a multiple of 4 (no padding)
        + bytes([1, 2, 3, 4, 5, 255])
    )
    assert blob == expected


def test_v1_bytes_exactly():
    blob = fseq_bytes(DATA, step_ms=50, version=1, media="a.wav", producer="")
    expected = (
        b"PSEQ" + bytes([40, 0]) + bytes([0, 1]) + bytes([28, 0])
        + bytes([2, 0, 0, 0]) + bytes([3, 0, 0, 0]) + bytes([50, 0])
        + bytes([0, 0, 0, 0])   # universe count, universe size
        + bytes([1, 2, 0, 0])   # gamma 1, colour encoding 2, reserved
        + bytes([10, 0]) + b"mf" + b"a.wav\0" + bytes([0, 0])  # 38 → 40
        + bytes([1, 2, 3, 4, 5, 255])
    )
    assert blob == expected


def test_v2_sparse_range_and_v1_padding():
    blob = fseq_bytes(DATA, step_ms=10, compression="none", producer="", start_channel=0x012345, uid=0)
    assert blob[8:10] == bytes([38, 0])  # 32 + one sparse range of 6
    assert blob[10:14] == bytes([2, 0, 0, 0])  # the file holds only the range's channels
    assert blob[22] == 1
    assert blob[32:38] == bytes([0x45, 0x23, 0x01, 2, 0, 0])  # start channel 0x012345, 2 channels
    assert blob[4:6] == bytes([40, 0]) and blob[40:] == DATA.tobytes()
    f = parse_fseq(blob)
    assert f.sparse == [(0x012345, 2)] and np.array_equal(f.channels(0x012345, 2), DATA)
    v1 = parse_fseq(fseq_bytes(DATA, step_ms=10, version=1, start_channel=3, producer=""))
    assert v1.channel_count == 5 and np.all(v1.frames[:, :3] == 0) and np.array_equal(v1.frames[:, 3:], DATA)


def test_v2_zstd_blocks_are_independent_frames_with_a_small_first_block():
    rng = np.random.default_rng(3)
    data = np.repeat(rng.integers(1, 256, size=(600, 18), dtype=np.uint8), 20, axis=0)  # 12000 frames
    blob = fseq_bytes(data, step_ms=10, media="x.flac")
    assert blob[20] & 0x0F == 1
    nb = ((blob[20] & 0xF0) << 4) | blob[21]
    index = [struct.unpack_from("<II", blob, 32 + 8 * i) for i in range(nb)]
    offset = struct.unpack_from("<H", blob, 4)[0]
    assert offset % 4 == 0 and struct.unpack_from("<H", blob, 8)[0] == 32 + 8 * nb
    assert index[0] == (0, index[0][1]) and index[1][0] == 10  # frames 0..9 first
    per = index[2][0] - index[1][0]
    assert per == 64 * 1024 // 18  # then ≈ 64 KB of raw data a block
    assert sum(n for _, n in index) == len(blob) - offset
    at = offset
    for i, (first, n) in enumerate(index):
        last = index[i + 1][0] if i + 1 < nb else len(data)
        block = zstandard.ZstdDecompressor().decompressobj().decompress(blob[at : at + n])
        assert block == data[first:last].tobytes()
        at += n
    f = parse_fseq(blob)
    assert f.n_frames == 12000 and np.array_equal(f.frames, data) and f.media == "x.flac"
    assert len(blob) < data.nbytes / 5


def test_codes_never_zero_16_bit_big_endian_and_ticks_survive():
    lo, hi = np.array([1024.0, 0.0, 7.0]), np.array([3072.0, 4095.0, 7.0])
    v = np.array([[1024, 0, 7], [3072, 4095, 7], [2048, 1, 7]], float)
    b = encode_channels(v, lo, hi, 16)
    assert b.shape == (3, 6)
    assert b[0].tolist() == [0, 1, 0, 1, 0, 1]  # min → code 1 (0 means "no data")
    assert b[1].tolist() == [0xFF, 0xFF, 0xFF, 0xFF, 0, 1]  # max → 65535, big-endian
    assert (int(b[2, 0]) << 8 | int(b[2, 1])) == 1 + 32767  # the middle of the range
    assert np.array_equal(np.rint(decode_channels(b, lo, hi, 16)), v)
    b8 = encode_channels(v, lo, hi, 8)
    assert b8[:, 0].tolist() == [1, 255, 128] and np.all(b8 > 0)
    ticks = np.arange(1024, 3073, dtype=float)[:, None]
    assert np.array_equal(np.rint(decode_channels(encode_channels(ticks, lo[:1], hi[:1]), lo[:1], hi[:1])), ticks)
    assert np.isnan(decode_channels(np.zeros((1, 2), np.uint8), lo[:1], hi[:1])).all()


def test_step_time_must_be_whole_milliseconds():
    assert step_ms_for(100) == 10 and step_ms_for(40) == 25 and step_ms_for(20) == 50
    with pytest.raises(UserError, match="30 Hz is 33.333 ms"):
        step_ms_for(30)


def test_bad_files_are_errors_not_tracebacks():
    good = fseq_bytes(DATA, step_ms=10, compression="none", producer="")
    for blob, what in [(b"", "not an FSEQ"), (b"GIF89a" + bytes(40), "not an FSEQ"), (good[:-2], "channel data is 4 bytes"),
                       (good[:6] + bytes([0, 7]) + good[8:], "version 7.0")]:
        with pytest.raises(FseqError, match=what):
            parse_fseq(blob)


def _ticks_csv(show, tmp_path, *extra):
    out = tmp_path / "u.csv"
    assert main(["render", str(show), "-o", str(out), "-q", *extra]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in r[1:]] for r in rows[1:]])


@pytest.mark.parametrize("version, compression", [(2, "zstd"), (2, "none"), (1, "none")])
def test_render_fseq_round_trip_equals_render_units_ticks(tmp_path, capsys, version, compression):
    from animatronic.fseqout import channel_ranges
    from animatronic.render import channels_for
    from animatronic.show import load_show

    show = write_show(tmp_path, 2.0)
    out = tmp_path / "t.fseq"
    assert main(["render", str(show), "-o", str(out), "--fseq-version", str(version), "--compression", compression]) == 0
    msg = capsys.readouterr().err
    assert f"FSEQ v{version}" in msg and "201 frames × 18 channels" in msg and "media tone.wav" in msg
    f = read_fseq(out)
    assert f.version == (version, 0) and f.step_ms == 10 and f.n_frames == 201 and f.media == "tone.wav"
    header, ticks = _ticks_csv(show, tmp_path, "--units", "ticks")
    s, rig = load_show(show)
    lo, hi = channel_ranges(channels_for(s, rig), "ticks")
    back = decode_channels(f.frames, lo, hi, 16)
    assert np.array_equal(np.rint(back), ticks)  # every frame, every string
    assert (f.frames.reshape(201, 9, 2).astype(int) @ [256, 1]).min() >= 1  # never 0, "no data"


def test_render_fseq_8_bit_us_at_a_start_channel(tmp_path):
    from animatronic.fseqout import channel_ranges
    from animatronic.render import channels_for
    from animatronic.show import load_show

    show = write_show(tmp_path, 1.0)
    out = tmp_path / "t.seq"
    assert main(["render", str(show), "-o", str(out), "--format", "fseq", "--fseq-bits", "8", "--units", "us",
                 "--start-channel", "513", "-q"]) == 0
    f = read_fseq(out)
    assert f.sparse == [(512, 9)] and f.channel_count == 9 and f.frames.min() >= 1
    _, us = _ticks_csv(show, tmp_path, "--units", "us")
    s, rig = load_show(show)
    lo, hi = channel_ranges(channels_for(s, rig), "us")
    back = decode_channels(f.channels(512, 9), lo, hi, 8)
    assert np.all(np.abs(back - us) <= (hi - lo) / 254 / 2 + 0.01)  # within half a step of 8 bits


@pytest.mark.parametrize("args, message", [
    (["--rate", "30"], "--rate: FSEQ frames are whole milliseconds apart"),
    (["--units", "mm"], "--units: FSEQ holds servo positions"),
    (["--start-channel", "0"], "--start-channel must be 1.."),
])
def test_render_fseq_bad_options_exit_2(tmp_path, capsys, args, message):
    show = write_show(tmp_path, 0.5)
    out = tmp_path / "t.fseq"
    assert main(["render", str(show), "-o", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and not out.exists()
