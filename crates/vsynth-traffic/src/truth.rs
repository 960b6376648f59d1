//! Exact per-frame ground truth of a synthesised video and exporters to
//! MOTChallenge-style CSV and COCO-style JSON.

use serde::{Deserialize, Serialize};

/// Truth of one vehicle in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    /// Stable id of the instance over the video (its scenario index).
    pub track_id: u64,
    /// Model id of the vehicle.
    pub vehicle: String,
    pub lane: usize,
    /// Visible box `[x, y, w, h]` in pixels (inclusive pixel extent of the instance mask); None when invisible.
    pub bbox: Option<[f64; 4]>,
    /// Box of the whole (unoccluded, unclipped) mask polygon `[x, y, w, h]`.
    pub full_bbox: [f64; 4],
    /// Visible mask pixels over the full mask area (after occlusion, other vehicles and the frame border).
    pub visible_fraction: f64,
    /// Visible pixel count.
    pub visible_pixels: u64,
    /// Model time (source frame) the appearance was taken from.
    pub model_time: f64,
    pub distance_m: f64,
    pub speed_mps: f64,
    pub stopped: bool,
    pub reversing: bool,
}

/// Truth of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTruth {
    pub frame: u64,
    pub time_s: f64,
    pub objects: Vec<ObjectTruth>,
    /// Per lane: vehicles slower than 1 m/s (standing in a queue).
    pub queue_length: Vec<usize>,
    pub width: u32,
    pub height: u32,
    /// Instance mask: per pixel 0 = no vehicle, else `track_id + 1` of the visible vehicle.
    #[serde(skip)]
    pub instance_mask: Vec<u32>,
}

impl FrameTruth {
    /// The instance mask as a 16-bit grey PNG (labels saturate at 65535).
    pub fn instance_mask_png(&self) -> Vec<u8> {
        let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(
            self.width,
            self.height,
            |x, y| {
                let v = self
                    .instance_mask
                    .get((y * self.width + x) as usize)
                    .copied()
                    .unwrap_or(0);
                image::Luma([v.min(65535) as u16])
            },
        );
        let mut out = std::io::Cursor::new(Vec::new());
        // Encoding an in-memory 16-bit grey image cannot fail for valid dimensions.
        let _ = img.write_to(&mut out, image::ImageFormat::Png);
        out.into_inner()
    }
}

/// MOTChallenge ground-truth lines (`frame,id,x,y,w,h,1,1,visibility`, frames 1-based) of one frame.
pub fn mot_lines(t: &FrameTruth) -> String {
    let mut s = String::new();
    for o in &t.objects {
        if let Some(b) = o.bbox {
            s.push_str(&format!(
                "{},{},{:.2},{:.2},{:.2},{:.2},1,1,{:.4}\n",
                t.frame + 1,
                o.track_id + 1,
                b[0],
                b[1],
                b[2],
                b[3],
                o.visible_fraction
            ));
        }
    }
    s
}

/// MOTChallenge CSV of a whole video.
pub fn export_mot(frames: &[FrameTruth]) -> String {
    frames.iter().map(mot_lines).collect()
}

/// COCO-style JSON (images, annotations with bbox/area/track id, one `car` category).
/// Image file names follow `{frame:06}.png`.
pub fn export_coco(frames: &[FrameTruth]) -> serde_json::Value {
    let mut images = Vec::new();
    let mut anns = Vec::new();
    let mut next = 1u64;
    for t in frames {
        images.push(serde_json::json!({
            "id": t.frame + 1, "file_name": format!("{:06}.png", t.frame), "width": t.width, "height": t.height,
        }));
        for o in &t.objects {
            if let Some(b) = o.bbox {
                anns.push(serde_json::json!({
                    "id": next, "image_id": t.frame + 1, "category_id": 1, "bbox": b,
                    "area": o.visible_pixels, "iscrowd": 0, "track_id": o.track_id + 1,
                    "visible_fraction": o.visible_fraction, "stopped": o.stopped, "reversing": o.reversing,
                }));
                next += 1;
            }
        }
    }
    serde_json::json!({
        "images": images,
        "annotations": anns,
        "categories": [{"id": 1, "name": "car", "supercategory": "vehicle"}],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> FrameTruth {
        FrameTruth {
            frame: 4,
            time_s: 0.16,
            objects: vec![ObjectTruth {
                track_id: 2,
                vehicle: "a".into(),
                lane: 0,
                bbox: Some([10.0, 20.0, 5.0, 6.0]),
                full_bbox: [10.0, 20.0, 5.0, 8.0],
                visible_fraction: 0.75,
                visible_pixels: 30,
                model_time: 12.5,
                distance_m: 20.0,
                speed_mps: 0.0,
                stopped: true,
                reversing: false,
            }],
            queue_length: vec![1],
            width: 64,
            height: 48,
            instance_mask: vec![0; 64 * 48],
        }
    }

    #[test]
    fn mot_lines_are_one_based_and_carry_visibility() {
        assert_eq!(
            mot_lines(&truth()),
            "5,3,10.00,20.00,5.00,6.00,1,1,0.7500\n"
        );
    }

    #[test]
    fn coco_export_lists_images_annotations_and_the_category() {
        let j = export_coco(&[truth()]);
        assert_eq!(j["images"][0]["id"], 5);
        assert_eq!(j["annotations"][0]["track_id"], 3);
        assert_eq!(j["annotations"][0]["bbox"][3], 6.0);
        assert!(truth().instance_mask_png().starts_with(b"\x89PNG"));
    }
}
