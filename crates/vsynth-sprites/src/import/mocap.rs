//! 3D joint motion from forward kinematics, its projection to 2D, and the
//! mapping of mocap joints onto the 21-joint topology.
//!
//! Mapping (names are compared lower-case with any `prefix:` and `_`/space
//! removed; the first present candidate wins):
//!
//! | 21-joint        | candidates (BVH CMU / Mixamo / mocapbank / ASF)                 |
//! |-----------------|------------------------------------------------------------------|
//! | pelvis          | hips, hip, root, pelvis                                          |
//! | spine           | spine1, chest, upperback, spine, thorax, lowerback               |
//! | neck            | lowerneck, neck, neck1                                           |
//! | head            | head                                                             |
//! | head_top        | headtopend, headend (Head's end site), headtop                   |
//! | left_shoulder   | leftarm, leftshoulder, lhumerus, lshoulder                       |
//! | left_elbow      | leftforearm, leftelbow, lradius, lelbow                          |
//! | left_wrist      | leftwrist, lwrist, lefthand, lhand                               |
//! | left_hand       | mean of everything below the wrist (CMU lhand/LFingers/LThumb, Mixamo finger joints, end sites) |
//! | left_hip        | leftupleg, lefthip, lfemur, lhip, leftthigh                      |
//! | left_knee       | leftleg, leftknee, ltibia, lknee, leftshin                       |
//! | left_ankle      | leftfoot, leftankle, lfoot, lankle                               |
//! | left_foot       | lefttoebase, lefttoe, ltoes, lefttoes, else mean below the ankle |
//!
//! and the same with `right`/`r` for the right side. A missing spine becomes
//! the midpoint of pelvis and neck; a missing neck the midpoint of the shoulders.

use nalgebra::{Matrix3, Vector3};

use crate::skeleton::{human21, joints as J, SkeletonFrame, SkeletonSequence};
use crate::SpritesError;

/// Joint positions over time from a mocap file (after forward kinematics).
#[derive(Debug, Clone)]
pub struct Motion3d {
    /// Joint names as in the file; end sites are named `<parent>_end`.
    pub names: Vec<String>,
    pub parents: Vec<Option<usize>>,
    /// True for BVH `End Site`s and ASF bone tips (no channels of their own).
    pub is_end_site: Vec<bool>,
    pub fps: f64,
    /// `frames[f][j]` = world position of joint `j` (y up).
    pub frames: Vec<Vec<[f64; 3]>>,
}

impl Motion3d {
    /// Number of real joints (end sites excluded).
    pub fn joint_count(&self) -> usize {
        self.is_end_site.iter().filter(|e| !**e).count()
    }

    /// Project with `camera` and map onto the 21-joint topology.
    pub fn to_human21(&self, camera: &Camera) -> Result<SkeletonSequence, SpritesError> {
        let map = map_to_human21(self);
        let proj = camera.projector(self)?;
        let frames = self
            .frames
            .iter()
            .map(|pos| {
                let mapped = map.apply(pos);
                SkeletonFrame {
                    joints: mapped.iter().map(|p| p.map(|q| proj.project(q))).collect(),
                    confidence: None,
                }
            })
            .collect();
        Ok(SkeletonSequence::new(human21(), self.fps, frames))
    }
}

/// A pinhole camera looking at the motion. Unset fields are chosen so the
/// whole motion (all frames) fills about 85 % of the image.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Camera {
    /// Rotation of the camera about the vertical (y) axis around the target,
    /// degrees; 0 looks along −z (the camera sits on the +z side).
    pub yaw_deg: f64,
    /// Elevation of the camera above the target, degrees (positive looks down).
    pub pitch_deg: f64,
    /// Camera–target distance in mocap units; `None` = 3× the motion's extent.
    pub distance: Option<f64>,
    /// Focal length in pixels; `None` = fit the motion into the image.
    pub focal_px: Option<f64>,
    pub width: u32,
    pub height: u32,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            pitch_deg: 10.0,
            distance: None,
            focal_px: None,
            width: 640,
            height: 480,
        }
    }
}

pub(crate) struct Projector {
    eye: Vector3<f64>,
    rot: Matrix3<f64>,
    focal: f64,
    cx: f64,
    cy: f64,
}

impl Projector {
    fn camera_coords(&self, p: [f64; 3]) -> Vector3<f64> {
        self.rot * (Vector3::new(p[0], p[1], p[2]) - self.eye)
    }

    pub(crate) fn project(&self, p: [f64; 3]) -> [f32; 2] {
        let c = self.camera_coords(p);
        let z = c.z.max(1e-9);
        [
            (self.cx + self.focal * c.x / z) as f32,
            (self.cy - self.focal * c.y / z) as f32,
        ]
    }
}

impl Camera {
    pub(crate) fn projector(&self, motion: &Motion3d) -> Result<Projector, SpritesError> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(SpritesError::invalid(
                "camera image size",
                "1..=16384 pixels per side",
                format!("{}x{}", self.width, self.height),
            ));
        }
        for (n, v) in [("yaw_deg", self.yaw_deg), ("pitch_deg", self.pitch_deg)] {
            if !v.is_finite() || v.abs() > 360.0 {
                return Err(SpritesError::invalid(
                    format!("camera.{n}"),
                    "a finite angle in -360..=360",
                    v,
                ));
            }
        }
        if self.pitch_deg.abs() >= 89.0 {
            return Err(SpritesError::invalid(
                "camera.pitch_deg",
                "|pitch| < 89",
                self.pitch_deg,
            ));
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for f in &motion.frames {
            for p in f {
                for a in 0..3 {
                    if p[a].is_finite() {
                        lo[a] = lo[a].min(p[a]);
                        hi[a] = hi[a].max(p[a]);
                    }
                }
            }
        }
        if !lo[0].is_finite() {
            return Err(SpritesError::invalid(
                "motion",
                "at least one finite joint position",
                "none",
            ));
        }
        let center = Vector3::new(
            (lo[0] + hi[0]) / 2.0,
            (lo[1] + hi[1]) / 2.0,
            (lo[2] + hi[2]) / 2.0,
        );
        let extent = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2))
            .sqrt()
            .max(1e-6);
        let distance = match self.distance {
            Some(d) if d.is_finite() && d > 0.0 => d,
            Some(d) => {
                return Err(SpritesError::invalid(
                    "camera.distance",
                    "a positive number",
                    d,
                ))
            }
            None => 3.0 * extent,
        };
        let (yaw, pitch) = (self.yaw_deg.to_radians(), self.pitch_deg.to_radians());
        let dir = Vector3::new(
            yaw.sin() * pitch.cos(),
            pitch.sin(),
            yaw.cos() * pitch.cos(),
        );
        let eye = center + dir * distance;
        let fwd = -dir; // camera looks toward the centre: camera z axis
        let right = fwd.cross(&Vector3::y()).normalize();
        let up = right.cross(&fwd);
        let rot = Matrix3::from_rows(&[right.transpose(), up.transpose(), fwd.transpose()]);
        let mut proj = Projector {
            eye,
            rot,
            focal: 1.0,
            cx: 0.0,
            cy: 0.0,
        };
        let (w, h) = (self.width as f64, self.height as f64);
        match self.focal_px {
            Some(f) if f.is_finite() && f > 0.0 => {
                proj.focal = f;
                proj.cx = w / 2.0;
                proj.cy = h / 2.0;
            }
            Some(f) => {
                return Err(SpritesError::invalid(
                    "camera.focal_px",
                    "a positive number",
                    f,
                ))
            }
            None => {
                // Fit the projected bounding box of all frames into 85 % of the image.
                let (mut x0, mut x1, mut y0, mut y1) = (
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                );
                for fr in &motion.frames {
                    for p in fr.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
                        let c = proj.camera_coords(*p);
                        let z = c.z.max(1e-9);
                        let (x, y) = (c.x / z, -c.y / z);
                        x0 = x0.min(x);
                        x1 = x1.max(x);
                        y0 = y0.min(y);
                        y1 = y1.max(y);
                    }
                }
                let f = 0.85 * (w / (x1 - x0).max(1e-9)).min(h / (y1 - y0).max(1e-9));
                proj.focal = f;
                proj.cx = w / 2.0 - f * (x0 + x1) / 2.0;
                proj.cy = h / 2.0 - f * (y0 + y1) / 2.0;
            }
        }
        Ok(proj)
    }
}

/// How each of the 21 joints is computed from mocap joints.
#[derive(Debug, Clone)]
pub struct JointMapping {
    /// For each 21 joint: mocap joints whose mean is the position (empty = derived/None).
    pub sources: Vec<Vec<usize>>,
}

impl JointMapping {
    fn apply(&self, pos: &[[f64; 3]]) -> Vec<Option<[f64; 3]>> {
        let mean = |ids: &[usize]| -> Option<[f64; 3]> {
            if ids.is_empty() {
                return None;
            }
            let mut s = [0.0; 3];
            for &i in ids {
                let p = pos.get(i)?;
                for a in 0..3 {
                    s[a] += p[a];
                }
            }
            Some(s.map(|v| v / ids.len() as f64))
        };
        let mut out: Vec<Option<[f64; 3]>> = self.sources.iter().map(|ids| mean(ids)).collect();
        let mid = |a: Option<[f64; 3]>, b: Option<[f64; 3]>| match (a, b) {
            (Some(a), Some(b)) => Some([
                (a[0] + b[0]) / 2.0,
                (a[1] + b[1]) / 2.0,
                (a[2] + b[2]) / 2.0,
            ]),
            _ => None,
        };
        if out[J::NECK].is_none() {
            out[J::NECK] = mid(out[J::LEFT_SHOULDER], out[J::RIGHT_SHOULDER]);
        }
        if out[J::SPINE].is_none() {
            out[J::SPINE] = mid(out[J::PELVIS], out[J::NECK]);
        }
        out
    }
}

fn normalize(name: &str) -> String {
    let base = name.rsplit(':').next().unwrap_or(name);
    base.chars()
        .filter(|c| !matches!(c, '_' | ' ' | '-' | '.'))
        .flat_map(|c| c.to_lowercase())
        .collect()
}

/// Build the name-heuristic mapping of a mocap skeleton onto the 21 joints.
pub fn map_to_human21(m: &Motion3d) -> JointMapping {
    let norm: Vec<String> = m.names.iter().map(|n| normalize(n)).collect();
    let find = |cands: &[&str]| -> Option<usize> {
        cands.iter().find_map(|c| norm.iter().position(|n| n == c))
    };
    let descendants = |root: usize| -> Vec<usize> {
        let mut out = Vec::new();
        // Iterative walk (parents always precede children in our parsers, but don't rely on it).
        let mut frontier = vec![root];
        let mut guard = 0;
        while let Some(x) = frontier.pop() {
            guard += 1;
            if guard > m.parents.len() + 1 {
                break;
            }
            for (i, p) in m.parents.iter().enumerate() {
                if *p == Some(x) {
                    out.push(i);
                    frontier.push(i);
                }
            }
        }
        out
    };
    let side = |l: bool, names: &[&str]| -> Vec<String> {
        names
            .iter()
            .map(|n| {
                if l {
                    n.replace("SIDE", "left").replace("S_", "l")
                } else {
                    n.replace("SIDE", "right").replace("S_", "r")
                }
            })
            .collect()
    };
    let mut sources = vec![Vec::new(); 21];
    let one = |o: Option<usize>| o.map(|i| vec![i]).unwrap_or_default();
    sources[J::PELVIS] = one(find(&["hips", "hip", "root", "pelvis"]));
    sources[J::SPINE] = one(find(&[
        "spine1",
        "chest",
        "upperback",
        "spine",
        "thorax",
        "lowerback",
    ]));
    sources[J::NECK] = one(find(&["lowerneck", "neck", "neck1"]));
    sources[J::HEAD] = one(find(&["head"]));
    sources[J::HEAD_TOP] = one(find(&["headtopend", "headend", "headtop"]));
    for left in [true, false] {
        let idx = |l: usize, r: usize| if left { l } else { r };
        let f = |names: &[&str]| {
            let v = side(left, names);
            let r: Vec<&str> = v.iter().map(|s| s.as_str()).collect();
            find(&r)
        };
        sources[idx(J::LEFT_SHOULDER, J::RIGHT_SHOULDER)] =
            one(f(&["SIDEarm", "SIDEshoulder", "S_humerus", "S_shoulder"]));
        sources[idx(J::LEFT_ELBOW, J::RIGHT_ELBOW)] =
            one(f(&["SIDEforearm", "SIDEelbow", "S_radius", "S_elbow"]));
        let wrist = f(&["SIDEwrist", "S_wrist", "SIDEhand", "S_hand"]);
        sources[idx(J::LEFT_WRIST, J::RIGHT_WRIST)] = one(wrist);
        sources[idx(J::LEFT_HAND, J::RIGHT_HAND)] = wrist.map(descendants).unwrap_or_default();
        sources[idx(J::LEFT_HIP, J::RIGHT_HIP)] = one(f(&[
            "SIDEupleg",
            "SIDEhip",
            "S_femur",
            "S_hip",
            "SIDEthigh",
        ]));
        sources[idx(J::LEFT_KNEE, J::RIGHT_KNEE)] =
            one(f(&["SIDEleg", "SIDEknee", "S_tibia", "S_knee", "SIDEshin"]));
        let ankle = f(&["SIDEfoot", "SIDEankle", "S_foot", "S_ankle"]);
        sources[idx(J::LEFT_ANKLE, J::RIGHT_ANKLE)] = one(ankle);
        sources[idx(J::LEFT_FOOT, J::RIGHT_FOOT)] =
            match f(&["SIDEtoebase", "SIDEtoe", "S_toes", "SIDEtoes"]) {
                Some(t) => vec![t],
                None => ankle.map(descendants).unwrap_or_default(),
            };
    }
    JointMapping { sources }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_normalised_without_rig_prefixes_and_separators() {
        assert_eq!(normalize("mixamorig:LeftUpLeg"), "leftupleg");
        assert_eq!(normalize("Left_Up Leg"), "leftupleg");
    }

    #[test]
    fn default_camera_frames_the_whole_motion_inside_the_image() {
        let m = Motion3d {
            names: vec!["hips".into(), "head".into()],
            parents: vec![None, Some(0)],
            is_end_site: vec![false, false],
            fps: 30.0,
            frames: vec![
                vec![[0.0, 0.0, 0.0], [0.0, 1.7, 0.0]],
                vec![[5.0, 0.0, 0.0], [5.0, 1.7, 0.0]],
            ],
        };
        let cam = Camera::default();
        let p = cam.projector(&m).unwrap();
        for f in &m.frames {
            for q in f {
                let xy = p.project(*q);
                assert!(
                    xy[0] > 0.0 && xy[0] < 640.0 && xy[1] > 0.0 && xy[1] < 480.0,
                    "{xy:?}"
                );
            }
        }
        // y up in the world is up (smaller y) in the image.
        assert!(p.project([0.0, 1.7, 0.0])[1] < p.project([0.0, 0.0, 0.0])[1]);
    }
}
