#!/usr/bin/env bash
# Rebuild the example: speak life_of_pi.txt (an original text, SSML for the pauses) with
# espeak-ng, store it as small mono FLAC, and make the show with `animatronic new`.
# To use your own recording instead, skip the first two steps:
#   animatronic new life_of_pi.show --audio my_recording.wav --force
set -euo pipefail
cd "$(dirname "$0")"
py=../.venv/bin/python
tmp=$(mktemp --suffix=.wav)
trap 'rm -f "$tmp"' EXIT
espeak-ng -v en-us -s 155 -p 45 -m -f life_of_pi.txt -w "$tmp"
"$py" - "$tmp" <<'PY'
import sys
import soundfile as sf
y, sr = sf.read(sys.argv[1], dtype="int16")
sf.write("life_of_pi.flac", y, sr, format="FLAC", subtype="PCM_16")
print(f"life_of_pi.flac: {len(y) / sr:.1f} s at {sr} Hz, mono")
PY
../.venv/bin/animatronic new life_of_pi.show --audio life_of_pi.flac --title "Life of Pi (stand-in narration)" --force --plot life_of_pi.png
