//! User input of the analysis stage (thesis §2.3.1.3): per vehicle, keyframes
//! with a window around the vehicle and its shadow and a mask polygon, and
//! their validation.

use serde::{Deserialize, Serialize};
use vsynth_core::geometry::{polygon_area, self_intersects, Point};

use crate::TrafficError;

/// An axis-aligned window in image coordinates (pixel centres at integers):
/// it covers `x0..x1` × `y0..y1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self { x0, y0, x1, y1 }
    }
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }
    pub fn centre(&self) -> Point {
        [(self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0]
    }
    /// True when the window lies inside a `w`×`h` image (edges at -0.5 and w-0.5).
    pub fn inside(&self, w: u32, h: u32) -> bool {
        self.x0 >= -0.5 && self.y0 >= -0.5 && self.x1 <= w as f64 - 0.5 && self.y1 <= h as f64 - 0.5
    }
    /// Intersection over union with another rectangle.
    pub fn iou(&self, o: &Rect) -> f64 {
        let ix = (self.x1.min(o.x1) - self.x0.max(o.x0)).max(0.0);
        let iy = (self.y1.min(o.y1) - self.y0.max(o.y0)).max(0.0);
        let inter = ix * iy;
        let uni = self.width() * self.height() + o.width() * o.height() - inter;
        if uni > 0.0 {
            inter / uni
        } else {
            0.0
        }
    }
}

/// One user keyframe of a vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// Frame index in the source video.
    pub frame: u64,
    /// Window around the vehicle and its shadow.
    pub window: Rect,
    /// Mask polygon of the vehicle in image coordinates (≥ 3 vertices, simple, inside the window).
    pub mask: Vec<Point>,
}

/// The annotation of one vehicle: at least three keyframes in increasing frame order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleAnnotation {
    /// Optional user id; errors and the scene name the vehicle by it (else by index).
    #[serde(default)]
    pub id: Option<String>,
    /// Optional lane index; when absent lanes are found by clustering trajectories.
    #[serde(default)]
    pub lane: Option<usize>,
    pub keyframes: Vec<Keyframe>,
}

impl VehicleAnnotation {
    /// The name used in errors: the id, else `#index`.
    pub fn name(&self, index: usize) -> String {
        match &self.id {
            Some(id) => format!("{id:?} (#{index})"),
            None => format!("#{index}"),
        }
    }
}

/// Lanes a road may have (lane indices are `0..MAX_LANES`).
pub const MAX_LANES: usize = 64;

/// Check annotations against a `width`×`height` video of `frame_count` frames.
pub fn validate_annotations(
    vehicles: &[VehicleAnnotation],
    width: u32,
    height: u32,
    frame_count: u64,
) -> Result<(), TrafficError> {
    if vehicles.is_empty() {
        return Err(TrafficError::invalid(
            "vehicles",
            "at least one vehicle",
            "none",
        ));
    }
    for (vi, v) in vehicles.iter().enumerate() {
        let name = v.name(vi);
        if let Some(lane) = v.lane.filter(|&l| l >= MAX_LANES) {
            return Err(TrafficError::invalid_vehicle(
                &name,
                "lane",
                format!("a lane index below {MAX_LANES}"),
                lane,
            ));
        }
        if v.keyframes.len() < 3 {
            return Err(TrafficError::invalid_vehicle(
                &name,
                "keyframes",
                "at least 3 keyframes",
                v.keyframes.len(),
            ));
        }
        for (ki, k) in v.keyframes.iter().enumerate() {
            let f = |s: &str| format!("keyframes[{ki}].{s}");
            if k.frame >= frame_count {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("frame"),
                    format!("a frame index below {frame_count}"),
                    k.frame,
                ));
            }
            if ki > 0 && k.frame <= v.keyframes[ki - 1].frame {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("frame"),
                    format!(
                        "a frame after keyframe {} (frame {})",
                        ki - 1,
                        v.keyframes[ki - 1].frame
                    ),
                    k.frame,
                ));
            }
            let r = &k.window;
            let finite = [r.x0, r.y0, r.x1, r.y1].iter().all(|c| c.is_finite());
            if !finite || r.width() < 2.0 || r.height() < 2.0 {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("window"),
                    "a finite window at least 2×2 pixels with x0 < x1, y0 < y1",
                    format!("{r:?}"),
                ));
            }
            if !r.inside(width, height) {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("window"),
                    format!("a window inside the {width}×{height} frame"),
                    format!("{r:?}"),
                ));
            }
            if k.mask.len() < 3 {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("mask"),
                    "a polygon with at least 3 vertices",
                    format!("{} vertices", k.mask.len()),
                ));
            }
            if k.mask
                .iter()
                .any(|p| !p[0].is_finite() || !p[1].is_finite())
            {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("mask"),
                    "finite vertices",
                    "NaN or infinity",
                ));
            }
            if self_intersects(&k.mask) {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("mask"),
                    "a simple (non-self-intersecting) polygon",
                    "a self-intersecting polygon",
                ));
            }
            if polygon_area(&k.mask) < 1.0 {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    f("mask"),
                    "a polygon enclosing at least 1 pixel",
                    format!("area {:.3}", polygon_area(&k.mask)),
                ));
            }
            if let Some((i, p)) = k.mask.iter().enumerate().find(|(_, p)| {
                p[0] < r.x0 - 0.5 || p[0] > r.x1 + 0.5 || p[1] < r.y0 - 0.5 || p[1] > r.y1 + 0.5
            }) {
                return Err(TrafficError::invalid_vehicle(
                    &name,
                    format!("keyframes[{ki}].mask[{i}]"),
                    format!("a vertex inside the window {r:?}"),
                    format!("{p:?}"),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kf(frame: u64, x: f64) -> Keyframe {
        Keyframe {
            frame,
            window: Rect::new(x, 10.0, x + 20.0, 30.0),
            mask: vec![
                [x + 2.0, 12.0],
                [x + 18.0, 12.0],
                [x + 18.0, 28.0],
                [x + 2.0, 28.0],
            ],
        }
    }

    fn good() -> VehicleAnnotation {
        VehicleAnnotation {
            id: Some("red".into()),
            lane: None,
            keyframes: vec![kf(0, 10.0), kf(5, 30.0), kf(9, 50.0)],
        }
    }

    fn field_of(e: TrafficError) -> (Option<String>, String) {
        match e {
            TrafficError::InvalidInput { vehicle, field, .. } => (vehicle, field),
            e => panic!("unexpected {e}"),
        }
    }

    #[test]
    fn a_well_formed_annotation_passes() {
        validate_annotations(&[good()], 100, 50, 10).unwrap();
    }

    #[test]
    fn each_kind_of_bad_input_names_the_vehicle_and_field() {
        let mut a = good();
        a.keyframes[1].frame = 0;
        let (v, f) = field_of(validate_annotations(&[good(), a], 100, 50, 10).unwrap_err());
        assert_eq!(v.as_deref(), Some("\"red\" (#1)"));
        assert_eq!(f, "keyframes[1].frame");

        let mut a = good();
        a.keyframes[2].window.x1 = 150.0;
        assert_eq!(
            field_of(validate_annotations(&[a], 100, 50, 10).unwrap_err()).1,
            "keyframes[2].window"
        );

        let mut a = good();
        a.keyframes[0].mask.truncate(2);
        assert_eq!(
            field_of(validate_annotations(&[a], 100, 50, 10).unwrap_err()).1,
            "keyframes[0].mask"
        );

        let mut a = good();
        a.keyframes[0].mask.swap(1, 2);
        let e = validate_annotations(&[a], 100, 50, 10).unwrap_err();
        assert!(e.to_string().contains("self-intersecting"), "{e}");

        let mut a = good();
        a.keyframes[0].mask[0] = [0.0, 0.0];
        assert_eq!(
            field_of(validate_annotations(&[a], 100, 50, 10).unwrap_err()).1,
            "keyframes[0].mask[0]"
        );

        let mut a = good();
        a.keyframes.pop();
        assert_eq!(
            field_of(validate_annotations(&[a], 100, 50, 10).unwrap_err()).1,
            "keyframes"
        );

        let mut a = good();
        a.keyframes[2].frame = 10;
        assert_eq!(
            field_of(validate_annotations(&[a], 100, 50, 10).unwrap_err()).1,
            "keyframes[2].frame"
        );
    }
}
