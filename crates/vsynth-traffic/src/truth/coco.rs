//! COCO instance annotations of a synthesised video, with the exact
//! per-vehicle masks as compressed RLE segmentations (the `counts` string
//! `pycocotools.mask.decode` reads).
//!
//! - `images`: one per frame, `id` = frame + 1, `file_name` = `{frame:06}.png`
//!   (0-based, as the instance-mask ZIP), `frame_index` = frame.
//! - `annotations`: one per vehicle with at least one visible pixel:
//!   `segmentation {size: [h, w], counts}` (column-major RLE of the visible
//!   pixels), `bbox` `[x, y, w, h]` of the visible pixels, `area` = visible
//!   pixel count, `iscrowd` 0, `track_id` and `attributes.track_id` (the public
//!   id, as CVAT's COCO import reads it), `attributes.occluded`, visibility.
//! - `categories`: `car` with COCO's own id ([`CATEGORY_CAR`] = 3), so a
//!   detector trained on COCO is evaluated without remapping.

use std::io::Write;

use serde_json::{json, Value};

use super::FrameTruth;

/// COCO 2017 category id of `car`.
pub const CATEGORY_CAR: u64 = 3;

/// Column-major (Fortran order) run lengths of the pixels labelled `id` in a
/// `width`×`height` label image: alternating runs of 0s and 1s, starting with 0s.
/// `bbox` (inclusive `[x0, y0, x1, y1]`) bounds the pixels labelled `id`.
pub fn rle_counts(
    labels: &[u32],
    width: usize,
    height: usize,
    id: u32,
    bbox: [usize; 4],
) -> Vec<u64> {
    let total = (width * height) as u64;
    // Runs of 1s as half-open column-major intervals, merged when adjacent.
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let [x0, y0, x1, y1] = bbox;
    for x in x0..=x1.min(width.saturating_sub(1)) {
        let mut start: Option<u64> = None;
        for y in y0..=y1.min(height.saturating_sub(1)) {
            let p = (x * height + y) as u64;
            let on = labels.get(y * width + x) == Some(&id);
            match (on, start) {
                (true, None) => start = Some(p),
                (false, Some(s)) => {
                    push_run(&mut runs, s, p);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            push_run(&mut runs, s, (x * height + y1.min(height - 1) + 1) as u64);
        }
    }
    let mut counts = Vec::with_capacity(2 * runs.len() + 1);
    let mut at = 0u64;
    for (s, e) in runs {
        counts.push(s - at);
        counts.push(e - s);
        at = e;
    }
    counts.push(total - at);
    counts
}

fn push_run(runs: &mut Vec<(u64, u64)>, s: u64, e: u64) {
    match runs.last_mut() {
        Some(last) if last.1 == s => last.1 = e,
        _ => runs.push((s, e)),
    }
}

/// The compressed RLE string of pycocotools (`maskApi.c` `rleToString`):
/// each count (minus the count two before it, from the third on) in 5-bit
/// groups with a continuation bit, offset by 48.
pub fn rle_string(counts: &[u64]) -> String {
    let mut s = String::new();
    for (i, &c) in counts.iter().enumerate() {
        let mut x = c as i64;
        if i > 2 {
            x -= counts[i - 2] as i64;
        }
        loop {
            let mut ch = x & 0x1f;
            x >>= 5;
            let more = if ch & 0x10 != 0 { x != -1 } else { x != 0 };
            if more {
                ch |= 0x20;
            }
            s.push((ch as u8 + 48) as char);
            if !more {
                break;
            }
        }
    }
    s
}

/// Builds a COCO document frame by frame. Only each entry's compact JSON
/// text is kept (never a mask, nor a `Value` tree: ~0.7 kB per annotation).
#[derive(Debug, Default)]
pub struct CocoWriter {
    images: Vec<String>,
    annotations: Vec<String>,
}

impl CocoWriter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one frame's image entry and annotations.
    pub fn push(&mut self, t: &FrameTruth) {
        let (w, h) = (t.width as usize, t.height as usize);
        self.images.push(
            json!({
                "id": t.frame + 1, "file_name": format!("{:06}.png", t.frame),
                "width": t.width, "height": t.height, "frame_index": t.frame,
            })
            .to_string(),
        );
        for o in &t.objects {
            let Some(b) = o.bbox else { continue };
            let bb = [
                b[0] as usize,
                b[1] as usize,
                (b[0] + b[2]) as usize - 1,
                (b[1] + b[3]) as usize - 1,
            ];
            let counts = if t.instance_mask.len() == w * h {
                rle_counts(&t.instance_mask, w, h, o.public_id() as u32, bb)
            } else {
                vec![(w * h) as u64]
            };
            let occluded = o.visible_fraction < 0.999;
            let a = json!({
                "id": self.annotations.len() + 1, "image_id": t.frame + 1, "category_id": CATEGORY_CAR,
                "segmentation": {"size": [t.height, t.width], "counts": rle_string(&counts)},
                "bbox": b, "area": o.visible_pixels, "iscrowd": 0,
                "track_id": o.public_id(),
                "attributes": {"track_id": o.public_id(), "occluded": occluded, "keyframe": true},
                "visible_fraction": o.visible_fraction, "stopped": o.stopped, "reversing": o.reversing,
            });
            self.annotations.push(a.to_string());
        }
    }

    /// Write the finished document (compact JSON) to `out`.
    pub fn write_to<W: Write>(self, mut out: W) -> std::io::Result<W> {
        let list = |out: &mut W, name: &str, items: &[String]| -> std::io::Result<()> {
            write!(out, ",\"{name}\":[")?;
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.write_all(b",")?;
                }
                out.write_all(item.as_bytes())?;
            }
            out.write_all(b"]")
        };
        out.write_all(
            br#"{"info":{"description":"vsynth traffic.synthesize ground truth (exact masks)"}"#,
        )?;
        list(&mut out, "images", &self.images)?;
        list(&mut out, "annotations", &self.annotations)?;
        let cats = json!([{"id": CATEGORY_CAR, "name": "car", "supercategory": "vehicle"}]);
        write!(out, ",\"categories\":{cats}}}")?;
        out.flush()?;
        Ok(out)
    }

    /// The finished document as a value.
    pub fn finish(self) -> Value {
        let bytes = self.write_to(Vec::new()).unwrap_or_default();
        serde_json::from_slice(&bytes).unwrap_or(Value::Null)
    }
}

/// COCO document of a whole video (see the module docs).
pub fn export_coco(frames: &[FrameTruth]) -> Value {
    let mut w = CocoWriter::new();
    frames.iter().for_each(|t| w.push(t));
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::tests::truth;

    /// Inverse of [`rle_string`] (pycocotools `rleFrString`).
    fn decode_string(s: &str) -> Vec<u64> {
        let b = s.as_bytes();
        let (mut p, mut out) = (0, Vec::<i64>::new());
        while p < b.len() {
            let (mut x, mut k, mut more) = (0i64, 0, true);
            while more {
                let c = b[p] as i64 - 48;
                x |= (c & 0x1f) << (5 * k);
                more = c & 0x20 != 0;
                p += 1;
                k += 1;
                if !more && (c & 0x10) != 0 {
                    x |= -1 << (5 * k);
                }
            }
            if out.len() > 2 {
                x += out[out.len() - 2];
            }
            out.push(x);
        }
        out.into_iter().map(|v| v as u64).collect()
    }

    fn decode_counts(counts: &[u64], w: usize, h: usize) -> Vec<bool> {
        let mut col = Vec::new();
        for (i, c) in counts.iter().enumerate() {
            col.extend(std::iter::repeat_n(i % 2 == 1, *c as usize));
        }
        let mut out = vec![false; w * h];
        for (p, v) in col.into_iter().enumerate() {
            out[(p % h) * w + p / h] = v;
        }
        out
    }

    #[test]
    fn rle_decodes_back_to_the_exact_mask() {
        let (w, h) = (7, 5);
        let mut labels = vec![0u32; w * h];
        // An L shape touching the bottom edge and a hole, plus another vehicle.
        for (x, y) in [(1, 3), (1, 4), (2, 4), (3, 4), (2, 0), (2, 1), (3, 0)] {
            labels[y * w + x] = 4;
        }
        labels[2 * w + 2] = 9;
        let counts = rle_counts(&labels, w, h, 4, [1, 0, 3, 4]);
        assert_eq!(counts.iter().sum::<u64>(), (w * h) as u64);
        let mask = decode_counts(&counts, w, h);
        for (i, l) in labels.iter().enumerate() {
            assert_eq!(mask[i], *l == 4, "pixel {i}");
        }
        assert_eq!(decode_string(&rle_string(&counts)), counts);
    }

    #[test]
    fn runs_continue_across_columns_when_the_box_spans_the_full_height() {
        let (w, h) = (3, 2);
        let labels = vec![0, 1, 0, 1, 1, 0];
        // Column-major: (0,0)=0 (0,1)=1 (1,0)=1 (1,1)=1 (2,0)=0 (2,1)=0.
        assert_eq!(rle_counts(&labels, w, h, 1, [0, 0, 1, 1]), vec![1, 3, 2]);
    }

    #[test]
    fn the_rle_string_matches_pycocotools_for_large_and_decreasing_counts() {
        // Reference strings from pycocotools.mask.encode: a full 5×6 mask, and a
        // 40×50 mask with pixel (0, 0) and rows 10..30 × columns 5..45 set.
        assert_eq!(rle_string(&[0, 30]), "0n0");
        let (w, h) = (50, 40);
        let mut labels = vec![0u32; w * h];
        labels[0] = 1;
        for y in 10..30 {
            for x in 5..45 {
                labels[y * w + x] = 1;
            }
        }
        let counts = rle_counts(&labels, w, h, 1, [0, 0, 44, 29]);
        assert_eq!(rle_string(&counts), format!("01a6c0SJ{}n5", "0".repeat(77)));
        let counts = [1000, 5, 2000, 3, 1];
        assert_eq!(decode_string(&rle_string(&counts)), counts);
    }

    #[test]
    fn coco_lists_images_rle_annotations_track_ids_and_the_car_category() {
        let j = export_coco(&[truth()]);
        assert_eq!(j["images"][0]["id"], 5);
        assert_eq!(j["images"][0]["file_name"], "000004.png");
        let a = &j["annotations"][0];
        assert_eq!(a["track_id"], 3);
        assert_eq!(a["attributes"]["track_id"], 3);
        assert_eq!(a["category_id"], 3);
        assert_eq!(a["bbox"][3], 6.0);
        assert_eq!(a["segmentation"]["size"], serde_json::json!([48, 64]));
        let counts = decode_string(a["segmentation"]["counts"].as_str().unwrap());
        let mask = decode_counts(&counts, 64, 48);
        assert_eq!(mask.iter().filter(|m| **m).count(), 30);
        assert!(mask[22 * 64 + 12]);
        assert_eq!(j["categories"][0]["name"], "car");
    }
}
