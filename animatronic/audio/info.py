"""What an audio file is, without decoding it."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from animatronic.errors import UserError

__all__ = ["AudioInfo", "audio_info"]


@dataclass(frozen=True)
class AudioInfo:
    path: Path
    samplerate: int
    channels: int
    frames: int
    format: str

    @property
    def duration(self) -> float:
        return self.frames / self.samplerate if self.samplerate else 0.0


def audio_info(path: str | os.PathLike[str]) -> AudioInfo:
    """Sample rate, channels and length of an audio file (wav, flac, ogg, ...).

    Raises
    ------
    UserError
        Missing, empty, unreadable or unsupported file.
    """
    import soundfile as sf

    from animatronic.fileio import check_input_file

    p = check_input_file(path, what="audio file")
    if p.stat().st_size == 0:
        raise UserError("audio file is empty", file=p)
    try:
        info = sf.info(str(p))
    except (sf.LibsndfileError, RuntimeError, OSError) as exc:
        raise UserError(f"cannot read audio ({exc}); supported: wav, flac, ogg, aiff", file=p) from None
    return AudioInfo(path=p, samplerate=int(info.samplerate), channels=int(info.channels), frames=int(info.frames), format=str(info.format))
