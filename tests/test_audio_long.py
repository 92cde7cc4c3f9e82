"""A two-hour recording: `new` works in bounded memory and reports progress."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import soundfile as sf

from animatronic.commands.progress import AnalysisProgress

from audio_truth import TEXT_A, speak


def long_speech(path, seconds: float) -> None:
    """Speech repeated to ``seconds``, written block by block (never all in memory)."""
    s = speak(TEXT_A)
    block = np.concatenate((s.samples, np.zeros(s.samplerate // 2, np.int16)))
    total = int(seconds * s.samplerate)
    with sf.SoundFile(str(path), "w", samplerate=s.samplerate, channels=1, subtype="PCM_16") as fh:
        done = 0
        while done < total:
            part = block[: total - done]
            fh.write(part)
            done += len(part)


def test_progress_bar_draws_on_request(capsys):
    bar = AnalysisProgress("analysing x.wav", min_total=0.0, force=True)
    with bar:
        for k in range(1, 5):
            bar(k * 30.0, 120.0)
    assert bar.calls == 4


def test_progress_is_reported_per_block(tmp_path):
    from animatronic.audio.features import features_from_file

    p = tmp_path / "one_minute.wav"
    long_speech(p, 65.0)
    seen: list[tuple[float, float]] = []
    f = features_from_file(p, progress=lambda done, total: seen.append((done, total)))
    assert len(seen) >= 3 and seen[-1][0] == pytest.approx(seen[-1][1]) == pytest.approx(65.0)
    assert all(b >= a for (a, _), (b, _) in zip(seen, seen[1:]))
    assert len(f) == 6501


def _peak_rss(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=1500)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


ANALYSE = """
    import resource, sys
    from animatronic.audio.features import features_from_file
    calls = []
    f = features_from_file(sys.argv[1], progress=lambda d, t: calls.append(d))
    print(len(f), len(calls), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)
"""


@pytest.mark.slow
def test_two_hour_file_in_bounded_memory(tmp_path):
    short = tmp_path / "one_minute.wav"
    long_speech(short, 60.0)
    audio = tmp_path / "two_hours.wav"
    long_speech(audio, 7200.0)

    def analyse(path):
        out = subprocess.run([sys.executable, "-c", textwrap.dedent(ANALYSE), str(path)], capture_output=True, text=True, timeout=1500)
        assert out.returncode == 0, out.stderr
        return list(map(int, out.stdout.split()[-3:]))

    n1, _, rss1 = analyse(short)
    n2, calls, rss2 = analyse(audio)
    assert n1 == 6001 and n2 == 720001
    assert calls >= 300  # one per ~20 s block: the progress bar moves
    # Two hours of audio as 16 kHz float32 would be 460 MB; the analysis grows by the
    # 100 Hz feature arrays only.
    assert rss2 - rss1 < 150, f"peak RSS {rss1} MB for 1 min, {rss2} MB for 2 h"

    # The whole command works too (its render holds 100 Hz frames, as every render does).
    show = tmp_path / "long.show"
    out = subprocess.run([sys.executable, "-m", "animatronic", "new", str(show), "--audio", str(audio), "-q"], capture_output=True, text=True, timeout=1500)
    assert out.returncode == 0, out.stderr
    from animatronic.show import load_show

    s, _ = load_show(show)
    assert len(s.tracks) == 6
