//! A textured 2D puppet with the 21-joint skeleton of the sprites pipeline
//! (thesis §3.3, Figure 3.10), rendered at any pose over a background with
//! exact joint positions: ground truth for joint tracking and matching.
//!
//! Joint order and parents are those of `vsynth_skeleton::human21`
//! (pelvis, spine, neck, head, head_top, left shoulder/elbow/wrist/hand, right
//! shoulder/elbow/wrist/hand, left hip/knee/ankle/foot, right hip/knee/ankle/foot):
//! [`PARENTS`] is `vsynth_skeleton::HUMAN21_PARENTS`. Coordinates are image
//! pixels, y down.
//!
//! Limbs are capsules whose texture is fixed in the limb's own frame, and each
//! joint carries a small smooth "saddle" marker that translates with the joint,
//! so an optical-flow tracker can follow joints exactly as it would follow
//! well-textured body parts. Edges are anti-aliased for sub-pixel accuracy.

use image::{Rgb, RgbImage};

/// Number of joints.
pub const JOINTS: usize = 21;
/// A pose: one position per joint.
pub type Pose = [[f32; 2]; JOINTS];
/// Parent of each joint (`None` for the pelvis).
pub const PARENTS: [Option<usize>; JOINTS] = vsynth_skeleton::HUMAN21_PARENTS;

/// Limb lengths (joint to parent) for a figure about 1 unit tall.
pub const LENGTHS: [f32; JOINTS] = [
    0.0, 0.15, 0.15, 0.08, 0.1, 0.1, 0.15, 0.14, 0.05, 0.1, 0.15, 0.14, 0.05, 0.06, 0.22, 0.21,
    0.07, 0.06, 0.22, 0.21, 0.07,
];

/// Joint marker radius for a figure of scale 1 (pixels = this × scale).
pub const MARKER_RADIUS: f32 = 0.04;

/// The scale (pixels per unit) [`clip`] uses for a frame `height` pixels tall.
pub fn clip_scale(height: u32) -> f32 {
    height as f32 * 0.55
}

const UP: f32 = -std::f32::consts::FRAC_PI_2;
const DOWN: f32 = std::f32::consts::FRAC_PI_2;
const PI: f32 = std::f32::consts::PI;

/// Absolute limb angles (radians, image frame: 0 = +x, π/2 = down) of the rest pose.
pub fn rest_angles() -> [f32; JOINTS] {
    let mut a = [DOWN; JOINTS];
    a[1] = UP;
    a[2] = UP;
    a[3] = UP;
    a[4] = UP;
    a[5] = 0.0; // left shoulder to the image right (figure faces the camera)
    a[9] = PI;
    a[13] = 0.0;
    a[17] = PI;
    a[16] = 0.3;
    a[20] = PI - 0.3;
    a
}

/// Forward kinematics: joint positions from the pelvis position, limb angles and scale (pixels per unit).
pub fn pose_from_angles(pelvis: [f32; 2], angles: &[f32; JOINTS], scale: f32) -> Pose {
    let mut p = [[0.0f32; 2]; JOINTS];
    p[0] = pelvis;
    for j in 1..JOINTS {
        let par = PARENTS[j].unwrap_or(0);
        let l = LENGTHS[j] * scale;
        p[j] = [
            p[par][0] + l * angles[j].cos(),
            p[par][1] + l * angles[j].sin(),
        ];
    }
    p
}

/// The rest pose (standing, arms down) with the pelvis at `pelvis`.
pub fn rest_pose(pelvis: [f32; 2], scale: f32) -> Pose {
    pose_from_angles(pelvis, &rest_angles(), scale)
}

/// Procedural motions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    Walk,
    Wave,
    JumpingJacks,
    /// The "Y-M-C-A" arm routine of the thesis example, one letter per second.
    Ymca,
}

fn smooth(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Set both arm chains: (upper, fore) angles for the left and right arm.
fn arms(a: &mut [f32; JOINTS], left: (f32, f32), right: (f32, f32)) {
    a[6] = left.0;
    a[7] = left.1;
    a[8] = left.1;
    a[10] = right.0;
    a[11] = right.1;
    a[12] = right.1;
}

/// The YMCA key poses: (left upper, left fore, right upper, right fore).
fn ymca_key(k: usize) -> [f32; 4] {
    match k % 4 {
        0 => [-PI / 4.0, -PI / 4.0, -3.0 * PI / 4.0, -3.0 * PI / 4.0], // Y
        1 => [-PI / 5.0, -5.0 * PI / 6.0, -4.0 * PI / 5.0, -PI / 6.0], // M: hands to the head
        2 => [-PI / 2.0 + 0.2, -PI, -PI + 0.3, -PI - 0.9], // C: both arms curve to one side
        _ => [
            -PI / 3.0,
            -2.0 * PI / 3.0 - 0.1,
            -2.0 * PI / 3.0,
            -PI / 3.0 + 0.1,
        ], // A: hands meet above the head
    }
}

/// Limb angles of `motion` at time `t` seconds, plus the pelvis offset (in units).
pub fn motion_angles(motion: Motion, t: f32) -> ([f32; JOINTS], [f32; 2]) {
    let mut a = rest_angles();
    let mut off = [0.0f32, 0.0];
    let w = 2.0 * PI;
    match motion {
        Motion::Walk => {
            let s = (w * 0.8 * t).sin();
            let c = (w * 0.8 * t).cos();
            a[14] = DOWN - 0.45 * s;
            a[18] = DOWN + 0.45 * s;
            a[15] = a[14] + 0.5 * (0.5 + 0.5 * c).powi(2);
            a[19] = a[18] + 0.5 * (0.5 - 0.5 * c).powi(2);
            a[16] = a[15] - 1.3;
            a[20] = a[19] - 1.3;
            arms(
                &mut a,
                (DOWN + 0.4 * s, DOWN + 0.4 * s - 0.35),
                (DOWN - 0.4 * s, DOWN - 0.4 * s - 0.35),
            );
            off = [
                0.04 * (w * 0.2 * t).sin(),
                -0.015 * (2.0 * w * 0.8 * t).cos(),
            ];
        }
        Motion::Wave => {
            let s = (w * 1.2 * t).sin();
            arms(
                &mut a,
                (DOWN - 0.1, DOWN - 0.1),
                (-3.0 * PI / 4.0 + 0.1 * s, UP - 0.6 * s),
            );
            a[3] = UP + 0.08 * s;
            a[4] = a[3];
        }
        Motion::JumpingJacks => {
            let s = 0.5 - 0.5 * (w * 0.7 * t).cos();
            let left = DOWN - s * (PI - 0.35);
            let right = PI - left;
            arms(&mut a, (left, left - 0.15 * s), (right, right + 0.15 * s));
            a[14] = DOWN - 0.35 * s;
            a[15] = a[14];
            a[18] = DOWN + 0.35 * s;
            a[19] = a[18];
            off = [0.0, -0.06 * (PI * s).sin()];
        }
        Motion::Ymca => {
            let k = t.max(0.0).floor() as usize;
            let f = smooth((t.max(0.0) - k as f32) * 2.0);
            let (p, q) = (ymca_key(k), ymca_key(k + 1));
            let m: Vec<f32> = (0..4).map(|i| p[i] + f * (q[i] - p[i])).collect();
            arms(&mut a, (m[0], m[1]), (m[2], m[3]));
            let sway = 0.06 * (w * 0.5 * t).sin();
            a[1] = UP + sway;
            a[2] = UP + sway;
        }
    }
    (a, off)
}

/// The pose of `motion` at time `t` with the pelvis around `pelvis`.
pub fn motion_pose(motion: Motion, t: f32, pelvis: [f32; 2], scale: f32) -> Pose {
    let (a, off) = motion_angles(motion, t);
    pose_from_angles(
        [pelvis[0] + off[0] * scale, pelvis[1] + off[1] * scale],
        &a,
        scale,
    )
}

/// A static textured background (smooth pattern plus fine detail).
pub fn background(width: u32, height: u32, seed: u32) -> RgbImage {
    let s = seed as f32 * 0.37;
    RgbImage::from_fn(width, height, |x, y| {
        let (fx, fy) = (x as f32, y as f32);
        let v = 0.5
            + 0.18 * (fx * 0.045 + s).sin() * (fy * 0.06 - s).cos()
            + 0.1 * ((fx + fy) * 0.13 + 2.0 * s).sin();
        let g = (v * 200.0) as u8;
        Rgb([g.saturating_add(20), g.saturating_add(35), g])
    })
}

fn blend(img: &mut RgbImage, x: u32, y: u32, c: [f32; 3], alpha: f32) {
    let p = img.get_pixel_mut(x, y);
    for i in 0..3 {
        p[i] = (p[i] as f32 * (1.0 - alpha) + c[i] * alpha)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
}

/// Render the puppet at `pose` (scale in pixels per unit) over `background`.
pub fn render(background: &RgbImage, pose: &Pose, scale: f32) -> RgbImage {
    let mut img = background.clone();
    let (w, h) = (img.width() as i64, img.height() as i64);
    let limb_radius = |j: usize| -> f32 {
        scale
            * match j {
                1 | 2 => 0.07,
                3 | 4 => 0.05,
                5 | 9 => 0.035,
                13 | 17 => 0.04,
                14 | 18 => 0.035,
                15 | 19 => 0.03,
                8 | 12 | 16 | 20 => 0.02,
                _ => 0.025,
            }
    };
    let colour = |j: usize| -> [f32; 3] {
        match j {
            1..=4 => [200.0, 60.0, 50.0],
            5..=8 => [60.0, 90.0, 200.0],
            9..=12 => [60.0, 170.0, 90.0],
            13..=16 => [210.0, 180.0, 60.0],
            _ => [150.0, 80.0, 190.0],
        }
    };
    // Torso and head first, legs, then arms on top.
    let order = [
        1, 2, 3, 4, 13, 14, 15, 16, 17, 18, 19, 20, 5, 6, 7, 8, 9, 10, 11, 12,
    ];
    for &j in &order {
        let Some(par) = PARENTS[j] else { continue };
        let (a, b) = (pose[par], pose[j]);
        let r = limb_radius(j);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = (dx * dx + dy * dy).max(1e-6);
        let len = len2.sqrt();
        let (ux, uy) = (dx / len, dy / len);
        let x0 = ((a[0].min(b[0]) - r - 2.0).floor() as i64).max(0);
        let x1 = ((a[0].max(b[0]) + r + 2.0).ceil() as i64).min(w - 1);
        let y0 = ((a[1].min(b[1]) - r - 2.0).floor() as i64).max(0);
        let y1 = ((a[1].max(b[1]) + r + 2.0).ceil() as i64).min(h - 1);
        let base = colour(j);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f32 - a[0], y as f32 - a[1]);
                let u = (px * ux + py * uy).clamp(0.0, len);
                let (qx, qy) = (px - u * ux, py - u * uy);
                let d = (qx * qx + qy * qy).sqrt();
                let alpha = (r - d + 0.5).clamp(0.0, 1.0);
                if alpha <= 0.0 {
                    continue;
                }
                // Texture in limb coordinates (along u, across v).
                let along = px * ux + py * uy;
                let v = -px * uy + py * ux;
                let t = 0.72
                    + 0.2 * (along * 0.55 + j as f32).sin() * (v * 0.5).cos()
                    + 0.08 * (v * 1.1 + along * 0.3).sin();
                blend(
                    &mut img,
                    x as u32,
                    y as u32,
                    [base[0] * t, base[1] * t, base[2] * t],
                    alpha,
                );
            }
        }
    }
    // Joint markers: smooth saddles that translate with the joint, each with
    // its own orientation, sharpness and brightness so neighbours differ.
    let mr = MARKER_RADIUS * scale;
    for (j, p) in pose.iter().enumerate() {
        let theta = ((j * 7) % 12) as f32 * PI / 24.0;
        let (ct, st) = (theta.cos(), theta.sin());
        let sharp = [0.9f32, 1.4, 2.0][j % 3];
        let bright = [0.0f32, 35.0, -35.0][(j / 3) % 3];
        let x0 = ((p[0] - mr - 2.0).floor() as i64).max(0);
        let x1 = ((p[0] + mr + 2.0).ceil() as i64).min(w - 1);
        let y0 = ((p[1] - mr - 2.0).floor() as i64).max(0);
        let y1 = ((p[1] + mr + 2.0).ceil() as i64).min(h - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f32 - p[0], y as f32 - p[1]);
                let d = (dx * dx + dy * dy).sqrt();
                let alpha = (mr - d + 0.5).clamp(0.0, 1.0);
                if alpha <= 0.0 {
                    continue;
                }
                let (rx, ry) = (ct * dx + st * dy, -st * dx + ct * dy);
                let s = (rx / sharp).tanh() * (ry / sharp).tanh();
                let g = 128.0 + bright * (1.0 - s.abs()) + 100.0 * s;
                blend(&mut img, x as u32, y as u32, [g, g, 255.0 - g], alpha);
            }
        }
    }
    img
}

/// A clip of `frames` frames of `motion` at `fps` over a textured background:
/// the frames and the exact pose of each.
pub fn clip(
    motion: Motion,
    frames: usize,
    width: u32,
    height: u32,
    fps: f32,
) -> (Vec<RgbImage>, Vec<Pose>) {
    let bg = background(width, height, 1);
    let scale = clip_scale(height);
    let pelvis = [width as f32 / 2.0, height as f32 * 0.58];
    let mut imgs = Vec::with_capacity(frames);
    let mut poses = Vec::with_capacity(frames);
    for f in 0..frames {
        let pose = motion_pose(motion, f as f32 / fps, pelvis, scale);
        imgs.push(render(&bg, &pose, scale));
        poses.push(pose);
    }
    (imgs, poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limb_lengths_are_exact_in_every_motion() {
        for m in [
            Motion::Walk,
            Motion::Wave,
            Motion::JumpingJacks,
            Motion::Ymca,
        ] {
            for f in 0..50 {
                let p = motion_pose(m, f as f32 * 0.1, [100.0, 100.0], 200.0);
                for j in 1..JOINTS {
                    let q = p[PARENTS[j].unwrap()];
                    let l = ((p[j][0] - q[0]).powi(2) + (p[j][1] - q[1]).powi(2)).sqrt();
                    assert!((l - LENGTHS[j] * 200.0).abs() < 1e-3);
                }
            }
        }
    }

    #[test]
    fn rendering_draws_markers_at_the_joints_and_leaves_the_background_elsewhere() {
        let bg = background(160, 120, 0);
        let pose = rest_pose([80.0, 60.0], 100.0);
        let img = render(&bg, &pose, 100.0);
        assert_ne!(img.get_pixel(80, 61), bg.get_pixel(80, 61));
        assert_eq!(img.get_pixel(2, 2), bg.get_pixel(2, 2));
        let (frames, poses) = clip(Motion::Ymca, 3, 64, 48, 10.0);
        assert_eq!((frames.len(), poses.len()), (3, 3));
    }
}
