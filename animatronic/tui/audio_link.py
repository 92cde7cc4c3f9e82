"""What the editor takes from the audio package, in one place.

``animatronic.audio`` provides the features, mouth classes and generators; the editor
uses them for the mouth band under the waveform, the generator parameters in the
inspector and regenerating a track when its parameters change.

Long analyses report progress through a callback instead of a rich bar, which would
write over the editor's screen.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from animatronic.rig import Rig
from animatronic.show.model import Show
from animatronic.tui.timeline import MouthBand

__all__ = ["ParamInfo", "generator_params", "mouth_band", "generate"]

Progress = Callable[[float, float], None]

#: Band colours of the mouth classes (rest, closed, fricative, narrow, mid, open, round).
MOUTH_COLORS = ["#262626", "#d70000", "#d7af00", "#00afd7", "#5faf00", "#ff8700", "#af5fd7"]


@dataclass(frozen=True)
class ParamInfo:
    name: str
    default: Any
    help: str = ""


def generator_params(kind: str) -> list[ParamInfo]:
    """Every parameter of a generator kind with its default ([] if unknown here)."""
    from animatronic.show.generators import GENERATOR_SCHEMAS

    spec = GENERATOR_SCHEMAS.get(kind)
    if spec is None:
        return []
    return [ParamInfo(p.name, p.default, p.help) for p in spec.params]


def mouth_band(show: Show, *, progress: Progress | None = None) -> MouthBand | None:
    """Mouth classes of the show's audio (from its features), or None without them."""
    path = show.audio_path()
    if path is None:
        return None
    from animatronic.audio.cache import cached_features
    from animatronic.audio.generators import mouth_classes
    from animatronic.audio.mouth import CLASSES

    features = cached_features(path, progress=progress)
    # The jaw's own source (the aligned transcript, ...) when the show has one, so the band
    # shows what the jaw follows; the transcript's aligned words are written over it.
    source = next((tr.generator.params.get("phonemes", "features") for tr in show.tracks if tr.generator is not None and tr.generator.kind == "jaw"), "features")
    words: list[tuple[float, str]] = []
    transcript = show.transcript_path()
    if source == "transcript" and transcript is not None:
        from animatronic.audio.cache import cached_alignment

        words = [(w.start, w.word) for w in cached_alignment(path, transcript).words if w.aligned]
    elif source not in ("features", "transcript"):
        source = "features"  # pocketsphinx or label files: the features band, quick to show
    codes = np.asarray(mouth_classes(features, source, audio=path, transcript=transcript), np.int8)
    return MouthBand(t=np.arange(len(codes)) / features.rate, codes=codes, names=CLASSES, colors=MOUTH_COLORS, words=words)


def generate(show: Show, rig: Rig, t: np.ndarray, *, progress: Progress | None = None) -> dict[str, np.ndarray]:
    """Generator output of the show's generated tracks on the grid ``t``.

    The pipeline's own computation (:func:`animatronic.pipeline.generated_values`, what
    :func:`animatronic.pipeline.render_show` uses).
    """
    from animatronic.pipeline import generated_values

    return generated_values(show, rig, t, progress=progress or (lambda done, total: None))
