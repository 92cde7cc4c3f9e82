"""Video in and out: open with clear errors, stream frames, write atomically, mux audio.

Frames are streamed: a reader thread decodes and converts the next frames to grey while
the caller computes optical flow on the current pair (OpenCV releases the GIL in both), and
a small bounded queue keeps memory flat whatever the length or size of the video.
"""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from animatronic.errors import UserError
from animatronic.fileio import temporary_beside

__all__ = [
    "VideoInfo",
    "open_video",
    "iter_frames",
    "iter_timed_frames",
    "frame_times_or_nominal",
    "read_frame",
    "video_writer",
    "estimated_video_bytes",
    "check_disk_space",
    "fourcc_for",
    "find_ffmpeg",
    "field_order",
    "mux_audio",
]

# OpenCV's and FFmpeg's own log lines ("[ WARN:0@...] global cap_ffmpeg...", "moov atom not
# found") would clutter our one-line errors; we report problems ourselves. FFmpeg's level is
# read when the first capture opens, so setting it here (after importing cv2) is in time.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
try:  # pragma: no branch
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
except AttributeError:  # pragma: no cover - older builds
    pass

#: Container suffix → FourCC that the OpenCV wheel can write (checked: avc1/H264 cannot).
FOURCC: dict[str, str] = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "FFV1"}

#: FourCCs of lossless codecs (and "" for raw or unknown, taken as lossless).
LOSSLESS_CODECS = frozenset({"FFV1", "HFYU", "FFVH", "UTVD", "UTVY", "RAW", "I420", "Y800", "RGB", "BGR", "RGBA", ""})

#: FourCCs of the motion-compensated codecs phones and webcams record with.
MODERN_CODECS = frozenset({"AVC1", "AVC3", "H264", "X264", "HEV1", "HVC1", "HEVC", "H265", "VP80", "VP90", "VP09", "AV01"})

_QUEUE_FRAMES = 4  # frames decoded ahead: enough to overlap decoding with flow, small in memory


@dataclass(frozen=True)
class VideoInfo:
    """What a video holds, from its header.

    Attributes
    ----------
    path : Path
    width, height : int
        Frame size in pixels.
    fps : float
        Frames per second (the header's, or the one the user gave).
    frame_count : int
        Frames according to the header; containers can be approximate, so readers count.
    codec : str
        The stream's FourCC as OpenCV reports it ("avc1", "FFV1", "VP90", ...; "" unknown).
    """

    path: Path
    width: int
    height: int
    fps: float
    frame_count: int
    codec: str = ""

    @property
    def lossy(self) -> bool:
        """The codec throws detail away (everything but FFV1, HuffYUV, Ut Video and raw)."""
        return self.codec.strip().upper() not in LOSSLESS_CODECS

    @property
    def modern_codec(self) -> bool:
        """H.264, HEVC, VP8/9 or AV1: what phones and webcams record, with motion-compensated
        prediction that smooths away sub-pixel motion in flat-ish areas."""
        return self.codec.strip().upper() in MODERN_CODECS

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last one, ``(frame_count - 1) / fps``."""
        return max(self.frame_count - 1, 0) / self.fps

    @property
    def size(self) -> tuple[int, int]:
        return (self.width, self.height)


def _capture(path: Path) -> cv2.VideoCapture:
    if not os.path.exists(path):  # False, not OSError, for a name too long
        raise UserError("video file not found", file=path)
    if os.path.isdir(path):
        raise UserError("is a folder, expected a video file", file=path)
    if not os.access(path, os.R_OK):
        raise UserError("cannot read the video file (permission denied)", file=path)
    if path.stat().st_size == 0:
        raise UserError("the video file is empty (0 bytes)", file=path)
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        raise UserError("cannot open as a video (not a video file, or a codec OpenCV cannot decode)", file=path)
    return cap


def open_video(path: str | os.PathLike[str], *, fps: float | None = None) -> VideoInfo:
    """Open a video, read its header and check that it has at least one frame.

    Parameters
    ----------
    path : path-like
    fps : float, optional
        Frame rate to use instead of the header's (for files with a missing or wrong one).

    Raises
    ------
    UserError
        Missing, unreadable or empty video, or one without a frame rate.
    """
    from animatronic.fileio import check_input_file

    p = check_input_file(path, what="video file")
    cap = _capture(p)
    try:
        ok, frame = cap.read()
        if not ok or frame is None:
            raise UserError("the video has no frames that can be decoded", file=p)
        height, width = frame.shape[:2]
        rate = float(fps) if fps else float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if not (rate > 0 and np.isfinite(rate)):
            raise UserError("the video does not say its frame rate; give it with --fps", file=p)
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        code = int(cap.get(cv2.CAP_PROP_FOURCC) or 0)
        codec = "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4)).strip("\0 ") if code > 0 else ""
        if not codec.isprintable():
            codec = ""
    finally:
        cap.release()
    return VideoInfo(path=p, width=int(width), height=int(height), fps=rate, frame_count=max(count, 1), codec=codec)


def read_frame(info: VideoInfo, index: int) -> np.ndarray:
    """Frame ``index`` (0-based) in colour (BGR).

    Seeks (OpenCV's FFmpeg reader goes to the keyframe before and decodes forward to the
    frame), and falls back to decoding from the start when the container cannot seek.

    Raises
    ------
    UserError
        There is no such frame.
    """
    cap = _capture(info.path)
    try:
        if index > 0 and cap.set(cv2.CAP_PROP_POS_FRAMES, index) and int(cap.get(cv2.CAP_PROP_POS_FRAMES)) == index:
            ok, frame = cap.read()
            if ok and frame is not None:
                return frame
        cap.release()
        cap = _capture(info.path)
        for i in range(index):
            if not cap.grab():
                raise UserError(f"the video has only {i} frames; there is no frame {index}", file=info.path)
        ok, frame = cap.read()
        if not ok or frame is None:
            raise UserError(f"the video has only {index} frames; there is no frame {index}", file=info.path)
        return frame
    finally:
        cap.release()


def iter_frames(
    info: VideoInfo, *, first: int = 0, last: int | None = None, grey: bool = True, scale: float = 1.0
) -> Iterator[tuple[int, np.ndarray]]:
    """Stream frames ``first .. last`` (inclusive) as ``(index, image)``.

    Decoding runs on a background thread a few frames ahead of the caller; only those few
    frames are held in memory. :func:`iter_timed_frames` also gives each frame's time.

    Parameters
    ----------
    info : VideoInfo
    first, last : int
        Frame indices; ``last=None`` reads to the end.
    grey : bool
        Convert to 8-bit grey (what optical flow needs); else BGR colour.
    scale : float
        Resize by this factor (``cv2.INTER_AREA``) before handing the frame over.

    Yields
    ------
    index : int
    image : np.ndarray, shape=(h, w) uint8, or (h, w, 3) when ``grey=False``
    """
    for i, _, img in iter_timed_frames(info, first=first, last=last, grey=grey, scale=scale):
        yield i, img


def iter_timed_frames(
    info: VideoInfo, *, first: int = 0, last: int | None = None, grey: bool = True, scale: float = 1.0,
    decoder_threads: int | None = None,
) -> Iterator[tuple[int, float, np.ndarray]]:
    """Stream frames as ``(index, time, image)``: :func:`iter_frames` with each frame's time.

    The time is the container's presentation timestamp (OpenCV's ``CAP_PROP_POS_MSEC``),
    in seconds after the video's first frame: phone videos have a variable frame rate, drop
    frames, or start at a non-zero timestamp, and ``index / fps`` would then drift from the
    time the picture was taken. The caller checks that the times increase (some containers
    give none: they come back as ``index / fps``, see :func:`frame_times_or_nominal`).

    ``decoder_threads``: FFmpeg's decoding threads (None: its own choice, one per core). The
    frames are decoded on a reader thread of their own; a caller whose own work keeps every
    core busy (OpenCV's threaded optical flow) gets more done with one decoding thread than
    with a decoder that takes the cores from it.
    """
    # A frame, the reader's exception, or None: the end.
    q: queue.Queue[tuple[int, float, np.ndarray] | BaseException | None] = queue.Queue(maxsize=_QUEUE_FRAMES)
    stop = threading.Event()

    def put(item: tuple[int, float, np.ndarray] | BaseException | None) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def reader() -> None:
        params = [] if decoder_threads is None else [cv2.CAP_PROP_N_THREADS, int(decoder_threads)]
        cap = cv2.VideoCapture(str(info.path), cv2.CAP_FFMPEG, params)
        try:
            i = 0
            origin: float | None = None  # timestamp of frame 0: times count from the first frame
            while i < first:
                if not cap.grab():
                    put(None)
                    return
                if origin is None:
                    origin = cap.get(cv2.CAP_PROP_POS_MSEC)
                i += 1
            while last is None or i <= last:
                ok, frame = cap.read()
                if not ok or frame is None:
                    break
                ms = cap.get(cv2.CAP_PROP_POS_MSEC)
                if origin is None:
                    origin = ms
                if grey:
                    frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
                if scale != 1.0:
                    frame = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
                if not put((i, (ms - origin) / 1000.0, frame)):
                    return
                i += 1
            put(None)
        except BaseException as exc:  # handed to the consumer, which re-raises it
            put(exc)
        finally:
            cap.release()

    thread = threading.Thread(target=reader, name="video-reader", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is None:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        thread.join(timeout=5)


def frame_times_or_nominal(times: np.ndarray, index: np.ndarray, fps: float) -> tuple[np.ndarray, bool, str | None]:
    """Check container timestamps; decide whether the frames are evenly spaced.

    Parameters
    ----------
    times : np.ndarray, shape=(n,)
        Timestamps of the frames read (seconds after frame 0).
    index : np.ndarray, shape=(n,)
        Their frame indices.
    fps : float
        The header's (or the user's) frame rate.

    Returns
    -------
    times : np.ndarray, shape=(n,)
        The timestamps, or ``index / fps`` when they do not increase (a container without
        them, or a broken one).
    regular : bool
        Every gap is within a quarter of a frame of ``1 / fps`` (the timestamps' own
        rounding, 1 ms in Matroska, stays well inside): rows are then taken as evenly
        spaced, as before.
    note : str or None
        For the report: the frame rate is variable, or the timestamps were not usable.
    """
    times = np.asarray(times, dtype=float)
    nominal = np.asarray(index, dtype=float) / fps
    if len(times) < 2:
        return nominal, True, None
    dt = np.diff(times)
    if not (np.all(np.isfinite(times)) and np.all(dt > 0)):
        return nominal, True, "the video's timestamps do not increase; frame times taken as index / fps"
    gaps = np.abs(dt * fps - 1.0) > 0.25
    if not gaps.any():
        return times, True, None
    med = float(np.median(dt))
    long = int((dt > 1.5 * med).sum())
    return times, False, (
        f"variable frame rate: {int(gaps.sum())} of {len(dt)} frame gaps differ from 1/{fps:g} s "
        f"(median gap {1000 * med:.1f} ms, {long} longer than 1.5 gaps: dropped frames); "
        "velocities and lags use the container's timestamps"
    )


def fourcc_for(path: str | os.PathLike[str]) -> str:
    """FourCC for a container suffix, or :class:`UserError` for one we cannot write."""
    suffix = Path(path).suffix.lower()
    if suffix not in FOURCC:
        raise UserError(
            f"cannot write {suffix or 'files without a suffix'!r} videos; use one of {', '.join(FOURCC)}", file=path
        )
    return FOURCC[suffix]


#: Bytes per pixel of a written frame, by FourCC: measured on simulate's head at 640x480
#: (mp4v 0.028, MJPG 0.21, FFV1 0.67; larger frames compress better) and rounded up.
BYTES_PER_PIXEL: dict[str, float] = {"mp4v": 0.05, "MJPG": 0.3, "FFV1": 0.8}

#: A video write stops when less than this is left on the disk: OpenCV does not report a
#: failed write, so a full disk would give a truncated video that looks whole.
_DISK_RESERVE = 8 * 1024 * 1024


def estimated_video_bytes(path: str | os.PathLike[str], *, size: tuple[int, int], frames: int) -> int:
    """About how many bytes a video of ``frames`` frames of ``size`` takes (upper estimate)."""
    return int(BYTES_PER_PIXEL[fourcc_for(path)] * size[0] * size[1] * frames)


def check_disk_space(path: str | os.PathLike[str], need: int) -> None:
    """:class:`UserError` if the folder of ``path`` has less than ``need`` bytes free
    (plus a small reserve): refused before the work, not found out after it."""
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    try:
        st = os.statvfs(folder)
    except OSError:
        return
    free = st.f_bavail * st.f_frsize
    if need + _DISK_RESERVE > free:
        raise UserError(f"this video needs about {_bytes(need)}; {str(folder)!r} has {_bytes(free)} free", file=path)


def _bytes(n: float) -> str:
    for unit in ("bytes", "KB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1000
    raise AssertionError


class _Writer:
    def __init__(self, writer: cv2.VideoWriter, size: tuple[int, int], path: Path, folder: Path) -> None:
        self._w = writer
        self._size = size
        self._path, self._folder = path, folder
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        """Append one BGR frame of the writer's size."""
        if (frame.shape[1], frame.shape[0]) != self._size:
            raise ValueError(f"frame of size {frame.shape[1]}x{frame.shape[0]}, writer expects {self._size}")
        if self.frames % 16 == 0:
            self.check_space()
        self._w.write(frame)
        self.frames += 1

    def check_space(self) -> None:
        """:class:`UserError` when the disk is (nearly) full."""
        try:
            st = os.statvfs(self._folder)
        except OSError:
            return
        free = st.f_bavail * st.f_frsize
        if free < _DISK_RESERVE:
            raise UserError(f"the disk is full ({_bytes(free)} left in {str(self._folder)!r}) after "
                            f"{self.frames} frames; the video was not written", file=self._path)


@contextmanager
def temp_beside(path: str | os.PathLike[str], *, staged: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` with the same suffix; it replaces ``path`` on success
    (see :func:`animatronic.fileio.temporary_beside`).

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    with temporary_beside(path, staged=staged) as tmp:
        yield tmp


@contextmanager
def video_writer(path: str | os.PathLike[str], *, fps: float, size: tuple[int, int], staged: bool = True) -> Iterator[_Writer]:
    """Write a video atomically: frames go to a temporary file that replaces ``path`` at the end.

    The codec follows the suffix (see :data:`FOURCC`).
    """
    fourcc = fourcc_for(path)
    with temp_beside(path, staged=staged) as tmp:
        w = cv2.VideoWriter(str(tmp), cv2.VideoWriter.fourcc(*fourcc), float(fps), size)
        if not w.isOpened():
            raise UserError(f"OpenCV cannot write a {fourcc} video here", file=path)
        try:
            writer = _Writer(w, size, Path(path), tmp.parent)
            yield writer
        finally:
            w.release()
        writer.check_space()  # the last frames are written by release()


def find_ffmpeg() -> str | None:
    """An ffmpeg program: the one on PATH, else the one bundled by ``imageio-ffmpeg``, else None.

    The OpenCV wheel has FFmpeg only as a library, which cannot mux audio.
    """
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # noqa: BLE001 - any failure just means "no ffmpeg"
        return None
    return exe if exe and Path(exe).exists() else None


def field_order(path: str | os.PathLike[str]) -> str | None:
    """The video stream's field order from its container, by ``ffprobe``: ``"top"`` or
    ``"bottom"`` (the field shown first) for an interlaced stream, ``"progressive"``, or None
    when it cannot tell (no ffprobe on PATH, or the container does not say). OpenCV's
    reader does not give it."""
    exe = shutil.which("ffprobe")
    if exe is None:
        return None
    try:
        out = subprocess.run([exe, "-v", "error", "-select_streams", "v:0", "-show_entries", "stream=field_order",
                              "-of", "csv=p=0", os.fspath(path)], capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    order = out.strip().split(",")[0].strip().lower()
    # FFmpeg's names: tt/bb top/bottom coded and shown first; tb/bt coded one, shown the other.
    return {"progressive": "progressive", "tt": "top", "bt": "top", "bb": "bottom", "tb": "bottom"}.get(order)


def mux_audio(video: Path, audio: Path, out: Path, *, duration: float, ffmpeg: str) -> None:
    """Copy ``video``'s picture and ``audio`` (re-encoded to AAC, cut at ``duration``) into ``out``.

    Raises
    ------
    UserError
        ffmpeg failed (its last line of output is quoted).
    """
    cmd = [
        ffmpeg, "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
        "-i", str(video), "-i", str(audio),
        "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "128k",
        "-t", f"{duration:.6f}", str(out),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise UserError(f"ffmpeg could not add the audio: {last}", file=audio)
