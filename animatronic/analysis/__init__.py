"""Checking the robot on video: optical flow per region, correlation tables, lag vs. the show.

Modules
-------
video
    Opening a video (clear errors), streaming its frames, writing one atomically.
regions
    The regions file (``[regions.NAME] box = [x, y, w, h]``) and its checks.
flow
    Dense optical flow (OpenCV DIS or Farneback) reduced to one motion vector per region
    per frame, with the camera's motion removed.
correlate
    Correlation tables between regions and the lag of motion behind the commanded pulls.
report
    The printed tables, ``correlation.csv``, ``signals.csv`` and ``report.json``.
plots
    ``correlation.png`` and ``signals.png``.
"""
