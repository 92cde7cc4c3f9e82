"""The limits of what the tool accepts, in one place.

Every input is checked against these at the edge (loading a file, parsing an option), with
the usual one-line error, so that no value can make a command allocate gigabytes, recurse
past Python's stack or run for hours. The README's "Limits" section lists them; the show
schema and the command-line option types take their bounds from here.
"""

from __future__ import annotations

__all__ = [
    "MAX_DURATION_S", "MAX_RATE_HZ", "MIN_RATE_HZ", "MAX_FRAMES", "MAX_FILE_BYTES", "MAX_NESTING",
    "MAX_STRING_CHARS", "MAX_NUMBER", "MAX_INT_DIGITS", "MAX_VIDEO_FPS", "MAX_LEAD_MS", "MAX_DELAY_MS",
    "MAX_SEED", "MAX_KEYS", "MAX_TRACKS", "MAX_RIG_STRINGS", "MAX_RIG_CONTROLS", "SERVO_BAUDS",
    "MAX_VIDEO_SIZE", "MAX_VIDEO_PIXEL_FRAMES",
]

#: Baud rates a show's bus may name: those a Dynamixel X-series servo runs at (the Baud Rate
#: codes 0..7 of its control table, ``servo.controltable.BAUD_CODES``; a test keeps the two
#: equal). Declared here because the show file is checked by the core, which knows no servo.
SERVO_BAUDS: tuple[int, ...] = (9600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)

#: Longest show (and largest keyframe time, --start, --end, --show-offset): 4 hours.
MAX_DURATION_S = 4 * 3600.0
#: Frame rates of a show, ``render --rate`` and ``play --rate``.
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 1000.0
#: Frames one render may hold: 4 hours at 100 Hz (a 1000 Hz show may last 24 minutes).
MAX_FRAMES = 1_440_001
#: Largest text file read (show, rig, regions, phoneme labels): 8 MiB. A 4-hour show with
#: a key per second on nine tracks is about 6 MB; Python's TOML parser reads ~1 MB/s on a
#: busy Pi-class core, so a bigger file would look like a hang.
MAX_FILE_BYTES = 8 * 1024 * 1024
#: Deepest nesting of arrays and tables in a TOML file (a show's deepest is 4).
MAX_NESTING = 16
#: Longest string value (a title, a name, a path) in a TOML file.
MAX_STRING_CHARS = 4096
#: Largest magnitude of any number in a file or an option (beyond it floats lose integers).
MAX_NUMBER = 1e15
#: Longest integer literal in a file (Python refuses more than 4300 digits).
MAX_INT_DIGITS = 16
#: Video frame rates of ``simulate --fps`` and ``analyse --fps``.
MAX_VIDEO_FPS = 240.0
#: Largest ``simulate --size``: 4K UHD. The head's motion fields are a dozen float arrays
#: of the frame's size: 7680x4320 took 3.4 GB of memory and 6 minutes per second of video.
MAX_VIDEO_SIZE = (3840, 2160)
#: Pixels × frames of one ``simulate`` video: an hour at 640x480 and 30 fps (9 minutes at
#: 1920x1080). The video is drawn a frame at a time (memory stays flat), but each frame
#: costs time (~40 ms at 640x480 on a busy core, ~200 ms at 1920x1080) and disk (.mkv is
#: lossless: ~0.7 byte per pixel), so a long show at a large size would run for days.
MAX_VIDEO_PIXEL_FRAMES = 640 * 480 * 30 * 3600
#: Lead of the servos over the sound (``[bus] lead_ms``, ``play --lead-ms``).
MAX_LEAD_MS = 1000.0
#: ``simulate --delay-ms`` either way.
MAX_DELAY_MS = 10_000.0
#: Random seeds (numpy's generators take 0 .. 2**32 - 1 for a plain integer seed).
MAX_SEED = 2**32 - 1
#: Keyframes in one track, and tracks in one show.
MAX_KEYS = 500_000
MAX_TRACKS = 1000
#: Strings and controls of a rig (every frame holds a value per string).
MAX_RIG_STRINGS = 64
MAX_RIG_CONTROLS = 64
