"""The show file: model (:mod:`.model`) and reading/writing (:mod:`.file`)."""

from animatronic.show.file import SHOW_FORMAT, dumps_show, load_show, loads_show, save_show, show_to_dict
from animatronic.show.model import EASINGS, Bus, Channel, Generator, Key, Show, Track

__all__ = [
    "SHOW_FORMAT", "EASINGS", "Bus", "Channel", "Generator", "Key", "Show", "Track",
    "dumps_show", "load_show", "loads_show", "save_show", "show_to_dict",
]
