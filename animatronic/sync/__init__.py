"""Many figures, one clock: FPP MultiSync master and remote (and OSC control).

The player follows one clock, whoever drives it (:class:`~animatronic.playback.player.Source`):

* :class:`~animatronic.sync.master.MultiSyncMaster` wraps the clock a master plays on (its
  audio transport) and sends FPP MultiSync Start/Sync/Stop packets from it, at the rates
  FPP's own master does, so FPP remotes and other animatronic players follow;
* :class:`~animatronic.sync.remote.RemoteClock` is a clock driven by a master's packets:
  small offsets slewed away, large ones jumped, silence ends it;
* :mod:`animatronic.sync.packets` is the wire format (from FPP's src/MultiSync.h/.cpp).
"""
