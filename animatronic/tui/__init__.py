"""The terminal timeline editor (``animatronic edit``).

Model-level pieces (:mod:`.edits`, :mod:`.gestures`, :mod:`.recovery`, :mod:`.transport`,
:mod:`.waveform`, :mod:`.draw`) import no Textual and are usable and testable without the
UI; the widgets (:mod:`.timeline`, :mod:`.inspector`), screens and the app build on them.
"""
