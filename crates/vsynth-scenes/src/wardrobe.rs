//! A clothed variant of the [`puppet`](crate::puppet) for image-based pose
//! synthesis (thesis §3.4, Figures 3.14–3.15 and 3.21): a shirt and trousers
//! whose folds depend on the pose, rendered in several input poses plus the
//! truth in a target pose, each with exact joints and silhouette mask.
//!
//! The fold pattern is what makes averaging fail (§3.4.2): the creases on each
//! half of the torso are diagonal drag folds whose orientation and phase follow
//! that side's upper-arm angle, sleeve creases follow the elbow bend and trouser
//! creases the knee bend. The default scene has the target's left arm in input
//! 0, its right arm in input 1 and its legs in input 2 (input 3, when asked for,
//! is close to the target but not exact, which exercises ARAP). Each torso
//! half of the truth therefore carries the folds of exactly one input, so a
//! fusion that follows the confident arms reproduces it while averaging ghosts.
//! A button placket down the shirt's middle and fold-free fabric at the waist
//! and hips are the same in every pose: the places where a good fusion puts its seams.

use crate::puppet::{pose_from_angles, rest_angles, Pose, JOINTS, PARENTS};
use image::{GrayImage, Luma, Rgb, RgbImage};

const PI: f32 = std::f32::consts::PI;
const DOWN: f32 = std::f32::consts::FRAC_PI_2;

/// One rendered photo: the image, its exact pose and its silhouette (255 = figure).
#[derive(Debug, Clone)]
pub struct WardrobeShot {
    pub image: RgbImage,
    pub pose: Pose,
    pub mask: GrayImage,
}

/// Inputs in several poses, the truth in the target pose and the clean background plate.
#[derive(Debug, Clone)]
pub struct WardrobeScene {
    pub background: RgbImage,
    pub inputs: Vec<WardrobeShot>,
    pub target: WardrobeShot,
    /// Pixels per puppet unit.
    pub scale: f32,
}

/// Radius (in units) of the clothed capsule drawn for limb `j`.
fn radius(j: usize) -> f32 {
    match j {
        1 | 2 => 0.095,
        3 | 4 => 0.055,
        5 | 9 => 0.045,
        6 | 10 => 0.04,
        7 | 11 => 0.034,
        13 | 17 => 0.06,
        14 | 18 => 0.05,
        15 | 19 => 0.04,
        8 | 12 => 0.025,
        _ => 0.028,
    }
}

/// Signed angle of limb `j` relative to its parent limb (0 for limbs off the root).
fn bend(pose: &Pose, j: usize) -> f32 {
    let ang = |k: usize| -> Option<f32> {
        let p = PARENTS[k]?;
        Some((pose[k][1] - pose[p][1]).atan2(pose[k][0] - pose[p][0]))
    };
    match (ang(j), PARENTS[j].and_then(ang)) {
        (Some(a), Some(b)) => {
            let mut d = a - b;
            while d > PI {
                d -= 2.0 * PI;
            }
            while d < -PI {
                d += 2.0 * PI;
            }
            d
        }
        _ => 0.0,
    }
}

/// Cloth colour of limb `j` at limb coordinates (`along`, `across`, pixels) and
/// at the image point `(x, y)`, given the whole pose (folds depend on it).
fn cloth(pose: &Pose, scale: f32, j: usize, along: f32, across: f32, x: f32, y: f32) -> [f32; 3] {
    let fine = 0.06 * (along * 0.9).sin() * (across * 0.8).cos();
    match j {
        // Shirt torso: drag folds per side, oriented by that side's upper arm.
        1 | 2 | 5 | 9 => {
            let neck = pose[2];
            // A button placket down the middle is the same in every pose; each
            // side of it carries that side's drag folds.
            let dx = x - neck[0];
            if dx.abs() < 0.025 * scale {
                let t = 0.85 + fine;
                return [200.0 * t, 90.0 * t, 80.0 * t];
            }
            let wl = if dx > 0.0 { 1.0 } else { 0.0 }; // left shoulder (5) is on the image right
            let fold = |arm: usize| -> f32 {
                let p = PARENTS[arm].unwrap_or(0);
                let th = (pose[arm][1] - pose[p][1]).atan2(pose[arm][0] - pose[p][0]);
                let (c, s) = (th.cos(), th.sin());
                let u = (x - pose[p][0]) * c + (y - pose[p][1]) * s;
                (u * 0.32 + 2.0 * th).sin()
            };
            // Drag folds fade out towards the waist (the shirt hangs loose there).
            let (pel, up) = (pose[0], (pose[0][1] - neck[1]).max(1.0));
            let hgt = (((pel[1] - y) / up - 0.35) / 0.3).clamp(0.0, 1.0);
            let amp = hgt * hgt * (3.0 - 2.0 * hgt);
            let f = amp * (wl * fold(6) + (1.0 - wl) * fold(10));
            let t = 0.7 + 0.22 * f + fine;
            [190.0 * t, 70.0 * t, 60.0 * t]
        }
        // Sleeves: creases across the arm whose spacing follows the elbow bend.
        6 | 7 | 10 | 11 => {
            let elbow = if j < 9 { bend(pose, 7) } else { bend(pose, 11) };
            let t = 0.7 + 0.2 * (along * (0.35 + 0.25 * elbow.abs()) + 3.0 * elbow).sin() + fine;
            [190.0 * t, 70.0 * t, 60.0 * t]
        }
        // Trousers: knee creases.
        13..=15 | 17..=19 => {
            // The hips (limbs 13, 17) carry no knee creases: a calm waistband.
            let knee = match j {
                14 | 15 => bend(pose, 14),
                18 | 19 => bend(pose, 18),
                _ => 0.0,
            };
            let t = 0.7 + 0.18 * (along * 0.3 + across * 0.2 + 4.0 * knee).sin() + fine;
            [50.0 * t, 70.0 * t, 160.0 * t]
        }
        // Skin (head, hands) and shoes: smooth.
        3 | 4 | 8 | 12 => {
            let t = 0.9 + 0.05 * (along * 0.2).sin();
            [230.0 * t, 190.0 * t, 160.0 * t]
        }
        _ => {
            let t = 0.8 + 0.05 * (along * 0.3).sin();
            [60.0 * t, 50.0 * t, 40.0 * t]
        }
    }
}

/// Render the clothed puppet at `pose` over `background`; also its silhouette.
pub fn render_clothed(background: &RgbImage, pose: &Pose, scale: f32) -> (RgbImage, GrayImage) {
    let mut img = background.clone();
    let (w, h) = (img.width(), img.height());
    let mut cov = vec![0f32; (w * h) as usize];
    // Torso and head first, then legs, then arms on top.
    let order = [
        1, 2, 5, 9, 3, 4, 13, 14, 15, 16, 17, 18, 19, 20, 6, 7, 8, 10, 11, 12,
    ];
    for &j in &order {
        let Some(par) = PARENTS[j] else { continue };
        let (a, b) = (pose[par], pose[j]);
        let r = radius(j) * scale;
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt().max(1e-3);
        let (ux, uy) = (dx / len, dy / len);
        let x0 = (a[0].min(b[0]) - r - 2.0).floor().max(0.0) as u32;
        let x1 = ((a[0].max(b[0]) + r + 2.0).ceil().max(0.0) as u32).min(w.saturating_sub(1));
        let y0 = (a[1].min(b[1]) - r - 2.0).floor().max(0.0) as u32;
        let y1 = ((a[1].max(b[1]) + r + 2.0).ceil().max(0.0) as u32).min(h.saturating_sub(1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f32 - a[0], y as f32 - a[1]);
                let along = px * ux + py * uy;
                let u = along.clamp(0.0, len);
                let (qx, qy) = (px - u * ux, py - u * uy);
                let d = (qx * qx + qy * qy).sqrt();
                let alpha = (r - d + 0.5).clamp(0.0, 1.0);
                if alpha <= 0.0 {
                    continue;
                }
                let across = -px * uy + py * ux;
                let c = cloth(pose, scale, j, along, across, x as f32, y as f32);
                let p = img.get_pixel_mut(x, y);
                for i in 0..3 {
                    p[i] = (p[i] as f32 * (1.0 - alpha) + c[i] * alpha)
                        .round()
                        .clamp(0.0, 255.0) as u8;
                }
                let k = (y * w + x) as usize;
                cov[k] = cov[k].max(alpha);
            }
        }
    }
    let mask = GrayImage::from_fn(w, h, |x, y| {
        Luma([if cov[(y * w + x) as usize] >= 0.5 {
            255
        } else {
            0
        }])
    });
    (img, mask)
}

/// A plain green-grey studio backdrop with mild texture (easy to subtract, not flat).
pub fn backdrop(width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        let v = 0.04 * ((x as f32) * 0.05).sin() * ((y as f32) * 0.04).cos();
        let g = 0.75 + v;
        Rgb([(120.0 * g) as u8, (200.0 * g) as u8, (130.0 * g) as u8])
    })
}

/// Set an arm's (upper, fore, hand) absolute angles; `left` selects joints 6–8, else 10–12.
fn arm(a: &mut [f32; JOINTS], left: bool, upper: f32, fore: f32) {
    let b = if left { 6 } else { 10 };
    a[b] = upper;
    a[b + 1] = fore;
    a[b + 2] = fore;
}

fn legs(a: &mut [f32; JOINTS], spread: f32) {
    a[14] = DOWN - spread;
    a[15] = DOWN - 0.6 * spread;
    a[16] = a[15] - 1.2;
    a[18] = DOWN + spread;
    a[19] = DOWN + 0.6 * spread;
    a[20] = a[19] + 1.2;
}

/// The wardrobe scene at `width × height` with `n_inputs` (2–4) input photos.
pub fn scene(width: u32, height: u32, n_inputs: usize) -> WardrobeScene {
    let scale = height as f32 * 0.55;
    let bg = backdrop(width, height);
    let pelvis = [width as f32 * 0.5, height as f32 * 0.56];
    // Target: left arm raised diagonally, right arm out and bent up, legs spread.
    let (tl, tr) = ((-PI / 4.0, -PI / 3.0), (PI + 0.15, PI + 0.7));
    let mut target = rest_angles();
    arm(&mut target, true, tl.0, tl.1);
    arm(&mut target, false, tr.0, tr.1);
    legs(&mut target, 0.35);
    let mut inputs = Vec::new();
    // 0: target's left arm, right arm hanging, legs together.
    let mut a0 = rest_angles();
    arm(&mut a0, true, tl.0, tl.1);
    arm(&mut a0, false, DOWN + 0.45, DOWN + 0.3);
    inputs.push((a0, [-0.04, 0.0]));
    // 1: target's right arm, left arm hanging.
    let mut a1 = rest_angles();
    arm(&mut a1, true, DOWN - 0.45, DOWN - 0.3);
    arm(&mut a1, false, tr.0, tr.1);
    inputs.push((a1, [0.05, 0.01]));
    // 2: target's legs, both arms forward-down.
    let mut a2 = rest_angles();
    arm(&mut a2, true, DOWN - 0.9, DOWN - 0.2);
    arm(&mut a2, false, DOWN + 0.9, DOWN + 0.2);
    legs(&mut a2, 0.35);
    inputs.push((a2, [0.0, -0.02]));
    // 3: near the target everywhere, but not exactly.
    let mut a3 = target;
    arm(&mut a3, true, tl.0 + 0.2, tl.1 + 0.25);
    arm(&mut a3, false, tr.0 - 0.2, tr.1 - 0.3);
    legs(&mut a3, 0.25);
    inputs.push((a3, [0.02, 0.0]));
    let n = n_inputs.clamp(2, 4);
    let shot = |angles: &[f32; JOINTS], off: [f32; 2]| -> WardrobeShot {
        let pose = pose_from_angles(
            [pelvis[0] + off[0] * scale, pelvis[1] + off[1] * scale],
            angles,
            scale,
        );
        let (image, mask) = render_clothed(&bg, &pose, scale);
        WardrobeShot { image, pose, mask }
    };
    WardrobeScene {
        inputs: inputs.iter().take(n).map(|(a, o)| shot(a, *o)).collect(),
        target: shot(&target, [0.0, 0.0]),
        background: bg,
        scale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_truth_torso_carries_each_sides_folds_from_the_matching_input() {
        let s = scene(160, 200, 3);
        assert_eq!(s.inputs.len(), 3);
        // A point on the left half of the torso (image right of the neck) below the shoulder.
        let t = &s.target.pose;
        let probe = |shot: &WardrobeShot, dx: f32| -> [u8; 3] {
            let (nx, ny) = (shot.pose[2][0], shot.pose[2][1]);
            let p = shot
                .image
                .get_pixel((nx + dx) as u32, (ny + 0.08 * s.scale) as u32);
            [p[0], p[1], p[2]]
        };
        let _ = t;
        let d = 0.07 * s.scale;
        let diff = |a: [u8; 3], b: [u8; 3]| -> i32 {
            (0..3).map(|i| (a[i] as i32 - b[i] as i32).abs()).sum()
        };
        // Folds follow the arm (pose-relative), so compare at neck-relative positions.
        assert!(diff(probe(&s.target, d), probe(&s.inputs[0], d)) <= 6);
        assert!(diff(probe(&s.target, -d), probe(&s.inputs[1], -d)) <= 6);
        // The other input's folds on that side differ: averaging would ghost.
        let spread: i32 = (0..8)
            .map(|k| {
                let dx = d * (0.5 + k as f32 * 0.1);
                diff(probe(&s.target, dx), probe(&s.inputs[1], dx))
            })
            .sum();
        assert!(spread > 8 * 10, "{spread}");
    }

    #[test]
    fn masks_cover_the_figure_and_nothing_else() {
        let s = scene(120, 150, 2);
        let m = &s.target.mask;
        let p = s.target.pose[1];
        assert_eq!(m.get_pixel(p[0] as u32, p[1] as u32)[0], 255);
        assert_eq!(m.get_pixel(1, 1)[0], 0);
        assert_eq!(s.target.image.get_pixel(1, 1), s.background.get_pixel(1, 1));
    }
}
