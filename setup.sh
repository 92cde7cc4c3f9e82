#!/usr/bin/env bash
# One-time set-up on a fresh Debian/Ubuntu machine (safe to re-run; a re-run is quick):
#   - Debian packages: espeak-ng (speech for the tests and the example narration), tmux,
#     asterisk-core-sounds-en-wav and alsa-utils (recorded human speech for the mouth tests, 18 MB),
#     libltc11 (reference LTC encoder for the timecode tests), ffmpeg (re-encodes test videos as
#     phones and webcams record them: VFR, rotation tags, H.264/VP9; the product reads through OpenCV);
#   - a virtual environment in .venv with animatronic and its test tools.
set -euo pipefail
cd "$(dirname "$0")"

need=()
command -v espeak-ng >/dev/null 2>&1 || need+=(espeak-ng)
command -v tmux >/dev/null 2>&1 || need+=(tmux)
command -v ffmpeg >/dev/null 2>&1 || need+=(ffmpeg)
[ -d /usr/share/asterisk/sounds/en_US_f_Allison ] || need+=(asterisk-core-sounds-en-wav)
[ -f /usr/share/sounds/alsa/Front_Left.wav ] || need+=(alsa-utils)
# libltc: its LTC encoder is the reference the tests check our timecode decoder against.
{ ldconfig -p 2>/dev/null | grep -q 'libltc\.so\.11'; } || need+=(libltc11)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then sudo=""; elif command -v sudo >/dev/null 2>&1; then sudo="sudo"; else sudo=none; fi
  if [ "$sudo" = none ]; then
    echo "setup: please install these Debian packages: ${need[*]}" >&2
  else
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get install -y -qq "${need[@]}" >/dev/null 2>&1 \
      || { $sudo apt-get update -qq >/dev/null && $sudo apt-get install -y -qq "${need[@]}" >/dev/null; }
  fi
fi

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
.venv/bin/python -m pip install -q -e '.[test]'
# pypot: an independent Dynamixel client for the compatibility tests (tests/test_servo_compat.py).
# Without its dependencies: they include the GUI opencv-contrib-python, which would overwrite
# the headless OpenCV of this project; its dynamixel package needs only numpy and pyserial.
.venv/bin/python -m pip install -q --no-deps 'pypot==5.0.2'
# Compile the numba kernels (librosa's and ours) now rather than in the first command
# (it would wait ~15 s for the compiler); cached on disk, so a re-run is quick.
.venv/bin/python -m animatronic.warmup >&2
echo "setup: done (.venv/bin/animatronic)" >&2
