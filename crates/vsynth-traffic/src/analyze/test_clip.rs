//! A small synthetic clip for the analysis' unit tests: two boxes driving
//! across a textured road, each annotated with three exact keyframes.

use vsynth_core::video::MemorySource;
use vsynth_core::Frame;

use crate::annotation::{Keyframe, Rect, VehicleAnnotation};

pub const CLIP_W: u32 = 64;
pub const CLIP_H: u32 = 48;
pub const CLIP_FRAMES: u64 = 24;

/// Box `v` at frame `t`: `[x0, y0, x1, y1]` in pixels.
pub fn box_at(v: usize, t: u64) -> [f64; 4] {
    let t = t as f64;
    match v {
        0 => [4.0 + 1.5 * t, 8.0, 14.0 + 1.5 * t, 16.0],
        _ => [50.0 - 1.2 * t, 28.0, 60.0 - 1.2 * t, 38.0],
    }
}

fn colour(v: usize, x: u32, y: u32) -> [u8; 3] {
    let s = ((x * 7 + y * 3) % 11) as u8 * 4;
    match v {
        0 => [200, 30 + s, 20],
        _ => [20 + s, 40, 190],
    }
}

fn background(x: u32, y: u32) -> [u8; 3] {
    let n = ((x * 13 + y * 29) % 17) as u8;
    [90 + n, 95 + n, 100 + n]
}

/// The frames and the annotations (keyframes 0, middle, last).
pub fn clip() -> (MemorySource, Vec<VehicleAnnotation>) {
    let frames: Vec<Frame> = (0..CLIP_FRAMES)
        .map(|t| {
            Frame::from_fn(CLIP_W, CLIP_H, |x, y| {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                for v in 0..2 {
                    let b = box_at(v, t);
                    // A pixel's halo around the annotated box: every pixel
                    // the mask polygon touches is the vehicle's in that frame.
                    if px >= b[0] - 1.0 && px < b[2] + 1.0 && py >= b[1] - 1.0 && py < b[3] + 1.0 {
                        return image::Rgb(colour(v, x, y));
                    }
                }
                image::Rgb(background(x, y))
            })
        })
        .collect();
    let annotations = (0..2)
        .map(|v| VehicleAnnotation {
            id: Some(format!("box{v}")),
            lane: None,
            keyframes: [0, CLIP_FRAMES / 2, CLIP_FRAMES - 1]
                .iter()
                .map(|&t| {
                    let b = box_at(v, t);
                    Keyframe {
                        frame: t,
                        window: Rect::new(b[0] - 2.0, b[1] - 2.0, b[2] + 2.0, b[3] + 2.0),
                        mask: vec![[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]],
                    }
                })
                .collect(),
        })
        .collect();
    (
        MemorySource::new(frames, 25.0).expect("equal frame sizes"),
        annotations,
    )
}
