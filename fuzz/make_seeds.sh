#!/usr/bin/env bash
# Regenerate the small committed seed inputs in fuzz/corpus/<target>/seed-*
# from the shared sample data (../shared/data or /work/shared/data) and from
# hand-written snippets. Needs ffmpeg, zip, tar. Each seed stays under ~12 KB.
set -euo pipefail
cd "$(dirname "$0")"
DATA=""
for d in ../../shared/data /work/shared/data; do
  [ -d "$d" ] && DATA="$d" && break
done
C=corpus
mkdir -p $C/{y4m,frame_archive,bvh,asf_amc,skeleton_json,keypoints_json,traffic_annotations,traffic_scenario,camera_path,job_params,tus_metadata}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT

if [ -n "$DATA" ] && command -v ffmpeg >/dev/null; then
  v="$DATA/video/traffic_overpass.avi"
  for pf in yuv420p yuv422p yuv444p gray; do
    ffmpeg -v error -y -i "$v" -vf scale=16:12 -frames:v 2 -pix_fmt $pf -strict -1 "$tmp/$pf.y4m"
    cp "$tmp/$pf.y4m" $C/y4m/seed-real-$pf.y4m
  done
  ffmpeg -v error -y -i "$v" -vf scale=12:8 -frames:v 3 "$tmp/%03d.png"
  ffmpeg -v error -y -i "$v" -vf scale=12:8 -frames:v 1 -q:v 5 "$tmp/still.jpg"
  (cd "$tmp" && zip -q -X frames.zip 001.png 002.png 003.png && zip -q -X -0 stored.zip 001.png 002.png \
     && tar --format=ustar -cf frames.tar 001.png 002.png 003.png)
  cp "$tmp/frames.zip" $C/frame_archive/seed-real-deflate.zip
  cp "$tmp/stored.zip" $C/frame_archive/seed-real-stored.zip
  cp "$tmp/frames.tar" $C/frame_archive/seed-real.tar
  cp "$tmp/001.png" $C/frame_archive/seed-real.png
  cp "$tmp/still.jpg" $C/frame_archive/seed-real.jpg
  # Motion capture: the full hierarchy, the first three frames of motion.
  for b in cmu_131_01_walk mixamo_freebvh mocapbank; do
    awk 'BEGIN{m=0} /^MOTION/{m=1} m==0{print; next} /^Frames:/{print "Frames: 3"; next} /^Frame Time/{print; n=0; next} {if (m==1 && n<3 && NF>0 && $1 !~ /MOTION/) {print; n++} else if ($1 ~ /MOTION/) print}' \
      "$DATA/mocap/$b.bvh" > $C/bvh/seed-real-$b.bvh
  done
  { cat "$DATA/mocap/cmu_12.asf"; printf '\0'; awk 'BEGIN{f=0} /^[0-9]+\r?$/{f++} f<=2{print}' "$DATA/mocap/cmu_02_01_walk.amc"; } \
    > $C/asf_amc/seed-real-cmu.asfamc
fi

cat > $C/bvh/seed-tiny.bvh <<'B'
HIERARCHY
ROOT Hips
{
 OFFSET 0 0 0
 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
 JOINT LeftUpLeg
 {
  OFFSET 1 0 0
  CHANNELS 3 Xrotation Zrotation Yrotation
  End Site
  {
   OFFSET 0 -4 0
  }
 }
}
MOTION
Frames: 2
Frame Time: 0.04
0 10 0 0 0 0 0 0 0
5 10 0 90 0 0 0 0 90
B

# Skeleton sequence and topology documents.
python3 - "$C" <<'PY'
import json, sys, random
c = sys.argv[1]
random.seed(1)
names = ["head","neck","torso","pelvis","r_shoulder","r_elbow","r_wrist","l_shoulder","l_elbow","l_wrist",
         "r_hip","r_knee","r_ankle","l_hip","l_knee","l_ankle","r_hand","l_hand","r_foot","l_foot","chest"]
frames = [{"joints": [[100 + random.random()*20, 50 + i*8.0] for i in range(21)]} for _ in range(3)]
frames[1]["joints"][3] = None
open(f"{c}/skeleton_json/seed-human21.json", "w").write(json.dumps({"fps": 25, "frames": frames}))
open(f"{c}/skeleton_json/seed-topology.json", "w").write(json.dumps(
    {"joints": [{"name": "root", "parent": None}, {"name": "a", "parent": 0}, {"name": "b", "parent": 1}]}))
coco = [{"image_id": i, "category_id": 1, "keypoints": sum(([10.0 + k, 20.0 + k, 0.9] for k in range(17)), []), "score": 0.9} for i in range(2)]
open(f"{c}/keypoints_json/seed-coco17.json", "w").write(json.dumps(coco))
op = {"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": sum(([30.0 + k, 40.0 + 2*k, 0.8] for k in range(25)), [])}]}
open(f"{c}/keypoints_json/seed-openpose25.json", "w").write(json.dumps([op, op]))
open(f"{c}/keypoints_json/seed-openpose25-single.json", "w").write(json.dumps(op))
rect = lambda x, y: {"x0": x, "y0": y, "x1": x + 20, "y1": y + 12}
veh = [{"id": "car", "lane": 0, "keyframes": [
    {"frame": f, "window": rect(10 + f, 100 - f), "mask": [[12 + f, 102 - f], [28 + f, 102 - f], [28 + f, 110 - f], [12 + f, 110 - f]]}
    for f in (0, 10, 20)]}]
open(f"{c}/traffic_annotations/seed-one.json", "w").write(json.dumps(veh))
scen = {"duration_s": 2.0, "fps": 25, "seed": 3, "instances": [
    {"vehicle": "#0", "entry_s": 0.1, "profile": {"initial": 1.0, "phases": [
        {"target": 0.0, "ramp_s": 0.5, "until": {"fraction": 0.5}},
        {"target": -0.5, "ramp_s": 0.2, "until": {"seconds": 1.0}},
        {"target": 1.0, "until": "forever"}]}, "start_fraction": 0.2}]}
open(f"{c}/traffic_scenario/seed-explicit", "wb").write(b"\x00" + json.dumps(scen).encode())
for i, name in enumerate(["normal", "jam", "sudden_stop", "reverse"]):
    open(f"{c}/traffic_scenario/seed-preset-{name}", "wb").write(bytes([2 * i + 1]) + json.dumps(
        {"duration_s": 4.0, "fps": 10.0, "seed": 2, "density": 1.0}).encode())
open(f"{c}/camera_path/seed-keyframes.json", "w").write(json.dumps(
    {"frames": 20, "smoothing": 2.0, "gaps": 5, "keyframes": [
        {"frame": 0, "pan_deg": 0, "tilt_deg": 0, "roll_deg": 0},
        {"frame": 10, "pan_deg": 30, "tilt_deg": -5, "roll_deg": 2}]}))
open(f"{c}/camera_path/seed-stabilise.json", "w").write(json.dumps({"frames": 12, "smoothing": 1.5}))
# Job params: kind selector byte (index in the sorted kind list), flags byte, JSON.
kinds = sorted(["media.probe", "media.transcode", "background.median", "skeleton.import", "sprites.track",
    "sprites.animate", "pose.synthesize", "panorama.register", "panorama.background", "panorama.segment",
    "panorama.augment", "traffic.propose", "traffic.analyze", "traffic.synthesize"])
params = {
    "media.transcode": {"format": "mp4", "fps": 12.5, "width": 32},
    "background.median": {},
    "skeleton.import": {"format": "bvh", "options": {"fps": 30, "min_confidence": 0.1}},
    "sprites.track": {"initial": [[10, 10]] * 21},
    "sprites.animate": {"source_skeletons": {"fps": 25, "frames": frames}, "target_skeletons": {"fps": 25, "frames": frames}},
    "panorama.augment": {"zoom": 0.8, "smoothing": 3, "keyframes": [{"frame": 0, "pan_deg": 10, "tilt_deg": 0, "roll_deg": 0}]},
    "traffic.analyze": {"vehicles": veh},
    "traffic.synthesize": {"preset": "jam", "preset_options": {"duration_s": 5, "density": 2}},
}
for i, k in enumerate(kinds):
    open(f"{c}/job_params/seed-{k}", "wb").write(bytes([i, 1]) + json.dumps(params.get(k, {})).encode())
open(f"{c}/tus_metadata/seed-tus", "w").write("filename d29ybGRfZG9taW5hdGlvbl9wbGFuLnBkZg==,is_confidential,filetype dmlkZW8vbXA0")
PY
ls -la $C/*/ | awk '{s+=$5} END {print s " bytes of seeds"}'
