"""Fit a show to a real robot: find each string's taut point, pull direction and limits.

:mod:`.session` moves one string's servo (jog, sweep, rest) on a Dynamixel bus;
:mod:`.showfile` writes the marked values into the show's ``[channels.X]`` tables and
nothing else; the guided screen is :mod:`animatronic.tui.calibrate`.
"""

from animatronic.calibrate.session import ServoLost, ServoMissing, StringSession, SweepResult
from animatronic.calibrate.showfile import calibrated_channel, write_channels

__all__ = ["StringSession", "ServoMissing", "ServoLost", "SweepResult", "calibrated_channel", "write_channels"]
