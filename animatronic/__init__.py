"""animatronic: audio-animatronics sequencing for string-driven robots.

Data flows one way: audio → features → tracks → frames → servo bus.
"""

__version__ = "0.1.0"
