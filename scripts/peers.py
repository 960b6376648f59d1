#!/usr/bin/env python3
"""Peers of `vsynth bench peers`: the classic implementations, timed on the inputs vsynth wrote.

Usage: python3 scripts/peers.py REQUEST.json  →  one JSON object on stdout.

The request names a pair, the number of repetitions, the thread counts and the
raw input files (little-endian, C order, shapes given in the request). The
answer holds every repetition's time in milliseconds per thread count
(`times_ms[method][threads]`), their medians (`median_ms`), and the peer's
outputs (small ones inline, large ones written to the `out` paths of the
request) so that quality is scored on the Rust side against the truth.

Exit status 3 with {"error": ...} when numpy or OpenCV is missing: the bench
reports the pair as skipped, never as a pass.
"""

import json
import sys
import time


def fail(msg, code=3):
    print(json.dumps({"error": msg}))
    sys.exit(code)


try:
    import numpy as np
except Exception as e:  # pragma: no cover - depends on the machine
    fail(f"numpy unavailable: {e}")

try:
    import cv2
except Exception as e:  # pragma: no cover
    cv2 = None
    CV2_ERROR = str(e)


def need_cv2():
    if cv2 is None:
        fail(f"cv2 unavailable: {CV2_ERROR}")


def load(spec):
    """A raw array: {"path", "dtype", "shape"}."""
    return np.fromfile(spec["path"], dtype=np.dtype(spec["dtype"]).newbyteorder("<")).reshape(
        spec["shape"]
    )


def timed(reps, fn):
    """Run `fn` `reps` times; (times in ms, last result)."""
    times, out = [], None
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t) * 1000.0)
    return times, out


def per_threads(req, fn, methods):
    """times_ms[method][threads] and the last output of each method."""
    times, outs = {}, {}
    for m in methods:
        times[m] = {}
        for t in req["threads"]:
            if cv2 is not None:
                cv2.setNumThreads(int(t))
            ts, out = timed(req["reps"], lambda: fn(m))
            times[m][str(t)] = ts
            outs[m] = out
    return times, outs


def medians(times):
    return {m: {t: float(np.median(v)) for t, v in by_t.items()} for m, by_t in times.items()}


def homography(req):
    need_cv2()
    src = load(req["inputs"]["src"]).astype(np.float64)
    dst = load(req["inputs"]["dst"]).astype(np.float64)
    p = req["params"]
    flags = {"ransac": cv2.RANSAC, "magsac": cv2.USAC_MAGSAC}

    def run(m):
        h, mask = cv2.findHomography(
            src, dst, flags[m], p["threshold_px"], maxIters=p["max_iterations"], confidence=p["confidence"]
        )
        return h, mask

    times, outs = per_threads(req, run, ["ransac", "magsac"])
    out = {}
    for m, (h, mask) in outs.items():
        out[m] = {
            "h": None if h is None else [[float(v) for v in row] for row in h],
            "inliers": 0 if mask is None else int(mask.sum()),
        }
    return times, out


def lk(req):
    need_cv2()
    a = load(req["inputs"]["prev"])
    b = load(req["inputs"]["next"])
    pts = load(req["inputs"]["points"]).astype(np.float32).reshape(-1, 1, 2)
    p = req["params"]
    win = 2 * p["window_radius"] + 1
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, p["max_iterations"], p["epsilon"])

    def run(_m):
        return cv2.calcOpticalFlowPyrLK(a, b, pts, None, winSize=(win, win), maxLevel=p["levels"] - 1, criteria=crit)

    times, outs = per_threads(req, run, ["pyrlk"])
    nxt, status, _err = outs["pyrlk"]
    return times, {
        "pyrlk": {
            "points": [[float(q[0]), float(q[1])] for q in nxt.reshape(-1, 2)],
            "status": [int(s) for s in status.reshape(-1)],
        }
    }


def poisson(req):
    need_cv2()
    src = load(req["inputs"]["src"])
    dst = load(req["inputs"]["dst"])
    mask = load(req["inputs"]["mask"])
    center = tuple(int(v) for v in req["params"]["center"])

    def run(_m):
        # OpenCV 5.1's seamlessClone writes into the mask it is given: a copy each time.
        return cv2.seamlessClone(src, dst, mask.copy(), center, cv2.NORMAL_CLONE)

    times, outs = per_threads(req, run, ["normal_clone"])
    outs["normal_clone"].astype(np.uint8).tofile(req["out"]["image"])
    return times, {"normal_clone": {"shape": list(outs["normal_clone"].shape)}}


def register(req):
    need_cv2()
    frames = load(req["inputs"]["frames"])
    out = {}
    times = {}
    for run_spec in req["params"]["runs"]:
        k = run_spec["frames"]
        sub = [np.ascontiguousarray(frames[i]) for i in range(min(k, len(frames)))]
        name = f"stitcher_{k}"
        status = {}

        def run(_m):
            st = cv2.Stitcher.create(cv2.Stitcher_PANORAMA)
            s, pano = st.stitch(sub)
            status["s"] = int(s)
            status["shape"] = None if pano is None else list(pano.shape)
            return s

        sub_req = dict(req, reps=run_spec["reps"], threads=run_spec["threads"])
        t, _ = per_threads(sub_req, run, [name])
        times.update(t)
        out[name] = {"frames": len(sub), "status": status.get("s"), "pano_shape": status.get("shape")}
    return times, out


def median(req):
    a = load(req["inputs"]["frames"])

    def run(_m):
        return np.median(a, axis=0)

    times, outs = per_threads(req, run, ["np_median"])
    # The lower median (vsynth's definition for an even count), untimed, for the exactness check.
    k = (a.shape[0] - 1) // 2
    lower = np.partition(a, k, axis=0)[k]
    lower.astype(np.uint8).tofile(req["out"]["lower_median"])
    m = outs["np_median"]
    # np.median averages the two middle values for an even count: it must lie between them.
    return times, {"np_median": {"max_above_lower": float((m - lower).max()), "min_above_lower": float((m - lower).min())}}


PAIRS = {"homography": homography, "lk": lk, "poisson": poisson, "register": register, "median": median}


def main():
    if len(sys.argv) != 2:
        fail("usage: peers.py REQUEST.json", 2)
    with open(sys.argv[1]) as f:
        req = json.load(f)
    pair = req.get("pair")
    if pair not in PAIRS:
        fail(f"unknown pair {pair!r}", 2)
    if cv2 is not None:
        cv2.setNumThreads(max(req["threads"]))
    times, outputs = PAIRS[pair](req)
    print(
        json.dumps(
            {
                "pair": pair,
                "peer": f"opencv {cv2.__version__}" if cv2 is not None else f"numpy {np.__version__}",
                "numpy": np.__version__,
                "times_ms": times,
                "median_ms": medians(times),
                "outputs": outputs,
            }
        )
    )


if __name__ == "__main__":
    main()
