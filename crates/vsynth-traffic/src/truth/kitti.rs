//! KITTI tracking labels (`label_02/<seq>.txt`, as TrackEval's `Kitti2DBox`
//! and the KITTI devkit read them), one line per visible vehicle and frame:
//!
//! `frame track_id type truncated occluded alpha left top right bottom h w l x y z rotation_y`
//!
//! - `frame` 0-based, `track_id` the public id, `type` `Car`.
//! - `truncated`: fraction of the vehicle's whole box outside the frame (0..1).
//! - `occluded`: 0 fully visible (≥ 95 % of the in-frame mask visible),
//!   1 partly occluded (≥ 50 %), 2 largely occluded; from the exact masks.
//! - the box: the whole vehicle box clipped to the frame (`left top right
//!   bottom` in 0-based pixel-corner coordinates, as COCO: vsynth's centre
//!   coordinates + 0.5, clipped to `0..=width-1`, `0..=height-1` as the KITTI devkit); 2D only, so `alpha` = -10, dimensions -1, location
//!   -1000 and `rotation_y` -10 (KITTI's "not available" values).

use super::FrameTruth;

/// KITTI `occluded` level from the visible share of the in-frame part.
pub fn occlusion_level(visible_in_frame: f64) -> u8 {
    if visible_in_frame >= 0.95 {
        0
    } else if visible_in_frame >= 0.5 {
        1
    } else {
        2
    }
}

/// KITTI tracking lines of one frame.
pub fn kitti_lines(t: &FrameTruth) -> String {
    let (fw, fh) = (t.width as f64, t.height as f64);
    let mut s = String::new();
    for o in t.objects.iter().filter(|o| o.bbox.is_some()) {
        let [x, y, w, h] = o.full_bbox;
        let (x, y) = (x + 0.5, y + 0.5);
        let (l, tp) = (x.max(0.0), y.max(0.0));
        let (r, b) = ((x + w).min(fw - 1.0), (y + h).min(fh - 1.0));
        let full = (w * h).max(1e-9);
        let inside = ((r - l).max(0.0) * (b - tp).max(0.0)).min(full);
        let truncated = (1.0 - inside / full).clamp(0.0, 1.0);
        let visible_in_frame = (o.visible_fraction / (1.0 - truncated).max(1e-9)).min(1.0);
        s.push_str(&format!(
            "{} {} Car {:.2} {} -10 {:.2} {:.2} {:.2} {:.2} -1 -1 -1 -1000 -1000 -1000 -10\n",
            t.frame,
            o.public_id(),
            truncated,
            occlusion_level(visible_in_frame),
            l,
            tp,
            r.max(l),
            b.max(tp)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::tests::truth;

    #[test]
    fn a_kitti_line_names_a_car_with_its_box_and_occlusion() {
        assert_eq!(
            kitti_lines(&truth()),
            "4 3 Car 0.00 1 -10 10.50 20.50 15.50 28.50 -1 -1 -1 -1000 -1000 -1000 -10\n"
        );
    }

    #[test]
    fn a_vehicle_half_out_of_the_frame_is_truncated_and_clipped() {
        let mut t = truth();
        t.objects[0].full_bbox = [-5.5, 20.0, 10.0, 8.0];
        t.objects[0].visible_fraction = 0.5;
        let line = kitti_lines(&t);
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f[3], "0.50");
        assert_eq!(f[4], "0", "the in-frame half is fully visible");
        assert_eq!(&f[6..10], ["0.00", "20.50", "5.00", "28.50"]);
        assert_eq!(f.len(), 17);
    }
}
