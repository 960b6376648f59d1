//! Exact per-frame ground truth of a synthesised video (thesis §2.3.2: the
//! synthesis knows every vehicle's mask, so its truth is exact) and its
//! exporters to the formats evaluation tools read: MOTChallenge ([`mot`]),
//! COCO with RLE masks ([`coco`]), KITTI tracking ([`kitti`]) and per-frame
//! 16-bit instance-mask PNGs ([`masks`]).
//!
//! Every format names a vehicle by the same public id, [`ObjectTruth::public_id`]
//! (`track_id + 1`, the value of its pixels in the instance mask), and every
//! exporter is fed frame by frame, so a long video never holds all its masks.

pub mod coco;
pub mod kitti;
pub mod masks;
pub mod mot;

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

impl ObjectTruth {
    /// The id every export names this vehicle by: `track_id + 1` (0 is the
    /// background in the instance masks and not a valid MOT id).
    pub fn public_id(&self) -> u64 {
        self.track_id + 1
    }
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
    /// The instance mask as a 16-bit grey PNG (pixel = public id, 0 =
    /// background; ids above 65535 saturate).
    pub fn instance_mask_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        // Encoding an in-memory 16-bit grey image into a Vec cannot fail for valid dimensions.
        let _ = masks::write_mask_png(self, &mut out);
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 64×48 frame with vehicle track 2 (public id 3) covering a 5×6 block
    /// at (10, 20) of its 5×8 polygon box.
    pub(crate) fn truth() -> FrameTruth {
        let mut instance_mask = vec![0; 64 * 48];
        for y in 20..26 {
            for x in 10..15 {
                instance_mask[y * 64 + x] = 3;
            }
        }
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
            instance_mask,
        }
    }

    #[test]
    fn the_instance_mask_png_holds_the_public_ids() {
        let png = truth().instance_mask_png();
        let img = image::load_from_memory(&png).unwrap().into_luma16();
        assert_eq!(img.dimensions(), (64, 48));
        assert_eq!(img.get_pixel(12, 22).0[0], 3);
        assert_eq!(img.get_pixel(0, 0).0[0], 0);
    }
}
