#!/usr/bin/env python3
"""Read the ground truth of a `traffic.synthesize` job back with the
evaluation tools' own parsers (run by tests/ground_truth.rs).

    python3 scripts/check_ground_truth.py DIR

DIR holds the job's outputs: ground_truth.json, ground_truth_coco.json,
ground_truth_mot.csv, ground_truth_mot_trackeval.zip, ground_truth_kitti.txt,
instance_masks.zip. Needs `pip install pycocotools motmetrics pillow`.
Prints a JSON summary; exits 1 on the first mismatch.
"""
import configparser
import io
import json
import sys
import zipfile
from pathlib import Path

import motmetrics as mm
import numpy as np
from PIL import Image
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

# motmetrics 1.4.0 (the latest release) calls np.asfarray, removed in NumPy 2.
if not hasattr(np, "asfarray"):
    np.asfarray = lambda a, dtype=np.float64: np.asarray(a, dtype=dtype)


def fail(msg):
    print(f"ground truth check failed: {msg}", file=sys.stderr)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)


def main(d: Path):
    truth = json.loads((d / "ground_truth.json").read_text())
    frames = len(truth)
    visible = {  # (0-based frame, public id) -> object truth
        (t["frame"], o["track_id"] + 1): o
        for t in truth
        for o in t["objects"]
        if o["bbox"] is not None
    }
    check(visible, "no visible vehicle in the ground truth")

    # Instance masks: 16-bit PNGs, pixel = public id.
    masks = {}
    with zipfile.ZipFile(d / "instance_masks.zip") as z:
        names = sorted(z.namelist())
        check(len(names) == frames, f"{len(names)} mask PNGs for {frames} frames")
        for n in names:
            img = Image.open(io.BytesIO(z.read(n)))
            check(img.mode.startswith("I;16") or img.mode == "I", f"{n} is {img.mode}, not 16-bit")
            masks[int(n.split(".")[0])] = np.array(img, dtype=np.int64)
    for (f, tid), o in visible.items():
        n = int((masks[f] == tid).sum())
        check(n == o["visible_pixels"], f"frame {f} id {tid}: {n} mask pixels, truth {o['visible_pixels']}")

    # COCO through pycocotools: every RLE decodes to exactly the PNG mask.
    coco = COCO(str(d / "ground_truth_coco.json"))
    cats = coco.loadCats(coco.getCatIds())
    check([(c["id"], c["name"]) for c in cats] == [(3, "car")], f"categories {cats}")
    check(len(coco.getImgIds()) == frames, "one COCO image per frame")
    anns = coco.loadAnns(coco.getAnnIds())
    check(len(anns) == len(visible), f"{len(anns)} COCO annotations, {len(visible)} visible vehicles")
    for a in anns:
        img = coco.loadImgs(a["image_id"])[0]
        f, tid = img["frame_index"], a["track_id"]
        check(a["attributes"]["track_id"] == tid, "attributes.track_id differs from track_id")
        m = coco.annToMask(a)
        check(m.shape == masks[f].shape, f"mask shape {m.shape}")
        check(np.array_equal(m.astype(bool), masks[f] == tid), f"RLE of frame {f} id {tid} differs from the PNG mask")
        check(int(mask_utils.area(a["segmentation"])) == a["area"], "area differs from the RLE area")
        bb = mask_utils.toBbox(a["segmentation"]).tolist()
        check(np.allclose(bb, a["bbox"]), f"bbox {a['bbox']} differs from the RLE box {bb}")
    # The truth scored against itself with COCOeval: AP = 1 for masks and boxes.
    dets = [dict(image_id=a["image_id"], category_id=3, segmentation=a["segmentation"], bbox=a["bbox"], score=1.0) for a in anns]
    ap = {}
    for iou in ("segm", "bbox"):
        ev = COCOeval(coco, coco.loadRes(dets), iou)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
        ap[iou] = float(ev.stats[0])
        check(ap[iou] > 0.99, f"COCOeval {iou} AP of the truth against itself is {ap[iou]}")

    # MOT through motmetrics' MOT16/17 loader and the TrackEval layout.
    with zipfile.ZipFile(d / "ground_truth_mot_trackeval.zip") as z:
        inis = [n for n in z.namelist() if n.endswith("/seqinfo.ini")]
        check(len(inis) == 1, f"seqinfo.ini entries: {z.namelist()}")
        seq = inis[0].split("/")[0]
        ini = configparser.ConfigParser()
        ini.read_string(z.read(inis[0]).decode())
        check(ini["Sequence"]["name"] == seq, "seqinfo name differs from the folder")
        check(int(ini["Sequence"]["seqLength"]) == frames, "seqLength differs from the frame count")
        gt_txt = z.read(f"{seq}/gt/gt.txt").decode()
    check(gt_txt == (d / "ground_truth_mot.csv").read_text(), "gt/gt.txt differs from ground_truth_mot")
    gt = mm.io.loadtxt(io.StringIO(gt_txt), fmt="mot16")
    check(len(gt) == len(visible), f"{len(gt)} MOT rows, {len(visible)} visible vehicles")
    check(set(gt["ClassId"].astype(int)) == {3}, f"MOT classes {set(gt['ClassId'])} (car is 3)")
    for (frame, tid), row in gt.iterrows():
        o = visible[(frame - 1, tid)]
        check(abs(row["Visibility"] - o["visible_fraction"]) < 1e-3, f"visibility of frame {frame} id {tid}")
        # gt.txt is 1-based (vsynth centre coordinates + 1.5); motmetrics subtracts 1.
        x, y, w, h = o["full_bbox"]
        want = [x + 0.5, y + 0.5, w, h]
        got = [row["X"], row["Y"], row["Width"], row["Height"]]
        check(np.allclose(got, want, atol=0.006), f"MOT box {got} of frame {frame} id {tid} is not the full box {want}")
    acc = mm.utils.compare_to_groundtruth(gt, gt, "iou", distth=0.5)
    summary = mm.metrics.create().compute(acc, metrics=["mota", "idf1", "num_switches"], name="self")
    mota, idf1 = float(summary["mota"].iloc[0]), float(summary["idf1"].iloc[0])
    check(mota == 1.0 and idf1 == 1.0, f"motmetrics of the truth against itself: MOTA {mota}, IDF1 {idf1}")

    # KITTI tracking labels: 17 columns, Car, the same ids and frames.
    rows = [l.split() for l in (d / "ground_truth_kitti.txt").read_text().splitlines() if l.strip()]
    check(len(rows) == len(visible), f"{len(rows)} KITTI rows")
    for r in rows:
        check(len(r) == 17 and r[2] == "Car", f"KITTI row {r}")
        check((int(r[0]), int(r[1])) in visible, f"KITTI row {r} names no visible vehicle")
        l, t, rt, b = map(float, r[6:10])
        check(0 <= l <= rt and 0 <= t <= b, f"KITTI box {r[6:10]}")

    print(json.dumps({
        "frames": frames, "annotations": len(anns), "mot_rows": len(gt),
        "coco_ap_segm": ap["segm"], "coco_ap_bbox": ap["bbox"], "mota": mota, "idf1": idf1,
        "kitti_rows": len(rows),
    }))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
