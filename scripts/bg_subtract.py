#!/usr/bin/env python3
"""Classic background-subtraction baselines for `vsynth bench panorama`.

OpenCV's MOG2 and KNN background subtractors (default parameters, one
online pass over the clip in frame order, shadows counted as background)
followed by a 3x3 opening, on the frames the bench wrote.

Usage:
    bg_subtract.py FRAMES.rgb WIDTH HEIGHT COUNT OUT_DIR

FRAMES.rgb holds COUNT frames of WIDTH x HEIGHT interleaved 8-bit RGB, one
after the other. For each method M in (mog2, knn) the script writes
OUT_DIR/M.mask: COUNT x HEIGHT x WIDTH bytes, 1 = foreground, 0 = background.
It prints one JSON object on stdout:
    {"opencv": "4.x", "mog2": {"seconds": s}, "knn": {"seconds": s}}
where `seconds` is the wall time of the subtractor and the opening over all
frames (not the file I/O). Exit status 2 when cv2/numpy cannot be imported.
"""

import json
import os
import sys
import time

try:
    import cv2
    import numpy as np
except ImportError as e:  # the caller reports the baseline as skipped
    print(json.dumps({"error": f"cannot import cv2/numpy: {e}"}))
    sys.exit(2)


def run(method, frames):
    if method == "mog2":
        sub = cv2.createBackgroundSubtractorMOG2()
    else:
        sub = cv2.createBackgroundSubtractorKNN()
    kernel = np.ones((3, 3), np.uint8)
    out = np.zeros(frames.shape[:3], np.uint8)
    t = time.perf_counter()
    for i, f in enumerate(frames):
        # OpenCV expects BGR.
        fg = sub.apply(np.ascontiguousarray(f[:, :, ::-1]))
        # 255 = foreground, 127 = shadow (background here), 0 = background.
        m = (fg == 255).astype(np.uint8)
        out[i] = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel)
    return out, time.perf_counter() - t


def main():
    if len(sys.argv) != 6:
        print(__doc__, file=sys.stderr)
        sys.exit(1)
    path, w, h, n, out_dir = sys.argv[1], *map(int, sys.argv[2:5]), sys.argv[5]
    frames = np.fromfile(path, dtype=np.uint8)
    if frames.size != w * h * n * 3:
        print(json.dumps({"error": f"{path}: {frames.size} bytes, expected {w * h * n * 3}"}))
        sys.exit(1)
    frames = frames.reshape(n, h, w, 3)
    report = {"opencv": cv2.__version__}
    for method in ("mog2", "knn"):
        masks, seconds = run(method, frames)
        masks.tofile(os.path.join(out_dir, f"{method}.mask"))
        report[method] = {"seconds": seconds}
    print(json.dumps(report))


if __name__ == "__main__":
    main()
