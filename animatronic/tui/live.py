"""Playback through ``animatronic.playback``: the show's audio and, with ``--port``, live servos.

The editor plays through the playback package, so that the editor and
``animatronic play`` share one audio clock and one sending thread: its
:class:`~animatronic.playback.audio.Transport` gives the position the listener hears, and
a :class:`~animatronic.playback.player.Player` sends servo frames in step with it. This
module adapts them to the editor's :class:`~animatronic.tui.transport.Transport`
interface. Every play renders the show as it is at that moment (with the editor's solo),
so the servos play the edits just made.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from animatronic.errors import UserError
from animatronic.rig import Rig
from animatronic.show.model import Show

if TYPE_CHECKING:  # the playback and servo packages are imported when first used
    from animatronic.playback.player import BusFrames, Player
    from animatronic.servo import ServoBus

__all__ = ["PlaybackTransport", "open_live_servos"]


class PlaybackTransport:
    """The editor's transport on top of ``animatronic.playback``.

    Parameters
    ----------
    show : Show
    duration : float
    device : str or None
        ``"default"`` (falls back to the null device without a sound card), ``"null"``,
        or None for no audio (the system clock).
    bus : ServoBus, optional
        An opened, configured bus for live servos.
    frames : callable, optional
        Returns the bus frames to play (called at every play, with a bus).
    lead : float
        Seconds the servos run ahead of the sound.
    """

    def __init__(
        self, show: Show, duration: float, *, device: str | None = "default", bus: ServoBus | None = None,
        frames: Callable[[], BusFrames] | None = None, lead: float = 0.0,
    ) -> None:
        from animatronic.playback.audio import Transport, load_audio

        path = show.audio_path()
        if path is None or device is None:
            self._t = Transport(None, device=None)
        else:
            samples, sr = load_audio(path)
            self._t = Transport(samples, sr, device=device)
            self._t.open()
        self.duration = float(duration)
        self.bus = bus
        self._frames = frames
        self.lead = lead
        self._pos = 0.0
        self._player: Player | None = None
        self.warnings = list(self._t.warnings)
        audio = "no audio: clock" if self._t.device_name is None else f"audio: {self._t.backend}"
        self.description = audio + (f" · servos {bus.describe()}" if bus is not None else "")

    @property
    def playing(self) -> bool:
        on = self._player.running if self._player is not None else self._t.playing
        if on and self._t.position() >= self.duration - 1e-6:
            self.pause()
            self._pos = self.duration
            return False
        return bool(on)

    def position(self) -> float:
        running = self._player.running if self._player is not None else self._t.playing
        if not running:
            return self._pos
        p = self._t.position()
        return self._pos if p is None else min(max(p, 0.0), self.duration)

    def play(self) -> None:
        at = 0.0 if self._pos >= self.duration - 1e-6 else self._pos
        if self.bus is not None:
            from animatronic.playback.player import Player

            frames = None if self._frames is None else self._frames()  # the Player refuses a bus without frames
            self._player = Player(self._t, self.bus, frames, lead=self.lead, end=self.duration, rest_at_end=False)
            self._player.start(at)
        else:
            self._t.start(at)

    def pause(self) -> None:
        pos = self.position()
        if self._player is not None:
            self._player.stop()
            self._player.wait(10)  # the next play must not share the bus with this one
            self._player = None
        else:
            self._t.stop()
        self._pos = pos

    def seek(self, t: float) -> None:
        t = min(max(float(t), 0.0), self.duration)
        was = self.playing
        if was:
            self.pause()
        self._pos = t
        if was:
            self.play()

    def close(self) -> None:
        if self._player is not None or self._t.playing:
            self.pause()
        if self.bus is not None:
            self.bus.close()
        self._t.close()


def open_live_servos(show: Show, rig: Rig, port: str) -> ServoBus:
    """Open and configure the servo bus ``port`` (``"sim"``: the virtual bus).

    Raises
    ------
    UserError
        The bus cannot be opened or no servo answers.
    """
    from animatronic.playback.player import servo_channels
    from animatronic.render import channels_for
    from animatronic.servo import BusError, make_bus, port_units

    channels = servo_channels(channels_for(show, rig), port_units(port))
    bus = make_bus(port, baud=show.bus.baud, channels=channels)
    try:
        bus.open()
        bus.configure(channels)
    except BusError as exc:
        raise UserError(f"servo bus {port}: {exc}") from None
    if not bus.active.any():
        bus.close()
        raise UserError(f"no servo answered on {port}")
    return bus
